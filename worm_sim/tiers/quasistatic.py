"""L0 (kinematic) and L1 (quasi-static force balance).

Both move the ends so that the body is in force balance at every instant, with no inertia:

* the bellows push the extremes with ``F = k (e_free(p) - e)``;
* an end stays while the force on it (``F`` on the front, ``-F`` on the rear, plus gravity
  along a slope) is within its friction limit, static if it was at rest or its surface has
  just touched down (a pad landing at the phase change), kinetic if sliding;
* the pads switch with the phase (see ``effects.cellular``), so within each monotone pressure
  ramp the surfaces are fixed and the result does not depend on the number of increments;
* when ``F`` leaves the band both ends allow, the end with the smaller limit yields and slides
  until ``F`` is back at its kinetic limit (equal limits: both ends share the motion, so a
  symmetric robot creates no distance). No band at all (a slope steeper than the friction)
  has no quasi-static answer: the run is marked unstable.

L0 is the same update with ideal anchoring: the engaged pad holds, the other end offers no
resistance, so the distance per cycle equals the free elongation (the paper's model). L1
uses the scene's friction, so slip and lost elongation appear. Neither has a time scale of
its own; the pressure comes from the scene's pneumatics.
"""

from __future__ import annotations

from .base import Tier

#: forces within this of each other [N] count as equal limits (both ends yield)
TIE_N = 1e-12


class QuasiStaticTier(Tier):
    """Shared quasi-static update; :meth:`cycle` is the fast per-cycle path."""

    default_step_s = 5e-3

    def advance(self, h: float, duty: float, valve: int) -> None:
        """Pressure step, then force balance. The chamber's compliance includes the volume the
        elongation adds only while an end slides (the elongation then follows the pressure);
        if the sliding state changes during the step, the step is redone once with the other."""
        actuator, chamber = self.plant.actuator, self.chamber
        volume, dv_de = chamber.volume(self.elongation)
        grow = dv_de * actuator.free_elongation_slope(self.p)
        saved = (self.p, self.xf, self.xr, self.force, self.front_anchor, self.rear_anchor,
                 self.front_slipping, self.rear_slipping, self._cs_direction)
        self.note_command(duty, valve)
        sliding = self.front_slipping or self.rear_slipping
        self.p = chamber.step(self.p, h, duty, valve, volume, grow if sliding else 0.0, 0.0)
        self.settle()
        if (self.front_slipping or self.rear_slipping) != sliding:
            (self.p, self.xf, self.xr, self.force, self.front_anchor, self.rear_anchor,
             self.front_slipping, self.rear_slipping, self._cs_direction) = saved
            self.note_command(duty, valve)
            self.p = chamber.step(self.p, h, duty, valve, volume, 0.0 if sliding else grow, 0.0)
            self.settle()
        self.t += h
        self.vf, self.vr = (self.xf - saved[1]) / h, (self.xr - saved[2]) / h
        self.check()

    def settle(self) -> None:
        """Move the ends to force balance at the current pressure ``self.p``."""
        plant = self.plant
        k = plant.actuator.stiffness
        e = self.xf - self.xr - plant.rest_length
        e_free = plant.actuator.free_elongation(self.p)
        trial = k * (e_free - e)
        front, rear = self.anchors()
        sf, kf, sr, kr = self.limits(front, rear)
        gf, gr = plant.along_front, plant.along_rear
        # a surface that has just touched down starts at rest: it holds with static friction
        cap_f = kf if self.front_slipping and front == self.front_anchor else sf
        cap_r = kr if self.rear_slipping and rear == self.rear_anchor else sr
        hi_f, lo_f = cap_f - gf, -cap_f - gf          # band of F the front allows
        hi_r, lo_r = gr + cap_r, gr - cap_r           # band of F the rear allows
        self.front_anchor, self.rear_anchor = front, rear
        if max(lo_f, lo_r) > min(hi_f, hi_r):
            self.fail("no quasi-static equilibrium: gravity along the slope exceeds the friction")
            return
        if trial > min(hi_f, hi_r):
            yield_f, yield_r = hi_f <= hi_r + TIE_N, hi_r <= hi_f + TIE_N
            level = min(kf - gf if yield_f else hi_f, gr + kr if yield_r else hi_r)
        elif trial < max(lo_f, lo_r):
            yield_f, yield_r = lo_f >= lo_r - TIE_N, lo_r >= lo_f - TIE_N
            level = max(-kf - gf if yield_f else lo_f, gr - kr if yield_r else lo_r)
        else:
            self.front_slipping = self.rear_slipping = False
            self.force = trial
            return
        if level < max(lo_f, lo_r) - TIE_N or level > min(hi_f, hi_r) + TIE_N:
            self.fail("no quasi-static equilibrium while sliding: the slope exceeds the kinetic friction")
            return
        de = (e_free - level / k) - e
        share = 0.5 if (yield_f and yield_r) else 1.0
        if yield_f:
            self.xf += share * de
        if yield_r:
            self.xr -= share * de
        self.front_slipping, self.rear_slipping = yield_f, yield_r
        self.force = level

    def cycle(self, peak_pa: float, increments: int) -> tuple[float, float, float, float]:
        """One quasi-static cycle 0 -> ``peak_pa`` -> 0 in ``increments`` equal pressure steps
        per ramp. Returns (displacement, elongation, back-slip in extension, back-slip in
        contraction) [m]; the time does not advance."""
        xf0 = self.xf
        peak_e = self.elongation
        back_ext = back_con = 0.0
        for i in range(1, 2 * increments + 1):
            frac = i / increments if i <= increments else (2 * increments - i) / increments
            xf, xr = self.xf, self.xr
            self.note_command(1.0 if i <= increments else 0.0, 0 if i <= increments else 1)
            self.p = peak_pa * frac
            self.settle()
            if i <= increments:
                back_ext += max(0.0, xr - self.xr)
                peak_e = max(peak_e, self.elongation)
            else:
                back_con += max(0.0, xf - self.xf)
        self.front_slipping = self.rear_slipping = False
        self.check()
        return self.xf - xf0, peak_e, back_ext, back_con


class KinematicTier(QuasiStaticTier):
    """L0: ideal anchors; distance per cycle = elongation."""

    name = "L0"
    ideal_anchoring = True

    def cycle(self, peak_pa: float, increments: int = 1) -> tuple[float, float, float, float]:
        """Closed form: the rear holds while extending, the front while contracting."""
        e = self.plant.actuator.free_elongation(peak_pa)
        self.xf += e
        self.xr += e
        return e, e, 0.0, 0.0


class ForceBalanceTier(QuasiStaticTier):
    """L1: the actuator's elastic force against the friction at each extreme."""

    name = "L1"
