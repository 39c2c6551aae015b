"""The plant: a scene's effects composed into the roles a tier asks for.

:func:`build_plant` builds only the effects the scene lists (``effects.REGISTRY``), and each
fills the role its class names in ``ROLE`` (see :mod:`worm_sim.effects.roles`); a role no
effect fills gets its stand-in. The tiers then ask ``plant.actuator``, ``plant.chamber``,
``plant.anchoring``, ``plant.ground`` and ``plant.contact_model`` for forces, flows and contact
states, and read the loads the ``loads`` effects set (masses, normal loads, gravity along the
crawl). A built effect is also reachable by its scene name, ``plant.pneumatics`` (``None`` if
the scene does not list it), for reports and tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from .effects import REGISTRY, effect_class
from .effects.roles import (ROLES, SHARED_ROLES, FlowChamber, IdealGround, InstantSupply, Loads,
                            PhaseAnchoring, missing_members)
from .params import SceneError
from .reduced_model import ReducedModel, load_reduced_model

if TYPE_CHECKING:
    from .scene import Scene


@dataclass(frozen=True)
class BuildContext:
    """What every effect constructor may read besides its own parameters."""

    robot: dict
    reduced_model: ReducedModel | None
    bellows_area: float        # [m^2] pressure area of the bellows (the chamber grows with it)


@dataclass
class Plant:
    """A scene's built effects, wired into roles. Masses [kg], forces [N], slope [rad]."""

    scene: Scene
    effects: dict              # scene effect name -> built effect, in the scene's order
    actuator: object           # the Actuator role (the bellows)
    chamber: object            # the Chamber role
    anchoring: object          # the Anchoring role
    ground: object             # the Ground role
    contact_model: object | None
    reduced_model: ReducedModel | None
    rest_length: float
    mass_front: float          # incl. every load effect's mass
    mass_rear: float
    slope_rad: float           # ground slope, uphill in the crawl direction > 0
    normal_front: float        # normal load
    normal_rear: float
    along_front: float         # gravity along the crawl direction (negative uphill)
    along_rear: float

    @property
    def bellows(self):
        """The actuator (the bellows effect, which every scene lists)."""
        return self.actuator

    def __getattr__(self, name: str):
        """``plant.<effect name>``: the built effect, ``None`` if the scene does not list it."""
        if name in REGISTRY:
            return self.__dict__.get("effects", {}).get(name)
        raise AttributeError(f"{type(self).__name__!s} has no attribute {name!r}")


def build_plant(scene: Scene) -> Plant:
    """Construct the effects the scene lists (and only those) and wire them into roles."""
    model = None
    if scene.robot["reduced_model"]:
        rm_path = Path(scene.robot["reduced_model"])
        model = load_reduced_model(rm_path if rm_path.is_absolute() else scene.base_dir / rm_path)
    context = BuildContext(scene.robot, model, scene.effects["bellows"]["effective_area_m2"])
    built = {name: effect_class(name)(params, context) for name, params in scene.effects.items()}
    roles: dict[str, object] = {}
    shared: dict[str, list] = {role: [] for role in SHARED_ROLES}
    for name, effect in built.items():
        role = getattr(effect, "ROLE", None)
        if role not in ROLES:
            raise SceneError(f"effects.{name}: its class names no known role (ROLE = {role!r}; "
                             f"known: {', '.join(ROLES)})")
        missing = missing_members(effect, ROLES[role])
        if missing:
            raise SceneError(f"effects.{name}: does not implement the {role!r} role's protocol "
                             f"(missing: {', '.join(missing)})")
        if role == "chamber" and effect.resolves_flows and missing_members(effect, FlowChamber):
            raise SceneError(f"effects.{name}: resolves its air flows but does not implement "
                             "FlowChamber (flows, rate, time_constant, step_doubled)")
        if role in shared:
            shared[role].append(effect)
        elif role in roles:
            raise SceneError(f"effects.{name}: the {role!r} role is already filled by another "
                             "effect of this scene")
        else:
            roles[role] = effect
    if "actuator" not in roles:
        raise SceneError("effects.bellows: every scene needs the bellows effect (the actuator)")
    loads = Loads(scene.robot["front_mass_kg"], scene.robot["rear_mass_kg"])
    for effect in shared["loads"]:
        effect.apply_loads(loads)
    g = scene.robot["gravity_m_s2"]
    m_f, m_r = loads.mass_front_kg, loads.mass_rear_kg
    cos_a, sin_a = math.cos(loads.slope_rad), math.sin(loads.slope_rad)
    return Plant(scene, built, roles["actuator"],
                 roles.get("chamber") or InstantSupply(scene.gait["target_pressure_pa"]),
                 roles.get("anchoring") or PhaseAnchoring(), roles.get("ground") or IdealGround(),
                 roles.get("contact_model"), model, scene.robot["rest_length_m"], m_f, m_r,
                 loads.slope_rad, m_f * g * cos_a, m_r * g * cos_a, -m_f * g * sin_a, -m_r * g * sin_a)
