"""L2: two masses, the pneumatic ODE and Coulomb stick-slip, in one implicit time step.

Unknowns per step: the end velocities ``vf``, ``vr`` at the end of the step. The step is
linearly implicit (semi-implicit Euler):

* pneumatics: backward Euler in closed form (see ``effects.pneumatics``), with the volume
  change from the elongation rate taken implicitly through its linearisation, so the air
  spring ``A^2 (p + pa) / V`` (stiffer than the bellows with a small chamber) cannot
  destabilise the step;
* bellows: spring and damper evaluated at the end of the step (implicit);
* friction: velocity-level Coulomb (Moreau time-stepping). An end sticks (v = 0) when the
  force needed to hold it within the step, momentum included, is within its limit: static if
  it was at rest or its surface has just touched down, kinetic if it was sliding; otherwise
  it slides against the kinetic force. The few stick/slip combinations of two ends are tried
  in order and the first consistent one is taken. Sticking is exact, so there is no chatter
  at the threshold and no drift.

Positions then advance with the new velocities (symplectic Euler). First order in ``h``.

Accuracy guard: the step asked for (``max_step_s``) is only an upper bound. While the pressure
has a transient to resolve (its distance to the quasi-equilibrium with the flows,
``tau |dp/dt|``, above the pressure tolerance), each sub-step is also bounded by the chamber's
time constant ``tau = V / (pa dQ/dp)``; once it sits on that equilibrium (a vented tiny
chamber), the backward-Euler pneumatic step follows it at any step and only the error checks
bound the step. Each sub-step is accepted only if its error estimates are within tolerance: for
the pressure, the larger of (a) the gap between the linearised pressure the forces used and the
nonlinear pneumatic step redone with the end-of-step volume rate (the coupling error) and (b)
step doubling of that pneumatic step, against ``PRESSURE_RTOL * max(|p|, p_target)``; for the
positions, symplectic Euler against the trapezoidal rule, ``h/2 |v1 - v0|``, against
``POSITION_RTOL * e_free(p_target)``. A sub-step that fails, or would put the pressure below
vacuum, is redone smaller. The next step comes from the error of the last one,
``h (0.9 / sqrt(err))`` within [1/10, 2] (both estimates are O(h^2)); it carries over between
calls and is not lost when a step was cut short by the end of the interval, which is split into
equal sub-steps. A sub-step that cannot be made accurate above ``MIN_STEP_S`` ends the run as
unstable, with the reason. The tolerances are set so that every scene of the stability tests
stays within 1 % of the converged displacement at any ``max_step_s``.
"""

from __future__ import annotations

import math

from .base import Tier

#: local pressure error allowed per step, relative to max(|p|, the gait's target pressure)
PRESSURE_RTOL = 2e-4
#: local position error allowed per step, relative to the free elongation at the target pressure
POSITION_RTOL = 1e-4
#: smallest sub-step [s] the guard may take before it declares the run inaccurate
MIN_STEP_S = 1e-11
#: the step may grow by at most this factor after an accepted step, shrink by at most 1/10
GROW, SHRINK = 2.0, 0.1


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


