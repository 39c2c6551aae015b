"""L3: MuJoCo 3D contact of casings and pads, with the same pneumatics and cellular effects.

Every MuJoCo step: the pneumatics advance the pressure (as in L2, volume from the actual
elongation); the bellows are a tendon spring between the extremes, whose rest length
is set to the free elongation ``e_free(p)`` and whose stiffness includes the sealed chamber's
air spring (so the pressure follows the elongation within the step, as in L2); the axial force sets the CS outputs, which move
the pad geoms. MuJoCo integrates the rest (contact, friction, gravity, the casings lifting
when a pad pushes down).
"""

from __future__ import annotations

from ..effects.contact3d import CASING_HALF, FRONT_PAD_HALF_Z, REAR_PAD_HALF_Z
from .base import Tier

#: speed [m/s] above which an end counts as slipping (MuJoCo's soft contacts creep slightly)
SLIP_SPEED_M_S = 1e-4


class MujocoTier(Tier):
    """L3 MuJoCo tier; needs the scene's ``contact3d`` and Coulomb ``friction`` effects."""

    name = "L3"
    fixed_step = True

    def __init__(self, plant) -> None:
        if plant.contact3d is None:
            raise ValueError("tier: L3 needs the contact3d effect in the scene (e.g. scene flat3d)")
        super().__init__(plant)
        self.model, self.data = plant.contact3d.build(plant, plant.friction)
        self.default_step_s = self.model.opt.timestep
        self._mj_step = plant.contact3d.mujoco.mj_step
        m = self.model
        self._qf, self._qr = (m.jnt_qposadr[m.joint(n).id] for n in ("front_x", "rear_x"))
        self._vf, self._vr = (m.jnt_dofadr[m.joint(n).id] for n in ("front_x", "rear_x"))
        self._spring = m.tendon("bellows").id
        self._front_pad = m.geom("front_pad").id
        self._rear_pad = m.geom("rear_pad").id
        self._cs_tau = plant.contact3d.params["cs_time_constant_s"]
        self._pad_offset = [0.0, 0.0]       # current (front lift, rear output) of the pads [m]
        self._pad_z = (-CASING_HALF[2] + FRONT_PAD_HALF_Z,
                       -CASING_HALF[2] + (plant.cellular.gap if plant.cellular else 0.002) + REAR_PAD_HALF_Z)

    def fail(self, reason: str) -> bool:
        return super().fail(reason + " (MuJoCo integrates springs explicitly: a stiff air spring or"
                            " bellows needs a smaller contact3d.timestep_s)")

    def use_step(self, h: float) -> None:
        """MuJoCo steps at a fixed ``h`` [s]."""
        self.model.opt.timestep = h
        self.default_step_s = h

    def advance(self, h: float, duty: float, valve: int) -> None:
        """One MuJoCo step of the model's time step ``h`` (Twin steps fixed-step tiers exactly)."""
        plant, m, d = self.plant, self.model, self.data
        bellows, pneu, cellular = plant.bellows, plant.pneumatics, plant.cellular
        qpos, qvel = d.qpos, d.qvel
        e = float(qpos[self._qf] - qpos[self._qr])
        u = float(qvel[self._vf] - qvel[self._vr])
        self.note_command(duty, valve)
        k = bellows.stiffness
        if pneu is not None and not pneu.ideal:
            # as in L2: the sealed chamber's dp/de goes into the spring, so the air spring is
            # integrated by MuJoCo with the bellows instead of lagging one step behind it
            volume, dv_de = pneu.volume(e)
            beta = (self.p + pneu.pa) * dv_de / volume
            p_star = pneu.step(self.p, h, duty, valve, volume, 0.0, dv_de * u) + beta * h * u
        else:
            beta, p_star = 0.0, self.supply_step(h, duty, valve, 0.0, 0.0, 0.0)
        e_free = bellows.free_elongation(p_star)
        air = k * bellows.free_elongation_slope(p_star) * beta       # air-spring stiffness [N/m]
        self.force = k * (e_free - e) - bellows.damping * u
        front, rear = self.anchors(self.force)
        if cellular is not None:
            cs_u = cellular.input_for_force(self.force)
            alpha = h / (self._cs_tau + h)          # backward-Euler first-order lag
            off = self._pad_offset
            off[0] += alpha * (cellular.front_lift(cs_u)[0] - off[0])
            off[1] += alpha * (cellular.rear_output(cs_u) - off[1])
            m.geom_pos[self._front_pad, 2] = self._pad_z[0] + off[0]
            m.geom_pos[self._rear_pad, 2] = self._pad_z[1] - off[1]
        m.tendon_stiffness[self._spring] = k + air
        m.tendon_lengthspring[self._spring] = (k * e_free + air * e) / (k + air)
        self._mj_step(m, d)
        self.t += h
        self.xr = float(qpos[self._qr])
        self.xf = float(qpos[self._qf]) + plant.rest_length
        self.p = p_star - beta * (self.xf - self.xr - plant.rest_length - e)
        if pneu is not None and self.p < -pneu.pa:
            self.p = -pneu.pa
        self.vr, self.vf = float(qvel[self._vr]), float(qvel[self._vf])
        self.front_anchor, self.rear_anchor = front, rear
        self.front_slipping = abs(self.vf) > SLIP_SPEED_M_S
        self.rear_slipping = abs(self.vr) > SLIP_SPEED_M_S
        self.check()
