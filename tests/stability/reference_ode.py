"""An independent reference for L2: the plant as a hybrid ODE, integrated by scipy's Radau with
event-located stick/slip switching and its own four-phase sequencer.

Written from the model's equations (docs/physics.md), not from worm_sim's code: it reads only
the scene's parameter values. State ``y = (p, xf, xr, vf, vr)`` (gauge pressure [Pa], front
and rear edge [m], their velocities [m/s]). Each end is stuck (v = 0, the holding force within
``mu_s N``) or slides in a fixed direction against ``mu_k N`` until its velocity crosses zero.
The CS follows the phase: pumping engages the rear pad, venting (and rest) the front pad.

Sequencer: INFLATE until ``p`` reaches the target (event), HOLD ``hold_s``, VENT until ``p`` is
below the vent pressure (event), REST ``rest_s`` with the valve closed; repeat. The phase
durations it produced are returned so a twin can be replayed through exactly the same inputs.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

PUSH, PULL = 1, -1


class HybridReference:
    def __init__(self, scene):
        eff, rb = scene.effects, scene.robot
        bel, pn, fr = eff["bellows"], eff["pneumatics"], eff["friction"]
        assert pn["model"] == "dynamic" and fr["model"] == "coulomb" and not rb["reduced_model"]
        pay = eff.get("payload", {"front_kg": 0.0, "rear_kg": 0.0})
        angle = math.radians(eff.get("incline", {"angle_deg": 0.0})["angle_deg"])
        g = rb["gravity_m_s2"]
        self.rest = rb["rest_length_m"]
        self.area = bel["effective_area_m2"]
        self.free_per_pa = bel["count"] * bel["compliance_m_per_pa"]
        self.k = self.area / self.free_per_pa
        self.c = bel["damping_n_s_per_m"]
        self.mass = (rb["front_mass_kg"] + pay["front_kg"], rb["rear_mass_kg"] + pay["rear_kg"])
        self.normal = tuple(m * g * math.cos(angle) for m in self.mass)
        self.along = tuple(-m * g * math.sin(angle) for m in self.mass)
        self.mu = {"pad": (fr["mu_static_pad"], fr["mu_kinetic_pad"]),
                   "casing": (fr["mu_static_casing"], fr["mu_kinetic_casing"])}
        self.pa, self.q0, self.stall = pn["atmosphere_pa"], pn["pump_free_flow_m3_s"], pn["pump_stall_pa"]
        self.v0, self.leak = pn["chamber_volume_m3"], pn["leak_m3_per_s_pa"]
        self.orifice = (pn["orifice_cd"] * math.pi / 4 * pn["orifice_diameter_m"] ** 2
                        * math.sqrt(2.0 / pn["air_density_kg_m3"]))
        gait = scene.gait
        self.target, self.vent_p, self.duty = (gait["target_pressure_pa"], gait["vent_pressure_pa"],
                                               gait["inflate_duty"])

    # -- the continuous dynamics --------------------------------------------------------
    def _surfaces(self, direction):
        return ("casing", "pad") if direction == PUSH else ("pad", "casing")

    def _end_forces(self, y):
        p, xf, xr, vf, vr = y
        e = xf - xr - self.rest
        force = self.k * (self.free_per_pa * p - e) - self.c * (vf - vr)
        return force + self.along[0], -force + self.along[1]

    def _rhs(self, y, modes, direction, duty, vent):
        p, xf, xr, vf, vr = y
        e = xf - xr - self.rest
        volume, slope = self.v0 + self.area * e, self.area
        if volume < 0.1 * self.v0:
            volume, slope = 0.1 * self.v0, 0.0
        q = duty * self.q0 * (1.0 - p / self.stall) - self.leak * p
        if vent:
            q -= self.orifice * math.copysign(math.sqrt(abs(p)), p)
        pdot = (self.pa * q - (p + self.pa) * slope * (vf - vr)) / volume
        acc = []
        for i, f in enumerate(self._end_forces(y)):
            if modes[i] == 0:
                acc.append(0.0)
            else:
                mu_k = self.mu[self._surfaces(direction)[i]][1]
                acc.append((f - mu_k * self.normal[i] * modes[i]) / self.mass[i])
        return [pdot, vf if modes[0] else 0.0, vr if modes[1] else 0.0, acc[0], acc[1]]

    def _settle_modes(self, y, modes, direction):
        """Stuck ends whose holding force exceeds the static limit start to slide."""
        forces = self._end_forces(y)
        new = list(modes)
        for i in (0, 1):
            mu_s = self.mu[self._surfaces(direction)[i]][0]
            if new[i] == 0 and abs(forces[i]) > mu_s * self.normal[i]:
                new[i] = 1 if forces[i] > 0 else -1
        return new

    # -- one phase: integrate with events until its end ---------------------------------
    def _phase(self, t, y, modes, direction, duty, vent, until_s=None, p_event=None):
        t_stop = t + (until_s if until_s is not None else 30.0)
        while True:
            modes = self._settle_modes(y, modes, direction)
            events = []
            kinds = []
            for i in (0, 1):
                if modes[i] == 0:
                    mu_s = self.mu[self._surfaces(direction)[i]][0]

                    def breakaway(_t, yy, i=i, mu_s=mu_s):
                        return abs(self._end_forces(yy)[i]) - mu_s * self.normal[i]
                    breakaway.terminal, breakaway.direction = True, 1
                    events.append(breakaway)
                else:
                    def stops(_t, yy, i=i):
                        return yy[3 + i]
                    stops.terminal, stops.direction = True, -modes[i]
                    events.append(stops)
                kinds.append(i)
            if p_event is not None:
                level, sense = p_event

                def pressure(_t, yy, level=level):
                    return yy[0] - level
                pressure.terminal, pressure.direction = True, sense
                events.append(pressure)
                kinds.append("p")
            sol = solve_ivp(lambda _t, yy: self._rhs(yy, modes, direction, duty, vent),
                            (t, t_stop), y, method="Radau", events=events, rtol=1e-9,
                            atol=[1e-4, 1e-12, 1e-12, 1e-10, 1e-10], max_step=2e-3)
            assert sol.status >= 0, sol.message
            t, y = sol.t[-1], sol.y[:, -1].copy()
            if sol.status == 0:
                return t, y, modes
            fired = [kinds[j] for j, te in enumerate(sol.t_events) if len(te)]
            if "p" in fired:
                return t, y, modes
            for i in fired:
                if modes[i] == 0:                 # breakaway: slides the way it is pushed
                    modes[i] = 1 if self._end_forces(y)[i] > 0 else -1
                else:                             # the end stops; sticks if static friction holds
                    y[3 + i] = 0.0
                    modes[i] = 0

    def run(self, cycles, hold_s=0.15, rest_s=0.3):
        """(per-cycle front displacement [m], phase schedule [(duration, duty, valve)], y)."""
        t, y, modes = 0.0, np.array([0.0, self.rest, 0.0, 0.0, 0.0]), [0, 0]
        schedule, disp = [], []
        for _ in range(cycles):
            front0 = y[1]
            for direction, duty, vent, until, event in (
                    (PUSH, self.duty, False, None, (self.target, 1)),
                    (PUSH, 0.0, False, hold_s, None),
                    (PULL, 0.0, True, None, (self.vent_p, -1)),
                    (PULL, 0.0, False, rest_s, None)):
                t0 = t
                t, y, modes = self._phase(t, y, modes, direction, duty, vent, until, event)
                schedule.append((t - t0, duty, 1 if vent else 0))
            disp.append(y[1] - front0)
        return disp, schedule, y


def replay(twin, schedule, phases_per_cycle=4):
    """Drive ``twin`` through ``schedule``; per-cycle front displacement [m] and the states."""
    disp, states, front0 = [], [], twin.state.front_position_m
    for n, (duration, duty, valve) in enumerate(schedule, start=1):
        states.append(twin.step(duration, duty, valve))
        if n % phases_per_cycle == 0:
            disp.append(states[-1].front_position_m - front0)
            front0 = states[-1].front_position_m
    return disp, states
