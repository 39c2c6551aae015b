"""Effects a scene can compose. Each lives in its own module, imported only when a scene lists it.

``REGISTRY`` maps an effect name to ``module:Class``; the module has a ``PARAMS`` ParamGroup,
the class is built as ``Class(params: dict, context: BuildContext)`` and names in ``ROLE`` the
role it fills for the tiers (:mod:`worm_sim.effects.roles`). A new effect is its module plus
its line here (and, if its model has a validated range, an entry in ``validity``).
"""

from __future__ import annotations

import importlib

REGISTRY = {
    "bellows": "worm_sim.effects.bellows:Bellows",
    "cellular": "worm_sim.effects.cellular:Cellular",
    "pneumatics": "worm_sim.effects.pneumatics:Pneumatics",
    "friction": "worm_sim.effects.friction:Friction",
    "payload": "worm_sim.effects.payload:Payload",
    "incline": "worm_sim.effects.incline:Incline",
    "contact3d": "worm_sim.effects.contact3d:Contact3D",
}


def effect_class(name: str):
    """The class of effect ``name`` (imports its module now). KeyError for unknown names."""
    module_name, cls_name = REGISTRY[name].split(":")
    return getattr(importlib.import_module(module_name), cls_name)


def effect_params(name: str):
    """The ParamGroup of effect ``name``; the effect's parameter module is light to import."""
    module_name = REGISTRY[name].split(":")[0]
    return importlib.import_module(module_name).PARAMS
