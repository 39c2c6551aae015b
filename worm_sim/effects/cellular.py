"""Cellular anchoring: the CS deformation sets pad heights, which decide what touches the ground.

Paper mechanism: the actuation force compresses both cellular structures in X. Pushing
(inflation) makes CS2 (normal cells, rear) expand down onto the ground and CS1 (re-entrant,
front) lift; pulling (deflation) reverses both. Model:

* CS input ``u = input_max * clip(F / saturation_force, -1, 1)`` [m], ``F`` the axial force
  [N] between body and extreme (pushing > 0). The casing limits ``|u|`` to 3 mm (paper).
* CS2 output toward the ground ``= cs2_output_at_max * u / input_max`` (5.236 mm at 3 mm),
  or the reduced-model table. The rear pad touches when that output reaches the 2 mm gap;
  beyond it the pad carries the rear and lifts the casing.
* CS1 pad lift ``= cs1_lift_low_at_max * u / input_max`` (3.498 mm at 3 mm; the other pad
  6.05 mm). At rest the CS1 pad and the casing both touch; any lift leaves the casing alone,
  a negative lift presses the pad on the ground.

Assumption: ``saturation_force`` (default 5 mN) is not in the paper. The paper's gait needs
the anchors to switch as soon as the actuation force changes direction (its f1 < fa < f2
and f4 < fa < f3), i.e. the CS must reach its limit at a force well below the casing
friction (about 60 mN here); a stiffer CS leaves both casings on the ground and loses the
stroke, which the twin then shows as back-slip.
The pad surfaces never go through the ground: the ground carries the lowest surface.
"""

from __future__ import annotations

from ..params import Param, ParamGroup
from ..reduced_model import interpolate

PARAMS = ParamGroup("cellular", (
    Param("gap_m", "m", 2e-3, "CS2 pad height above the ground at rest (paper: 2 mm)", lo=0.0),
    Param("input_max_m", "m", 3e-3, "CS input limit set by the casing (paper: 3 mm)",
          lo=0.0, lo_open=True),
    Param("saturation_force_n", "N", 0.005,
          "axial force that drives the CS input to its limit (assumption, see module doc)",
          lo=0.0, lo_open=True),
    Param("cs2_output_at_max_m", "m", 5.236e-3, "CS2 output toward the ground at 3 mm input (paper)",
          lo=0.0),
    Param("cs1_lift_low_at_max_m", "m", 3.498e-3, "CS1 smaller pad lift at 3 mm input (paper)", lo=0.0),
    Param("cs1_lift_high_at_max_m", "m", 6.05e-3, "CS1 larger pad lift at 3 mm input (paper)", lo=0.0),
), doc="CS deformation -> pad heights -> contact surface")


class Cellular:
    """Maps the axial force to CS input, CS outputs and which surface of each extreme touches."""

    def __init__(self, params: dict, context) -> None:
        model = context.reduced_model
        self.gap = params["gap_m"]
        self.input_max = params["input_max_m"]
        self.compliance = self.input_max / params["saturation_force_n"]   # [m/N]
        self.cs2_gain = params["cs2_output_at_max_m"] / self.input_max
        self.cs1_low_gain = params["cs1_lift_low_at_max_m"] / self.input_max
        self.cs1_high_gain = params["cs1_lift_high_at_max_m"] / self.input_max
        self.cs2_curve = model.cs2_curve if model else None
        self.cs1_low_curve = model.cs1_low_curve if model else None
        self.cs1_high_curve = model.cs1_high_curve if model else None

    def input_for_force(self, force: float) -> float:
        """CS input [m] produced by axial force ``force`` [N], limited by the casing."""
        u = force * self.compliance
        limit = self.input_max
        return limit if u > limit else (-limit if u < -limit else u)

    def _map(self, curve, gain: float, u: float) -> float:
        """Output for input ``u``; tables are for u >= 0 and mirrored (odd) for pulling."""
        if curve is None:
            return gain * u
        return interpolate(curve, u) if u >= 0.0 else -interpolate(curve, -u)

    def rear_output(self, u: float) -> float:
        """CS2 displacement toward the ground [m] at input ``u`` (negative: lifts)."""
        return self._map(self.cs2_curve, self.cs2_gain, u)

    def front_lift(self, u: float) -> tuple[float, float]:
        """CS1 (low, high) pad lift [m] at input ``u`` (negative: pressed onto the ground)."""
        return (self._map(self.cs1_low_curve, self.cs1_low_gain, u),
                self._map(self.cs1_high_curve, self.cs1_high_gain, u))

    def anchors(self, force: float) -> tuple[bool, bool]:
        """(front pad engaged, rear pad engaged) under axial force ``force`` [N]."""
        u = self.input_for_force(force)
        return self.front_lift(u)[0] <= 0.0, self.rear_output(u) >= self.gap

    def pad_clearances(self, force: float) -> tuple[float, float]:
        """(front, rear) pad height above the ground [m], >= 0 by construction."""
        u = self.input_for_force(force)
        return max(0.0, self.front_lift(u)[0]), max(0.0, self.gap - self.rear_output(u))
