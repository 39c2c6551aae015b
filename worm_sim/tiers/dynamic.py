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
  it was at rest, kinetic if it was sliding; otherwise it slides against the kinetic force.
  The few stick/slip combinations of two ends are tried in order and the first consistent
  one is taken. Sticking is exact, so there is no chatter at the threshold and no drift.

Positions then advance with the new velocities (symplectic Euler). First order in ``h``.
"""

from __future__ import annotations

from .base import Tier


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


class DynamicTier(Tier):
    """L2 dynamic tier."""

    name = "L2"
    default_step_s = 2e-3

    def __init__(self, plant) -> None:
        super().__init__(plant)
        self.front_stuck = self.rear_stuck = True

    def advance(self, h: float, duty: float, valve: int) -> None:
        plant = self.plant
        bellows, pneu = plant.bellows, plant.pneumatics
        k, c = bellows.stiffness, bellows.damping
        e = self.xf - self.xr - plant.rest_length
        u0 = self.vf - self.vr
        p0 = self.p
        self.note_command(duty, valve)
        if pneu is not None and not pneu.ideal:
            volume, dv_de = pneu.volume(e)
            beta = (p0 + pneu.pa) * dv_de / volume         # -dp/de of a sealed chamber [Pa/m]
            p_pred = pneu.step(p0, h, duty, valve, volume, 0.0, dv_de * u0) + beta * h * u0
        else:
            beta = 0.0
            p_pred = self.supply_step(h, duty, valve, 0.0, 0.0, 0.0)
        front, rear = self.anchors(k * (bellows.free_elongation(p0) - e) - c * u0)
        sf, kf, sr, kr = self.limits(front, rear)
        cap_f = sf if self.front_stuck else kf
        cap_r = sr if self.rear_stuck else kr
        f_star = k * (bellows.free_elongation(p_pred) - e)
        stiff = h * k * (1.0 + bellows.free_elongation_slope(p0) * beta) + c
        af, ar = plant.mass_front / h, plant.mass_rear / h
        bf = af * self.vf + f_star + plant.along_front
        br = ar * self.vr - f_star + plant.along_rear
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
        self.vf, self.vr = vf1, vr1
        self.xf += h * vf1
        self.xr += h * vr1
        self.p = p_pred - beta * h * u1
        if pneu is not None and self.p < -pneu.pa:
            self.p = -pneu.pa
        self.force = f_star - stiff * u1
        self.front_anchor, self.rear_anchor = front, rear
        self.front_stuck, self.rear_stuck = vf1 == 0.0, vr1 == 0.0
        self.front_slipping, self.rear_slipping = not self.front_stuck, not self.rear_stuck
        self.t += h
        self.check()
