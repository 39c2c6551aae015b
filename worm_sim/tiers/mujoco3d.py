"""L3: MuJoCo 3D contact of casings and pads, with the same pneumatics and cellular effects.

Every MuJoCo step: the pneumatics advance the pressure (as in L2, volume from the actual
elongation); the bellows are a tendon spring between the extremes, whose rest length
is set to the free elongation ``e_free(p)`` and whose stiffness includes the sealed chamber's
air spring (so the pressure follows the elongation within the step, as in L2); the axial
force sets the CS outputs, which place the pad geoms (through the CS lag); each end's friction is its static coefficient while it
is at rest and its kinetic one while it slides. MuJoCo integrates the rest: contact,
friction, gravity along the tilted ground, the casings lifting when a pad carries them.

Invariants checked every step (a violation marks the run unstable with the reason, and the
twin stops): a finite, bounded state (``Tier.check``); MuJoCo did not reset the state after
invalid accelerations; nothing sinks more than :data:`PENETRATION_LIMIT_M` into the ground;
the kinetic energy stays below what the sources could have supplied (the chamber's work on
one stroke at the highest pressure reached, the pads lifting the robot by their full stroke, and
the potential energy gravity has released since the start).
"""

from __future__ import annotations

import numpy as np

from ..effects.contact3d import DEFAULT_GAP_M
from .base import Tier