class DynamicTier(Tier):
    """L2 dynamic tier."""

    name = "L2"
    default_step_s = 2e-3

    def __init__(self, plant) -> None:
        super().__init__(plant)
        self.front_stuck = self.rear_stuck = True
        self._h_next = math.inf
        self._p_scale = plant.scene.gait["target_pressure_pa"]
        self._length_scale = plant.actuator.free_elongation(self._p_scale)
        self._guarded = self.chamber.resolves_flows
        self.rejected_steps = 0
        self._bind_roles()

    def _bind_roles(self) -> None:
        """Read the roles once: their constants and bound methods, in one tuple (an instance
        with more than 30 attributes loses CPython's compact attribute storage, and every
        attribute read gets slower), and the pads with their friction limits in each phase
        direction (the anchoring maps a direction to the pads, the ground the pads to limits,
        and neither changes during a run). A step then makes no look-up through the plant."""
        plant, actuator, chamber = self.plant, self.plant.actuator, self.chamber
        self._bound = (actuator.stiffness, actuator.damping, actuator.free_elongation,
                       actuator.free_elongation_slope, chamber.predict, -chamber.atmosphere_pa,
                       plant.mass_front, plant.mass_rear, plant.along_front, plant.along_rear,
                       plant.rest_length)
        # the accuracy guard's (step_doubled, time_constant, rate) of a chamber of flows
        self._flow_methods = ((chamber.step_doubled, chamber.time_constant, chamber.rate)
                              if self._guarded else None)
        self._pads = {}
        for direction in (-1, 0, 1):
            front, rear = plant.anchoring.engaged(direction)
            self._pads[direction] = front, rear, self.limits(front, rear)

    def advance(self, h: float, duty: float, valve: int) -> None:
        """Advance ``h`` [s] in sub-steps the accuracy guard accepts (see the module doc)."""
        self.note_command(duty, valve)
        # the phase sets the pads for the whole call (Tier.anchors, read from the bound table)
        front, rear, limits = self._pads[self._cs_direction]
        guarded, volume_of, rest_length = self._guarded, self.chamber.volume, self.plant.rest_length
        t_end = self.t + h
        while self.t < t_end:
            proposal = self._h_next
            remaining = t_end - self.t
            if proposal < remaining:
                # equal sub-steps to the end of the interval, no sliver left over
                dt = remaining / math.ceil(remaining / proposal - 1e-9)
            else:
                dt = remaining
            if guarded:
                chamber = volume_of(self.xf - self.xr - rest_length)
                dt = min(dt, self._pressure_step_cap(duty, valve, *chamber))
            else:
                chamber = None
            last = remaining - dt < 1e-9 * h
            if last:
                dt = remaining
            err, result = self._trial(dt, duty, valve, front, rear, limits, chamber)
            if err <= 1.0:
                self._commit(dt, *result)
                if last:
                    self.t = t_end                  # no round-off drift of the clock
                factor = GROW if err == 0.0 else min(GROW, 0.9 / math.sqrt(err))
                # a step cut short by the end of the interval or the time-constant cap says
                # nothing against the step the controller proposed: keep it for the next one
                self._h_next = max(dt * factor, proposal if factor >= 1.0 else 0.0, MIN_STEP_S)
                continue
            self.rejected_steps += 1
            if dt <= MIN_STEP_S:
                self.fail(f"accuracy guard: the pressure error stays above {PRESSURE_RTOL:g} of "
                          f"its scale at the smallest step {MIN_STEP_S:g} s")
                return
            factor = SHRINK if not math.isfinite(err) else max(SHRINK, min(0.5, 0.9 / math.sqrt(err)))
            self._h_next = max(dt * factor, MIN_STEP_S)
        self.check()

    def _pressure_step_cap(self, duty: float, valve: int, volume: float, dv_de: float) -> float:
        """Upper bound [s] of the next step from the chamber's time constant ``tau``, for the
        chamber's ``volume`` [m^3] and its slope ``dv_de`` [m^2] at the current elongation.

        The bound only matters while the pressure still has a transient to resolve: once it
        is in quasi-equilibrium with the flows (its distance to that equilibrium,
        ``tau |dp/dt|``, below the pressure tolerance), the backward-Euler pneumatic step
        follows the slowly moving equilibrium at any step, and the error checks alone decide.
        """
        _, time_constant, rate_of = self._flow_methods
        tau = time_constant(self.p, duty, valve, volume, 1e-2 * self._p_scale)
        if tau >= self._h_next:
            return tau                              # not binding: skip the equilibrium test
        rate = rate_of(self.p, duty, valve, volume, dv_de * (self.vf - self.vr))
        if tau * abs(rate) <= PRESSURE_RTOL * max(abs(self.p), self._p_scale):
            return math.inf
        return tau

    def _commit(self, h: float, vf1: float, vr1: float, p1: float, force: float, front: bool,
                rear: bool) -> None:
        self.vf, self.vr = vf1, vr1
        self.xf += h * vf1
        self.xr += h * vr1
        self.p, self.force = p1, force
        self.front_anchor, self.rear_anchor = front, rear
        self.front_stuck, self.rear_stuck = vf1 == 0.0, vr1 == 0.0
        self.front_slipping, self.rear_slipping = not self.front_stuck, not self.rear_stuck
        self.t += h

    def _trial(self, h: float, duty: float, valve: int, front: bool, rear: bool,
               limits: tuple[float, float, float, float],
               chamber: tuple[float, float] | None) -> tuple[float, tuple]:
        """One linearly implicit step of ``h`` [s] from the current state, not yet taken, with
        the pads ``front``/``rear`` engaged or not, their friction ``limits`` [N] and the
        chamber's (volume [m^3], dV/de [m^2]) (None when unguarded): (normalised error
        estimate, <= 1 to accept and inf if an invariant is violated; the arguments of
        :meth:`_commit`)."""
        (k, damping, free_elongation, free_elongation_slope, predict, vacuum_pa, mass_front,
         mass_rear, along_front, along_rear, rest_length) = self._bound
        vf0, vr0, p0 = self.vf, self.vr, self.p
        e = self.xf - self.xr - rest_length
        u0 = vf0 - vr0
        volume, dv_de = chamber if chamber is not None else (0.0, 0.0)
        # beta: -dp/de of the sealed chamber [Pa/m], 0 for a prescribed supply
        p_pred, beta = predict(p0, h, duty, valve, volume, dv_de, u0)
        sf, kf, sr, kr = limits
        # static if at rest, or if the surface has just touched down (a pad landing)
        cap_f = sf if self.front_stuck or front != self.front_anchor else kf
        cap_r = sr if self.rear_stuck or rear != self.rear_anchor else kr
        f_star = k * (free_elongation(p_pred) - e)
        stiff = h * k * (1.0 + free_elongation_slope(p0) * beta) + damping
        af, ar = mass_front / h, mass_rear / h
        bf = af * vf0 + f_star + along_front
        br = ar * vr0 - f_star + along_rear
        vf1 = vr1 = 0.0
        if abs(bf) <= cap_f and abs(br) <= cap_r:
            pass                                            # both stick
        else:
            vf_slide = (bf - kf * _sign(bf)) / (af + stiff)
            vr_slide = (br - kr * _sign(br)) / (ar + stiff)
            if abs(bf) > cap_f and abs(br + stiff * vf_slide) <= cap_r:
                vf1 = vf_slide                              # front slides, rear sticks
            elif abs(br) > cap_r and abs(bf + stiff * vr_slide) <= cap_f:
                vr1 = vr_slide                              # rear slides, front sticks
            else:                                           # both slide
                rhs_f = bf - kf * _sign(bf + stiff * vr_slide)
                rhs_r = br - kr * _sign(br + stiff * vf_slide)
                det = af * ar + stiff * (af + ar)
                vf1 = ((ar + stiff) * rhs_f + stiff * rhs_r) / det
                vr1 = (stiff * rhs_f + (af + stiff) * rhs_r) / det
        u1 = vf1 - vr1
        p_linear = p_pred - beta * h * u1
        if chamber is None:
            return 0.0, (vf1, vr1, p_linear, f_star - stiff * u1, front, rear)
        # the pressure again, now with the nonlinear step and the end-of-step volume rate;
        # its gap to the linearised pressure the forces used is the coupling error, and the
        # same step done as two halves gives the pneumatic integration error
        rate = dv_de * u1
        step_doubled, _, _ = self._flow_methods
        p1, p_two = step_doubled(p0, h, duty, valve, volume, rate)
        result = (vf1, vr1, p1, f_star - stiff * u1, front, rear)
        if not (math.isfinite(p_linear) and p_linear >= vacuum_pa):
            return math.inf, result
        gap = max(abs(p_linear - p1), abs(p_two - p1))
        # positions: symplectic Euler against the trapezoidal rule, h/2 |v1 - v0| per end
        slip = 0.5 * h * max(abs(vf1 - vf0), abs(vr1 - vr0))
        return max(gap / (PRESSURE_RTOL * max(abs(p1), self._p_scale)),
                   slip / (POSITION_RTOL * self._length_scale)), result
