"""Cellular anchoring: the CS deformation sets pad heights, which decide what touches the ground.

Paper mechanism: the actuation force compresses both cellular structures in X. Pushing
(inflation) makes CS2 (normal cells, rear) expand down onto the ground and CS1 (re-entrant,
front) lift; on deflation "the direction of the actuation force and the move direction of
cellular structures will all change". Model:

* CS input: the casing stroke. The inner structure of the casing limits the input to
  ``input_max`` (3 mm, paper), and the actuation force of the phase (the pressure on the end
  cap, ``p * A`` = 2.1 N at 3 kPa, far above the force a 2x2 TPU lattice needs to deform) drives
  it to that stop: ``u = input_max * direction``, ``direction`` +1 while the phase pushes
  (pumping), -1 while it pulls (venting), unchanged while holding, 0 at rest (undeformed). So
  the pads switch exactly with the phase, through no force threshold and no dead band: CS2's
  5.236 mm output at the stop clears its 2 mm gap, CS1's 3.498 mm lift clears the ground.
* CS2 output toward the ground ``= cs2_output_at_max * u / input_max`` (5.236 mm at 3 mm),
  or the reduced-model table. The rear pad touches when that output reaches the 2 mm gap;
  beyond it the pad carries the rear and lifts the casing.
* CS1 pad lift ``= cs1_lift_low_at_max * u / input_max`` (3.498 mm at 3 mm; the other pad
  6.05 mm). At rest the CS1 pad and the casing both touch; any lift leaves the casing alone,
  a negative lift presses the pad on the ground.

The transit between the stops is taken as instantaneous: it lasts while the actuation force
reverses its direction, a time no tier resolves. The pad surfaces never go through the ground:
the ground carries the lowest surface.
"""

from __future__ import annotations

from ..params import Param, ParamGroup
from ..reduced_model import interpolate

PARAMS = ParamGroup("cellular", (
    Param("gap_m", "m", 2e-3, "CS2 pad height above the ground at rest (paper: 2 mm)", lo=0.0),
    Param("input_max_m", "m", 3e-3, "CS input stroke, limited by the casing (paper: 3 mm)",
          lo=0.0, lo_open=True),
    Param("cs2_output_at_max_m", "m", 5.236e-3, "CS2 output toward the ground at 3 mm input (paper)",
          lo=0.0),
    Param("cs1_lift_low_at_max_m", "m", 3.498e-3, "CS1 smaller pad lift at 3 mm input (paper)", lo=0.0),
    Param("cs1_lift_high_at_max_m", "m", 6.05e-3, "CS1 larger pad lift at 3 mm input (paper)", lo=0.0),
), doc="CS stroke -> pad heights -> contact surface")


def _direction(x: float) -> int:
    return 1 if x > 0.0 else (-1 if x < 0.0 else 0)


class Cellular:
    """Maps the CS input (the casing stroke) to CS outputs and the surface of each extreme
    (the plant's ``anchoring`` role: the phase's direction drives the input to its stop)."""

    ROLE = "anchoring"

    def __init__(self, params: dict, context) -> None:
        model = context.reduced_model
        self.gap = params["gap_m"]
        self.input_max = params["input_max_m"]
        self.cs2_gain = params["cs2_output_at_max_m"] / self.input_max
        self.cs1_low_gain = params["cs1_lift_low_at_max_m"] / self.input_max
        self.cs1_high_gain = params["cs1_lift_high_at_max_m"] / self.input_max
        self.cs2_curve = model.cs2_curve if model else None
        self.cs1_low_curve = model.cs1_low_curve if model else None
        self.cs1_high_curve = model.cs1_high_curve if model else None

    def input_for_direction(self, direction: int) -> float:
        """CS input [m] when the actuation force pushes (+1), pulls (-1) or is absent (0): the
        casing stop on that side."""
        return self.input_max * direction

    @property
    def gap_m(self) -> float:
        """CS2 pad height above the ground at rest [m]."""
        return self.gap

    def engaged(self, direction: int) -> tuple[bool, bool]:
        """(front pad engaged, rear pad engaged) with the CS at the stop of ``direction``."""
        return self.anchors(self.input_for_direction(direction))

    def clearances(self, direction: int) -> tuple[float, float]:
        """(front, rear) pad height above the ground [m] with the CS at the stop of ``direction``."""
        return self.pad_clearances(self.input_for_direction(direction))

    def pad_targets(self, direction: int) -> tuple[float, float]:
        """(CS1 smaller pad lift, CS2 output toward the ground) [m] at the stop of ``direction``."""
        u = self.input_for_direction(direction)
        return self.front_lift(u)[0], self.rear_output(u)

    def input_for_force(self, force: float) -> float:
        """CS input [m] under an actuation force ``force`` [N] (pushing > 0): the stop on the
        force's side, 0 without force."""
        return self.input_for_direction(_direction(force))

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

    def anchors(self, u: float) -> tuple[bool, bool]:
        """(front pad engaged, rear pad engaged) at CS input ``u`` [m]."""
        return self.front_lift(u)[0] <= 0.0, self.rear_output(u) >= self.gap

    def pad_clearances(self, u: float) -> tuple[float, float]:
        """(front, rear) pad height above the ground [m] at CS input ``u``, >= 0 by construction."""
        return max(0.0, self.front_lift(u)[0]), max(0.0, self.gap - self.rear_output(u))