#: speed [m/s] above which an end counts as slipping (and takes its kinetic coefficient)
SLIP_SPEED_M_S = 1e-4
#: depth [m] below the ground beyond which a surface has gone through it; the weight sinks
#: the default soft contact (4 ms time constant) by about 0.15 mm
PENETRATION_LIMIT_M = 1e-3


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
        qadr = {n: int(m.jnt_qposadr[m.joint(n).id]) for n in
                ("front_x", "rear_x", "front_z", "rear_z")}
        self._qf, self._qr = qadr["front_x"], qadr["rear_x"]
        self._qz = (qadr["front_z"], qadr["rear_z"])
        self._vf, self._vr = (int(m.jnt_dofadr[m.joint(n).id]) for n in ("front_x", "rear_x"))
        self._spring = m.tendon("bellows").id
        self._front_pad, self._rear_pad = m.geom("front_pad").id, m.geom("rear_pad").id
        self._pad_rest_z = (float(m.geom_pos[self._front_pad, 2]), float(m.geom_pos[self._rear_pad, 2]))
        self._pad_offset = [0.0, 0.0]       # CS (front lift, rear output) the pads are at [m]
        self._cs_tau = plant.contact3d.params["cs_time_constant_s"]
        self._gap = plant.cellular.gap if plant.cellular else DEFAULT_GAP_M
        fr = plant.friction
        # (casing geom, pad geom) of each end, and (static, kinetic) of (casing, pad)
        self._geoms = ((m.geom("front_casing").id, m.geom("front_pad").id),
                       (m.geom("rear_casing").id, m.geom("rear_pad").id))
        self._mu = ((fr.casing[0], fr.pad[0]), (fr.casing[1], fr.pad[1]))
        self._set_friction(0, True)
        self._set_friction(1, True)
        self._stuck = [True, True]
        # gravity potential = -(weights . qpos) + const; the source-energy terms of the bound
        gravity, weights = m.opt.gravity, np.zeros(m.nq)
        for body in ("front", "rear"):
            mass = float(m.body_subtreemass[m.body(body).id])
            weights[qadr[f"{body}_x"]] = mass * gravity[0]
            weights[qadr[f"{body}_z"]] = mass * gravity[2]
        self._weights = weights
        # the pads are kinematic: the most they can give is lifting both extremes by the stroke
        self._cs_energy = self._cs_stroke() * float(m.body_subtreemass[0]) * float(np.linalg.norm(gravity))
        self._peak_p = 0.0
        self._mj_time = float(self.data.time)

    def _cs_stroke(self) -> float:
        """Largest CS output [m] any input can ask for (the casing limits the input)."""
        cellular = self.plant.cellular
        if cellular is None:
            return 0.0
        u = cellular.input_max
        return max(abs(cellular.rear_output(u)), abs(cellular.rear_output(-u)),
                   *map(abs, cellular.front_lift(u)), *map(abs, cellular.front_lift(-u)))

    def _set_friction(self, end: int, stuck: bool) -> None:
        """Static (``stuck``) or kinetic coefficients on end ``end`` (0 front, 1 rear)."""
        mu_casing, mu_pad = self._mu[0 if stuck else 1]
        casing, pad = self._geoms[end]
        self.model.geom_friction[casing, 0] = mu_casing
        self.model.geom_friction[pad, 0] = mu_pad

    def fail(self, reason: str) -> bool:
        return super().fail(reason + " (MuJoCo integrates springs explicitly: a stiff air spring or"
                            " bellows needs a smaller contact3d.timestep_s)")

    def use_step(self, h: float) -> None:
        """MuJoCo steps at a fixed ``h`` [s]."""
        self.model.opt.timestep = h
        self.default_step_s = h

    def heights(self) -> tuple[float, float, float, float]:
        """Bottoms [m] above the ground of (front casing, front pad, rear casing, rear pad)."""
        q = self.data.qpos
        fz, rz = float(q[self._qz[0]]), float(q[self._qz[1]])
        lift, output = self._pad_offset
        return fz, fz + lift, rz, rz + self._gap - output

    def pad_clearances(self) -> tuple[float, float]:
        """(front, rear) pad height above the ground [m], from MuJoCo's state; 0 in contact."""
        _, front, _, rear = self.heights()
        return max(0.0, front), max(0.0, rear)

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
        if cellular is not None:
            cs_u = cellular.input_for_force(self.force)
            alpha = h / (self._cs_tau + h)          # backward-Euler first-order lag
            off = self._pad_offset
            off[0] += alpha * (cellular.front_lift(cs_u)[0] - off[0])
            off[1] += alpha * (cellular.rear_output(cs_u) - off[1])
            m.geom_pos[self._front_pad, 2] = self._pad_rest_z[0] + off[0]
            m.geom_pos[self._rear_pad, 2] = self._pad_rest_z[1] - off[1]
        stuck = self._stuck
        for end, slipping in enumerate((self.front_slipping, self.rear_slipping)):
            if stuck[end] == slipping:
                stuck[end] = not slipping
                self._set_friction(end, stuck[end])
        m.tendon_stiffness[self._spring] = k + air
        m.tendon_lengthspring[self._spring] = (k * e_free + air * e) / (k + air)
        self._mj_step(m, d)
        self.t += h
        self._mj_time += h
        self.xr = float(qpos[self._qr])
        self.xf = float(qpos[self._qf]) + plant.rest_length
        self.p = p_star - beta * (self.xf - self.xr - plant.rest_length - e)
        if pneu is not None and self.p < -pneu.pa:
            self.p = -pneu.pa
        self._peak_p = max(self._peak_p, self.p)
        self.vr, self.vf = float(qvel[self._vr]), float(qvel[self._vf])
        self.front_slipping = abs(self.vf) > SLIP_SPEED_M_S
        self.rear_slipping = abs(self.vr) > SLIP_SPEED_M_S
        front_casing, front_pad, rear_casing, rear_pad = self.heights()
        self.front_anchor, self.rear_anchor = front_pad < 0.0, rear_pad < 0.0
        if self.check():
            self._check_contact(min(front_casing, rear_casing))

    def _check_contact(self, lowest: float) -> bool:
        """MuJoCo-specific invariants (see the module doc); ``lowest`` [m] is the lower casing
        bottom (a pad's overlap with the ground is its CS's compression, not a penetration)."""
        d = self.data
        if abs(d.time - self._mj_time) > 0.5 * self.model.opt.timestep:
            return self.fail("MuJoCo found invalid accelerations and reset its state")
        if lowest < -PENETRATION_LIMIT_M:
            return self.fail(f"a surface is {-lowest * 1e3:.2f} mm into the ground "
                             f"(limit {PENETRATION_LIMIT_M * 1e3:g} mm)")
        bellows = self.plant.bellows
        chamber_work = self._peak_p * bellows.area * bellows.free_elongation(self._peak_p)
        released = max(0.0, float(self._weights @ d.qpos))       # gravity's work so far [J]
        source = chamber_work + self._cs_energy + released
        if d.energy[1] > source + 1e-9:
            return self.fail(f"kinetic energy {d.energy[1]:.3g} J exceeds the {source:.3g} J "
                             "the chamber, the CS actuators and gravity could supply")
        return True
