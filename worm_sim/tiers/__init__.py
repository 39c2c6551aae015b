"""The fidelity ladder: every tier steps the same plant through the same interface.

``TIERS`` maps a tier name to ``module:Class``; L3's module imports MuJoCo, so it is loaded
only when asked for.
"""

from __future__ import annotations

import importlib

TIERS = {
    "L0": "worm_sim.tiers.quasistatic:KinematicTier",
    "L1": "worm_sim.tiers.quasistatic:ForceBalanceTier",
    "L2": "worm_sim.tiers.dynamic:DynamicTier",
    "L3": "worm_sim.tiers.mujoco3d:MujocoTier",
}


def tier_class(name: str):
    """The class of tier ``name``; ValueError naming the tier if unknown."""
    if name not in TIERS:
        raise ValueError(f"tier: unknown tier {name!r} (known: {', '.join(TIERS)})")
    module_name, cls_name = TIERS[name].split(":")
    return getattr(importlib.import_module(module_name), cls_name)
