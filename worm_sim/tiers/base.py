"""What all tiers share: the plant state, the pressure source, anchoring and health checks.

A tier reads the plant only through its roles (:mod:`worm_sim.effects.roles`): the actuator's
force, the chamber's pressure, the anchoring's pads and the ground's friction limits, so it
never depends on which effects a scene lists.

State (SI): time ``t`` [s]; gauge pressure ``p`` [Pa]; world positions ``xf`` (front edge of
the front extreme) and ``xr`` (rear edge of the rear extreme) [m], velocities ``vf``/``vr``
[m/s]; the axial force ``force`` [N] the body exerts on the extremes (pushing > 0); which
pads touch (``front_anchor``/``rear_anchor``) and which ends slide.
"""

from __future__ import annotations

import math

from ..vocabulary import Valve
from ..effects.roles import IdealGround

#: |velocity| [m/s] of an end beyond which a run is declared unstable (positions are unbounded:
#: a crawl may go any distance, and a runaway shows in the velocity first)
VELOCITY_BOUND_M_S = 1e2
#: a body longer than this many rest lengths is inconsistent with any bellows
BODY_LENGTH_FACTOR = 10.0
#: relative margin [1] above the pump's stall (or the ideal supply) before a pressure is an error
PRESSURE_TOLERANCE = 0.01


class Tier:
    """Base tier. Subclasses implement :meth:`advance` (one internal step of ``h`` seconds)."""

    name = "?"
    default_step_s = 5e-3
    fixed_step = False           # True: every internal step is exactly default_step_s
    ideal_anchoring = False      # L0: anchors are ideal whatever the scene's friction says

    def __init__(self, plant) -> None:
        self.plant = plant
        self.t = 0.0
        self.p = 0.0
        self.xf = plant.rest_length
        self.xr = 0.0
        self.vf = self.vr = 0.0
        self.force = 0.0
        self.front_anchor, self.rear_anchor = True, False
        self.front_slipping = self.rear_slipping = False
        self.stable, self.unstable_reason = True, ""
        self._cs_direction = 0       # rest: the CS undeformed, the front pad on the ground
        self.ground = IdealGround() if self.ideal_anchoring else plant.ground
        self.chamber = plant.chamber

    # -- shared physics -------------------------------------------------------------------
    @property
    def elongation(self) -> float:
        return self.xf - self.xr - self.plant.rest_length

    def note_command(self, duty: float, valve: int) -> None:
        """The phase sets the direction of the actuation force on the CS: venting pulls,
        pumping (valve closed) pushes, holding leaves the CS where it is."""
        if valve == Valve.VENT:
            self._cs_direction = -1
        elif duty > 0.0:
            self._cs_direction = 1

    def anchors(self, force: float | None = None) -> tuple[bool, bool]:
        """(front pad engaged, rear pad engaged).

        The CS follows the phase (:meth:`note_command`): pushing engages the rear pad and
        lifts the front one, pulling or rest the reverse. A tier whose CS is driven by a
        contact force passes ``force`` [N] (pushing > 0); its direction then sets the CS,
        and a zero force leaves it where it was.
        """
        if force is not None and force != 0.0:
            self._cs_direction = 1 if force > 0.0 else -1
        return self.plant.anchoring.engaged(self._cs_direction)

    def limits(self, front: bool, rear: bool) -> tuple[float, float, float, float]:
        """(static, kinetic) friction limits [N] of the front then the rear."""
        sf, kf = self.ground.limits(front, self.plant.normal_front)
        sr, kr = self.ground.limits(rear, self.plant.normal_rear)
        return sf, kf, sr, kr

    def check(self) -> bool:
        """Mark the run unstable (with the reason) if an invariant is violated: a state that
        is not finite, a pressure below vacuum or above the pump's reach, an end faster than
        any crawl, a body collapsed or stretched beyond any bellows. Positions are checked
        relative to each other, never against a distance travelled."""
        values = (self.p, self.xf, self.xr, self.vf, self.vr, self.force)
        if not all(math.isfinite(v) for v in values):
            return self.fail("state is not finite (NaN or inf)")
        if self.p < -self.chamber.atmosphere_pa:
            return self.fail(f"pressure {self.p:.0f} Pa below vacuum")
        limit = self.chamber.pressure_limit_pa
        if self.p > limit * (1.0 + PRESSURE_TOLERANCE):
            return self.fail(f"pressure {self.p:.0f} Pa beyond the pump's reach ({limit:.0f} Pa)")
        if max(abs(self.vf), abs(self.vr)) > VELOCITY_BOUND_M_S:
            return self.fail(f"velocity beyond {VELOCITY_BOUND_M_S} m/s")
        length = self.xf - self.xr
        if length <= 0.0:
            return self.fail("body length collapsed to zero")
        if length > BODY_LENGTH_FACTOR * self.plant.rest_length:
            return self.fail(f"body length {length:.3f} m beyond {BODY_LENGTH_FACTOR:g} rest lengths")
        return True

    def fail(self, reason: str) -> bool:
        if self.stable:
            self.stable, self.unstable_reason = False, f"{self.name} t={self.t:.4f} s: {reason}"
        return False

    def use_step(self, h: float) -> None:
        """Set the internal step [s] (variable-step tiers only bound it)."""
        self.default_step_s = h

    def advance(self, h: float, duty: float, valve: int) -> None:   # pragma: no cover
        raise NotImplementedError

    def pad_clearances(self) -> tuple[float, float]:
        """(front, rear) pad height above the ground [m]; 0 when touching, never negative."""
        return self.plant.anchoring.clearances(self._cs_direction)
