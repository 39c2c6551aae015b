"""L3: MuJoCo 3D contact of casings and pads, with the same pneumatics and cellular effects.

Every MuJoCo step: the pneumatics advance the pressure (as in L2, volume from the actual
elongation); the bellows are a tendon spring between the extremes, whose rest length
is set to the free elongation ``e_free(p)`` and whose stiffness includes the sealed chamber's
air spring (so the pressure follows the elongation within the step, as in L2); the phase
drives each CS to its casing stop (the anchoring role's pad targets, as in L1 and L2), and the CS
outputs are the targets of the CS position actuators, compliant with the CS's stiffness, that
carry the pads. The CS transit is instantaneous, as in L1 and L2: when the phase turns, each
pad is put at its new output with each end's load handed over from one surface to the other
(:meth:`MujocoTier._swap_pads`), so no pad is driven into the ground through its actuator and
no end is dropped; a ``contact3d.cs_time_constant_s`` above 0 instead drives the pads through
that lag (the former model: the landing pad's normal force spiked to five times the end's
weight and threw the end off the ground, and the released end fell freely). Each end's friction is its static coefficient while it
is at rest and its kinetic one while it slides. MuJoCo integrates the rest: contact,
friction, gravity along the tilted ground, the casings lifting when a pad carries them, the
load each pad takes from the weight through its CS spring.

Invariants checked every step (a violation marks the run unstable with the reason, and the
twin stops): a finite, bounded state (``Tier.check``); MuJoCo did not reset the state after
invalid accelerations; nothing sinks more than :data:`PENETRATION_LIMIT_M` into the ground;
no end rises more than :data:`LIFT_OFF_LIMIT_M` off it (a hop, or no weight to hold it); the
end that anchors a phase slides back less than :data:`ANCHOR_SLIP_FRACTION` of the stroke (beyond it L3
contradicts the hand balance, and says so instead of reporting the distance); the kinetic energy stays below what the sources could have supplied (the chamber's work on
one stroke at the highest pressure reached, the positive work the CS actuators have done, and
the potential energy gravity has released since the start).
"""

from __future__ import annotations

import math

import numpy as np

from .base import Tier

#: speed [m/s] above which an end counts as slipping (and takes its kinetic coefficient)
SLIP_SPEED_M_S = 1e-4
#: depth [m] below the ground beyond which a surface has gone through it; the weight sinks
#: the default soft contact (4 ms time constant) by about 0.15 mm
PENETRATION_LIMIT_M = 1e-3
#: height [m] of an end's lowest surface above which it has left the ground: a crawl drops the
#: rear by at most its 3.2 mm pad lift when CS2 retracts, so only a hop or a missing weight
#: goes higher
LIFT_OFF_LIMIT_M = 5e-3
#: time [s] the ends settle onto the ground before the run starts: 12 contact time constants
SETTLE_TIME_S = 0.05
#: backward slide of the anchoring end within one phase, as a fraction of the free elongation
#: at the gait's target pressure, beyond which L3 contradicts the hand balance (in which the
#: anchor does not move), in a phase whose anchor the hand balance holds by friction contrast
#: (:attr:`MujocoTier.anchor_held`). With the pads swapped at once the anchor does not move on
#: flat ground and slides 0.19 mm at 15 deg; within a degree or two of the critical slope the
#: soft friction and the ends' momentum break it, and beyond 4 % per phase, 8 % of the stroke
#: per cycle, L3 says it is not valid instead of reporting a distance
ANCHOR_SLIP_FRACTION = 0.04


