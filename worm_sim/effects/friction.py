"""Friction between each extreme and the ground.

``ideal``: anchoring is perfect. An engaged pad never slips, a casing offers no resistance.
``coulomb``: static and kinetic coefficients per surface (the TPU pads, the PLA casings) times
the normal load; an end sticks until the force on it exceeds ``mu_static * N`` and then slides
against ``mu_kinetic * N`` until it stops.

Assumptions (not in the paper): TPU pads 0.9/0.8, PLA casings 0.15/0.125 on the grid board.
The casing values are set so the twin reproduces the paper's 9 mm with the default masses
and payload; the pad values only need to exceed the actuator force.
"""

from __future__ import annotations

from ..params import Param, ParamGroup, SceneError
from .roles import IDEAL_HOLD_N

PARAMS = ParamGroup("friction", (
    Param("model", "-", "coulomb", "ideal (perfect anchors) or coulomb (stick-slip)", kind=str,
          choices=("ideal", "coulomb")),
    Param("mu_static_pad", "1", 0.9, "TPU pad static coefficient (assumption)", lo=0.0),
    Param("mu_kinetic_pad", "1", 0.8, "TPU pad kinetic coefficient (assumption)", lo=0.0),
    Param("mu_static_casing", "1", 0.15, "PLA casing static coefficient (assumption)", lo=0.0),
    Param("mu_kinetic_casing", "1", 0.125, "PLA casing kinetic coefficient (assumption)", lo=0.0),
), doc="ground friction of pads and casings")


class Friction:
    """Friction capacities [N] of one extreme, given its surface and normal load (the plant's
    ``ground`` role)."""

    ROLE = "ground"

    def __init__(self, params: dict, context) -> None:
        for surface in ("pad", "casing"):
            if params[f"mu_kinetic_{surface}"] > params[f"mu_static_{surface}"]:
                raise SceneError(f"friction.mu_kinetic_{surface}: must not exceed "
                                 f"friction.mu_static_{surface}")
        self.ideal = params["model"] == "ideal"
        self.pad = (params["mu_static_pad"], params["mu_kinetic_pad"])
        self.casing = (params["mu_static_casing"], params["mu_kinetic_casing"])

    def limits(self, pad_engaged: bool, normal_n: float) -> tuple[float, float]:
        """(static, kinetic) friction force limits [N] for one extreme."""
        if self.ideal:
            return (IDEAL_HOLD_N, IDEAL_HOLD_N) if pad_engaged else (0.0, 0.0)
        mu_s, mu_k = self.pad if pad_engaged else self.casing
        return mu_s * normal_n, mu_k * normal_n
