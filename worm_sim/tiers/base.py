"""What all tiers share: the plant state, the pressure source, anchoring and health checks.

State (SI): time ``t`` [s]; gauge pressure ``p`` [Pa]; world positions ``xf`` (front edge of
the front extreme) and ``xr`` (rear edge of the rear extreme) [m], velocities ``vf``/``vr``
[m/s]; the axial force ``force`` [N] the body exerts on the extremes (pushing > 0); which
pads touch (``front_anchor``/``rear_anchor``) and which ends slide.
"""

from __future__ import annotations

import math

from ..effects.friction import IDEAL_HOLD_N
from ..effects.pneumatics import VALVE_VENT

#: |velocity| [m/s] beyond which a run is declared unstable (positions are unbounded: a crawl
#: may go any distance, and a runaway shows in the velocity first)
VELOCITY_BOUND_M_S = 1e2
#: pad height [m] reported for a lifted end when the scene has no cellular effect (nominal)
NOMINAL_LIFT_M = 1e-3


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
        self._last_sign = -1.0       # rest: the body last pulled (front anchored)
        fr = plant.friction
        self._ideal = self.ideal_anchoring or fr is None or fr.ideal
        self._pump_limit = (plant.pneumatics.stall if plant.pneumatics else
                            plant.scene.gait["target_pressure_pa"])

    # -- shared physics -------------------------------------------------------------------
    @property
    def elongation(self) -> float:
        return self.xf - self.xr - self.plant.rest_length

    def supply_step(self, h: float, duty: float, valve: int, volume: float, dvdp: float,
                    volume_rate: float) -> float:
        """Pressure after ``h`` from the pneumatics effect, or an instantaneous ideal supply
        at the gait's target pressure when the scene has no pneumatics."""
        pneu = self.plant.pneumatics
        if pneu is None:
            if valve == VALVE_VENT:
                return 0.0
            return self.plant.scene.gait["target_pressure_pa"] if duty > 0.0 else self.p
        return pneu.step(self.p, h, duty, valve, volume, dvdp, volume_rate)

    def note_command(self, duty: float, valve: int) -> None:
        """Ideal anchoring follows the command: venting contracts, pumping extends."""
        if self._ideal:
            if valve == VALVE_VENT:
                self._last_sign = -1.0
            elif duty > 0.0:
                self._last_sign = 1.0

    def anchors(self, force: float) -> tuple[bool, bool]:
        """(front pad engaged, rear pad engaged) under axial force ``force`` [N].

        With ideal anchoring the CS is driven to its limit in the direction of the last
        command (:meth:`note_command`), so the pads switch exactly with the phase. Otherwise
        the force drives the CS; without the cellular effect its sign decides (the last
        nonzero sign at zero).
        """
        if not self._ideal:
            if force > 0.0:
                self._last_sign = 1.0
            elif force < 0.0:
                self._last_sign = -1.0
        cellular = self.plant.cellular
        if cellular is None:
            return self._last_sign < 0.0, self._last_sign > 0.0
        return cellular.anchors(self._last_sign * IDEAL_HOLD_N if self._ideal else force)

    def limits(self, front: bool, rear: bool) -> tuple[float, float, float, float]:
        """(static, kinetic) friction limits [N] of the front then the rear."""
        fr = self.plant.friction
        if self._ideal:
            hold_f = IDEAL_HOLD_N if front else 0.0
            hold_r = IDEAL_HOLD_N if rear else 0.0
            return hold_f, hold_f, hold_r, hold_r
        sf, kf = fr.limits(front, self.plant.normal_front)
        sr, kr = fr.limits(rear, self.plant.normal_rear)
        return sf, kf, sr, kr

    def check(self) -> bool:
        """Mark the run unstable (with the reason) if the state is not finite or not bounded."""
        values = (self.p, self.xf, self.xr, self.vf, self.vr, self.force)
        if not all(math.isfinite(v) for v in values):
            return self.fail("state is not finite (NaN or inf)")
        if max(abs(self.vf), abs(self.vr)) > VELOCITY_BOUND_M_S:
            return self.fail(f"velocity beyond {VELOCITY_BOUND_M_S} m/s")
        if self.p > 1.5 * self._pump_limit + 1.0:
            return self.fail(f"pressure {self.p:.0f} Pa beyond the pump's reach")
        if self.xf - self.xr <= 0.0:
            return self.fail("body length collapsed to zero")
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
        cellular = self.plant.cellular
        if cellular is None:
            return ((0.0 if self.front_anchor else NOMINAL_LIFT_M),
                    (0.0 if self.rear_anchor else NOMINAL_LIFT_M))
        return cellular.pad_clearances(self._last_sign * IDEAL_HOLD_N if self._ideal else self.force)