class MujocoTier(Tier):
    """L3 MuJoCo tier; needs the scene's ``contact3d`` and Coulomb ``friction`` effects."""

    name = "L3"
    fixed_step = True

    def __init__(self, plant) -> None:
        contact = plant.contact_model
        if contact is None:
            raise ValueError("tier: L3 needs the contact3d effect in the scene (e.g. scene flat3d)")
        super().__init__(plant)
        self.model, self.data = contact.build(plant)
        self.default_step_s = self.model.opt.timestep
        self._mj_step = contact.mujoco.mj_step
        m, d = self.model, self.data
        ends = ("front", "rear")
        # MuJoCo's named views, live 1-element slices of qpos, qvel, ctrl, geom_friction
        self._x = tuple(d.joint(f"{n}_x").qpos for n in ends)        # extreme along the crawl [m]
        self._v = tuple(d.joint(f"{n}_x").qvel for n in ends)        # [m/s]
        self._z = tuple(d.joint(f"{n}_z").qpos for n in ends)        # casing bottom height [m]
        self._cs = tuple(d.joint(f"{n}_cs").qpos for n in ends)      # pad height on its extreme [m]
        self._cs_ctrl = tuple(d.actuator(f"{n}_cs").ctrl for n in ends)
        self._vz = tuple(d.joint(f"{n}_z").qvel for n in ends)
        self._vcs = tuple(d.joint(f"{n}_cs").qvel for n in ends)
        # MuJoCo 4's tendon views name their fields with a leading underscore: index by name's id
        self._spring = m.tendon("bellows").id
        self._cs_target = [0.0, 0.0]        # CS (front lift, rear output) the pads follow [m]
        self._cs_tau = contact.cs_time_constant_s
        self._cs_set = 0                    # the CS direction the pads were last set for
        # how far each pad is pushed up its CS when it carries its end [m]: the weight above
        # the CS (casing and body, normal to the ground) over the CS stiffness
        g_normal = -float(m.opt.gravity[2])
        self._cs_load = tuple(
            (float(m.body(n).subtreemass[0]) - float(m.body(f"{n}_cs_body").mass[0])) * g_normal
            / float(m.actuator(f"{n}_cs").gainprm[0]) for n in ends)
        self._gap = plant.anchoring.gap_m
        fr = plant.ground
        # (casing, pad) friction of each end, and (static, kinetic) of (casing, pad)
        self._friction = tuple((m.geom(f"{n}_casing").friction, m.geom(f"{n}_pad").friction)
                               for n in ends)
        self._mu = ((fr.casing[0], fr.pad[0]), (fr.casing[1], fr.pad[1]))
        self._set_friction(0, True)
        self._set_friction(1, True)
        self._stuck = [True, True]
        # gravity potential = -sum(weight * q) + const over these joints; the source-energy terms
        gravity = m.opt.gravity
        self._gravity_terms = []
        for n, x, z, cs in zip(ends, self._x, self._z, self._cs):
            mass = float(m.body(n).subtreemass[0])
            self._gravity_terms += [(x, mass * gravity[0]), (z, mass * gravity[2]),
                                    (cs, float(m.body(f"{n}_cs_body").mass[0]) * gravity[2])]
        self._cs_work = 0.0                 # positive work the CS actuators have done [J]
        self._peak_p = 0.0
        self._phase_anchor = (0, 0.0)       # (CS direction, the anchoring end's x at its start)
        #: the anchor slip [m] per phase beyond which L3 is not valid (:data:`ANCHOR_SLIP_FRACTION`)
        self.anchor_slip_limit_m = ANCHOR_SLIP_FRACTION * plant.actuator.free_elongation(
            plant.scene.gait["target_pressure_pa"])
        #: per CS direction (+1 pushing: the rear anchors; -1 pulling: the front), whether the
        #: hand balance anchors that phase by friction contrast: the anchor's pad holds more
        #: than the other end's casing. Only then does the reference keep the anchor still, so
        #: only then is its slide L3's own error; with equal friction at both ends or no weight
        #: to press them the reference slides both ends alike, and L3 is compared with it
        #: instead (tests). The slope is left out on purpose: past the critical slope the
        #: anchor cannot hold and L3, whose ends keep their momentum, says so
        ground = plant.ground
        holds = {}
        for direction, anchor, other in ((1, plant.normal_rear, plant.normal_front),
                                         (-1, plant.normal_front, plant.normal_rear)):
            holds[direction] = ground.limits(True, anchor)[0] > ground.limits(False, other)[0]
        self.anchor_held = holds
        self._settle()
        self._mj_time = float(self.data.time)

    def _settle(self) -> None:
        """Start at rest on the ground: the model is built with every bottom at the ground's
        level, where the soft contact carries nothing yet; let the ends sink, at rest and with
        the CS undeformed, to the depth that carries their weight (:data:`SETTLE_TIME_S`), then
        put them back at their x at rest, so the first pad swap hands over a settled load (an
        unsettled one fell freely for a step, and with 0.1 kg payloads that broke the energy
        check)."""
        m, d = self.model, self.data
        x0 = [float(x[0]) for x in self._x]
        for _ in range(math.ceil(SETTLE_TIME_S / m.opt.timestep)):
            for x, start in zip(self._x, x0):
                x[0] = start
            self._mj_step(m, d)
        for x, start in zip(self._x, x0):
            x[0] = start
        d.qvel[:] = 0.0
        d.time = 0.0

    def _set_friction(self, end: int, stuck: bool) -> None:
        """Static (``stuck``) or kinetic coefficients on end ``end`` (0 front, 1 rear)."""
        mu_casing, mu_pad = self._mu[0 if stuck else 1]
        casing, pad = self._friction[end]
        casing[0] = mu_casing
        pad[0] = mu_pad

    def refuse(self, reason: str) -> bool:
        """Mark the run unstable because L3's model does not hold here (not a numerical fault)."""
        return super().fail(reason)

    def fail(self, reason: str) -> bool:
        return super().fail(reason + " (MuJoCo integrates springs explicitly: a stiff air spring or"
                            " bellows needs a smaller contact3d.timestep_s)")

    def use_step(self, h: float) -> None:
        """MuJoCo steps at a fixed ``h`` [s]."""
        self.model.opt.timestep = h
        self.default_step_s = h

    def _swap_pads(self, front_lift: float, rear_output: float) -> None:
        """The CS at its new stop at once (the instantaneous transit of L1 and L2): each pad at
        its CS output, a pad that now carries its end compressed by the end's weight over the CS
        stiffness, and each end's lowest surface at the depth its old one had, at rest
        vertically, so the load changes over from one surface to the other without a drop or
        a push (no impact, no hop)."""
        self._cs_set = self._cs_direction
        self._cs_target[:] = (front_lift, rear_output)
        self._cs_ctrl[0][0] = front_lift
        self._cs_ctrl[1][0] = -rear_output
        before = self.heights()
        for end, (ctrl, offset) in enumerate(((front_lift, 0.0), (-rear_output, self._gap))):
            old_low = min(before[2 * end], before[2 * end + 1])
            q = ctrl
            if offset + q < 0.0:            # the pad carries the end: its CS takes the weight
                q += self._cs_load[end]
            self._cs[end][0] = q
            self._z[end][0] = old_low - min(0.0, offset + q)
            self._vz[end][0] = 0.0
            self._vcs[end][0] = 0.0

    def heights(self) -> tuple[float, float, float, float]:
        """Bottoms [m] above the ground of (front casing, front pad, rear casing, rear pad)."""
        fz, rz = float(self._z[0][0]), float(self._z[1][0])
        front_cs, rear_cs = float(self._cs[0][0]), float(self._cs[1][0])
        return fz, fz + front_cs, rz, rz + self._gap + rear_cs

    def pad_clearances(self) -> tuple[float, float]:
        """(front, rear) pad height above the ground [m], from MuJoCo's state; 0 in contact."""
        _, front, _, rear = self.heights()
        return max(0.0, front), max(0.0, rear)

    def advance(self, h: float, duty: float, valve: int) -> None:
        """One MuJoCo step of the model's time step ``h`` (Twin steps fixed-step tiers exactly)."""
        plant, m, d = self.plant, self.model, self.data
        bellows, chamber = plant.actuator, self.chamber
        (xf, xr), (vf, vr) = self._x, self._v
        e = float(xf[0] - xr[0])
        u = float(vf[0] - vr[0])
        self.note_command(duty, valve)
        k = bellows.stiffness
        # as in L2: the sealed chamber's dp/de goes into the spring, so the air spring is
        # integrated by MuJoCo with the bellows instead of lagging one step behind it
        volume, dv_de = chamber.volume(e)
        p_star, beta = chamber.predict(self.p, h, duty, valve, volume, dv_de, u)
        e_free = bellows.free_elongation(p_star)
        air = k * bellows.free_elongation_slope(p_star) * beta       # air-spring stiffness [N/m]
        self.force = k * (e_free - e) - bellows.damping * u
        # the phase drives the CS to its stop; the pads are set there at once (or, with a
        # CS time constant, follow through a backward-Euler lag)
        front_lift, rear_output = plant.anchoring.pad_targets(self._cs_direction)
        target = self._cs_target
        if self._cs_tau > 0.0:
            alpha = h / (self._cs_tau + h)
            target[0] += alpha * (front_lift - target[0])
            target[1] += alpha * (rear_output - target[1])
        elif self._cs_direction != self._cs_set:
            self._swap_pads(front_lift, rear_output)
        self._cs_ctrl[0][0] = target[0]
        self._cs_ctrl[1][0] = -target[1]
        stuck = self._stuck
        for end, slipping in enumerate((self.front_slipping, self.rear_slipping)):
            if stuck[end] == slipping:
                stuck[end] = not slipping
                self._set_friction(end, stuck[end])
        m.tendon_stiffness[self._spring] = k + air
        m.tendon_lengthspring[self._spring] = (k * e_free + air * e) / (k + air)
        self._mj_step(m, d)
        self._cs_work += h * float(np.maximum(d.actuator_force * d.actuator_velocity, 0.0).sum())
        self.t += h
        self._mj_time += h
        self.xr = float(xr[0])
        self.xf = float(xf[0]) + plant.rest_length
        self.p = max(p_star - beta * (self.xf - self.xr - plant.rest_length - e),
                     -chamber.atmosphere_pa)
        self._peak_p = max(self._peak_p, self.p)
        self.vr, self.vf = float(vr[0]), float(vf[0])
        self.front_slipping = abs(self.vf) > SLIP_SPEED_M_S
        self.rear_slipping = abs(self.vr) > SLIP_SPEED_M_S
        heights = self.heights()
        self.front_anchor, self.rear_anchor = heights[1] < 0.0, heights[3] < 0.0
        if self.check():
            self._check_contact(heights)

    def _anchor_slip(self) -> float:
        """How far [m] the end that anchors this phase (the rear while the CS pushes, the front
        while it pulls) has slid backward since the phase began; 0 at rest."""
        direction = self._cs_direction
        if direction == 0:
            return 0.0
        x = self.xr if direction > 0 else self.xf
        if self._phase_anchor[0] != direction:
            self._phase_anchor = (direction, x)
        return self._phase_anchor[1] - x

    def _check_contact(self, heights: tuple[float, float, float, float]) -> bool:
        """MuJoCo-specific invariants (see the module doc); ``heights`` [m] as :meth:`heights`."""
        d = self.data
        lowest = min(heights)
        airborne = max(min(heights[:2]), min(heights[2:]))
        if airborne > LIFT_OFF_LIMIT_M:
            return self.refuse(f"an end is {airborne * 1e3:.1f} mm above the ground (limit "
                               f"{LIFT_OFF_LIMIT_M * 1e3:g} mm): no weight holds it on the ground")
        slip = self._anchor_slip()
        if slip > self.anchor_slip_limit_m and self.anchor_held[self._cs_direction]:
            return self.refuse(
                f"the anchoring end slid back {slip * 1e3:.2f} mm in one phase (limit "
                f"{self.anchor_slip_limit_m * 1e3:.2f} mm), where the hand balance holds it; L3 is "
                "not valid here (at or past the critical slope its soft friction, kinetic once "
                "the anchor creeps, and the ends' momentum break the anchor: use L1/L2)")
        if abs(d.time - self._mj_time) > 0.5 * self.model.opt.timestep:
            return self.fail("MuJoCo found invalid accelerations and reset its state")
        if lowest < -PENETRATION_LIMIT_M:
            return self.fail(f"a surface is {-lowest * 1e3:.2f} mm into the ground "
                             f"(limit {PENETRATION_LIMIT_M * 1e3:g} mm)")
        bellows = self.plant.actuator
        chamber_work = self._peak_p * bellows.area * bellows.free_elongation(self._peak_p)
        released = max(0.0, sum(w * float(q[0]) for q, w in self._gravity_terms))   # [J] so far
        source = chamber_work + self._cs_work + released
        if d.energy[1] > source + 1e-9:
            return self.fail(f"kinetic energy {d.energy[1]:.3g} J exceeds the {source:.3g} J "
                             "the chamber, the CS actuators and gravity could supply")
        return True
