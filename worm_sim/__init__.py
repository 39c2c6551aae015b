"""worm_sim: the earthworm robot's digital twin (physics only, no ROS).

Public API (docs/contracts.md): :func:`load_scene`, :class:`Twin`, :class:`TwinState`,
:class:`SceneError`; the gait sequencer lives in :mod:`worm_sim.gait`.
"""

from .params import SceneError
from .scene import Scene, load_scene
from .twin import Twin, TwinState

__all__ = ["Scene", "SceneError", "Twin", "TwinState", "load_scene"]
