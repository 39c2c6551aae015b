"""Pneumatics: the chamber pressure under pump duty and valve.

``ideal``: a regulated supply. Pumping with the valve closed drives the pressure to
``ideal_pressure_pa`` through a first-order lag of time constant ``ideal_time_constant_s``;
venting drives it to 0 the same way; holding keeps it. Integrated exactly (exponential).

``dynamic``: isothermal air in a chamber whose volume grows with elongation. With gauge
pressure ``p`` [Pa], atmosphere ``pa`` and flows in free-air volume [m^3/s]:

    d[(p + pa) V]/dt = pa * (Q_pump - Q_valve - Q_leak)
    Q_pump  = duty * Q0 * (1 - p / p_stall)        370-B: linear flow curve to its 150 kPa stall
    Q_valve = open * Cd * A_orifice * sqrt(2 |p| / rho) * sign(p)   (sharp-edged orifice)
    Q_leak  = g_leak * p                              (laminar leak)
    V = max(V0 + A_eff * e, V0 / 10)

Assumptions (not in the paper): Q0 = 1.0 L/min free flow, V0 = 60 mL (12 bellow units of
pi*(15 mm)^2*6 mm plus tube), 1.0 mm orifice with Cd 0.6, leak 2e-11 m^3/(s*Pa) (a 30 s
decay of the sealed chamber), incompressible orifice law (valid for p << pa; at 150 kPa it
overestimates the flow, which only speeds venting). A check valve stops back-flow through a
stalled pump. Below atmosphere the orifice lets air in; the pressure never goes below vacuum.

The effect fills the plant's ``chamber`` role (:class:`worm_sim.effects.roles.Chamber`); its
:meth:`Pneumatics.predict` is the air-spring predictor the dynamic tiers share.

The step is backward Euler with the volume's compliance frozen over the step; in
``s = sqrt(|p|)`` it is a quadratic solved in closed form, so it is unconditionally stable,
never crosses vacuum and its steady states are exactly those of the ODE for every step size.
"""

from __future__ import annotations

import math

from typing import NamedTuple

from ..params import Param, ParamGroup, SceneError
from ..vocabulary import Valve

#: the vent command as a plain int, bound once (an enum attribute costs more than a compare)
_VENT = int(Valve.VENT)

#: absolute ambient pressure [Pa] at sea level: the default, and a scene's with no chamber
STANDARD_ATMOSPHERE_PA = 101325.0

PARAMS = ParamGroup("pneumatics", (
    Param("model", "-", "dynamic", "ideal (regulated supply with a lag) or dynamic (pump/orifice ODE)",
          kind=str, choices=("ideal", "dynamic")),
    Param("ideal_pressure_pa", "Pa", 3000.0, "ideal supply pressure while pumping", lo=0.0),
    Param("ideal_time_constant_s", "s", 0.05, "ideal supply lag; 0 = instantaneous", lo=0.0),
    Param("pump_free_flow_m3_s", "m^3/s", 1.0e-3 / 60.0, "370-B free-air flow at duty 1 (assumption)",
          lo=0.0),
    Param("pump_stall_pa", "Pa", 150e3, "370-B stall pressure (paper: 150 kPa)", lo=0.0, lo_open=True),
    Param("chamber_volume_m3", "m^3", 60e-6, "chamber + tube volume at rest (assumption)",
          lo=0.0, lo_open=True),
    Param("orifice_diameter_m", "m", 1.0e-3, "vent valve orifice (assumption)", lo=0.0),
    Param("orifice_cd", "1", 0.6, "orifice discharge coefficient (assumption)", lo=0.0, hi=1.0),
    Param("leak_m3_per_s_pa", "m^3/(s*Pa)", 2e-11, "laminar leak conductance (assumption)", lo=0.0),
    Param("atmosphere_pa", "Pa", STANDARD_ATMOSPHERE_PA, "ambient absolute pressure", lo=0.0,
          lo_open=True),
    Param("air_density_kg_m3", "kg/m^3", 1.204, "ambient air density (20 C)", lo=0.0, lo_open=True),
), doc="chamber pressure from pump duty and valve")



class AirFlows(NamedTuple):
    """Free-air volume flows [m^3/s] of the chamber, each positive in its own direction."""

    pump_m3_s: float       # in through the pump (and its check valve): never negative
    vent_m3_s: float       # out through the vent valve (negative: air drawn in below atmosphere)
    leak_m3_s: float       # out through the leak


class Pneumatics:
    """Chamber pressure model; see the module doc. Pressures are gauge [Pa]."""

    ROLE = "chamber"

    def __init__(self, params: dict, context) -> None:
        self.ideal = params["model"] == "ideal"
        self.resolves_flows = not self.ideal
        self.stall = params["pump_stall_pa"]
        if params["ideal_pressure_pa"] > self.stall:
            raise SceneError(f"pneumatics.ideal_pressure_pa: {params['ideal_pressure_pa']} Pa is above "
                             f"the pump's stall pressure pneumatics.pump_stall_pa = {self.stall} Pa")
        self.ideal_pressure = params["ideal_pressure_pa"]
        self.tau = params["ideal_time_constant_s"]
        self.q0 = params["pump_free_flow_m3_s"]
        self.v0 = params["chamber_volume_m3"]
        self.area = context.bellows_area
        self.pa = params["atmosphere_pa"]
        area = math.pi * 0.25 * params["orifice_diameter_m"] ** 2
        self.orifice = params["orifice_cd"] * area * math.sqrt(2.0 / params["air_density_kg_m3"])
        self.leak = params["leak_m3_per_s_pa"]
        self.atmosphere_pa = self.pa
        self.pressure_limit_pa = self.ideal_pressure if self.ideal else self.stall

    def volume(self, elongation: float) -> tuple[float, float]:
        """Chamber volume [m^3] at ``elongation`` [m] and its slope dV/de [m^2]. The volume never
        drops below a tenth of the rest volume (a bellows compressed that far closes its
        convolutions, not its air); there the slope is zero."""
        v = self.v0 + self.area * elongation
        floor = 0.1 * self.v0
        return (v, self.area) if v > floor else (floor, 0.0)

    def step(self, p: float, h: float, duty: float, valve: int, volume: float,
             dvolume_dp: float = 0.0, volume_rate: float = 0.0) -> float:
        """Pressure [Pa] after ``h`` [s] from ``p``.

        ``volume`` [m^3] and ``dvolume_dp`` [m^3/Pa] describe the chamber at ``p`` (a
        quasi-static elongation makes the volume a function of pressure); ``volume_rate``
        [m^3/s] is any other volume change (elongation from the dynamics), taken explicit.
        """
        if self.ideal:
            return self._ideal_step(p, h, duty, valve)
        return self._dynamic_step(p, h, self.q0 * duty, valve == _VENT,
                                  volume + (p + self.pa) * dvolume_dp, volume_rate)

    def predict(self, p: float, h: float, duty: float, valve: int, volume: float,
                dvolume_de: float, elongation_rate: float) -> tuple[float, float]:
        """The air-spring predictor of a tier that moves the bellows within the step.

        From ``p`` [Pa] in a chamber of ``volume`` [m^3] and slope ``dvolume_de`` [m^2] whose
        elongation changes at ``elongation_rate`` [m/s] at the start of the step: (the pressure
        [Pa] after ``h`` [s] with the volume held at its start, the sealed chamber's stiffness
        ``beta = (p + pa) dV/de / V = -dp/de`` [Pa/m]), so the tier takes the end-of-step
        pressure as ``pressure - beta * (e1 - e0)`` implicitly with the motion. The flows are
        backward Euler (:meth:`step`), the volume change linearised about the start. An ideal
        supply ignores the volume: its pressure, stiffness 0. A plain tuple: the tiers call
        this every step.
        """
        if self.ideal:
            return self._ideal_step(p, h, duty, valve), 0.0
        beta = (p + self.pa) * dvolume_de / volume
        p_pred = self._dynamic_step(p, h, self.q0 * duty, valve == _VENT, volume,
                                    dvolume_de * elongation_rate)
        return p_pred + beta * h * elongation_rate, beta

    def step_doubled(self, p: float, h: float, duty: float, valve: int, volume: float,
                     volume_rate: float) -> tuple[float, float]:
        """The dynamic step of :meth:`step` (no pressure-dependent volume) over ``h`` [s], and
        the same step taken as two halves, the second from the volume reached at mid-step:
        (one step, two half steps) [Pa]. Their gap estimates the step's integration error."""
        pump, vent = self.q0 * duty, valve == _VENT
        half = 0.5 * h
        p_mid = self._dynamic_step(p, half, pump, vent, volume, volume_rate)
        volume_mid = max(volume + half * volume_rate, 0.1 * self.v0)
        return (self._dynamic_step(p, h, pump, vent, volume, volume_rate),
                self._dynamic_step(p_mid, half, pump, vent, volume_mid, volume_rate))

    def _dynamic_step(self, p: float, h: float, pump: float, vent: bool, compliance: float,
                      volume_rate: float) -> float:
        """Backward-Euler step of the dynamic model from ``p`` [Pa] over ``h`` [s]: free-air
        pump flow ``pump`` [m^3/s], orifice open if ``vent``, chamber ``compliance`` [m^3]."""
        pa = self.pa
        a = h * pa * self.orifice if vent else 0.0
        c0 = compliance * p + h * (pa * pump - (p + pa) * volume_rate)
        p1 = self._solve(compliance, h * pa * (pump / self.stall + self.leak), a, c0)
        if p1 > self.stall and pump > 0.0:       # check valve: a stalled pump adds nothing
            p1 = self._solve(compliance, h * pa * self.leak, a, c0 - h * pa * pump)
        return max(p1, -pa)

    def flows(self, p: float, duty: float, valve: int) -> AirFlows:
        """Free-air flows [m^3/s] of the dynamic model at gauge ``p`` [Pa]. The pump's flow
        falls linearly to its stall; the check valve stops any flow back through it, so it is
        never negative (a stopped pump, or one beyond its stall, passes no air)."""
        pump = self.q0 * duty * (1.0 - p / self.stall) if p < self.stall else 0.0
        vent = self.orifice * math.copysign(math.sqrt(abs(p)), p) if valve == _VENT else 0.0
        return AirFlows(pump, vent, self.leak * p)

    def rate(self, p: float, duty: float, valve: int, volume: float, volume_rate: float) -> float:
        """dp/dt [Pa/s] of the dynamic model at gauge ``p`` [Pa] in a chamber of ``volume``
        [m^3] changing at ``volume_rate`` [m^3/s] (the ODE the step integrates)."""
        pa = self.pa
        pump, vent, leak = self.flows(p, duty, valve)
        return (pa * (pump - vent - leak) - (p + pa) * volume_rate) / volume

    def time_constant(self, p: float, duty: float, valve: int, volume: float, p_floor: float) -> float:
        """The chamber's time constant ``V / (pa |dQ/dp|)`` [s] at ``p`` [Pa] (free-air flow
        ``Q``); the orifice's slope is taken at ``max(|p|, p_floor)``, as it is infinite at 0."""
        slope = self.q0 * duty / self.stall + self.leak
        if valve == _VENT:
            slope += 0.5 * self.orifice / math.sqrt(max(abs(p), p_floor))
        return volume / (self.pa * slope) if slope > 0.0 else math.inf

    @staticmethod
    def _solve(compliance: float, b: float, a: float, c0: float) -> float:
        """Root of (C + b) p + a sqrt|p| sign(p) = c0 with the sign of c0."""
        quad = compliance + b
        s = 2.0 * abs(c0) / (a + math.sqrt(a * a + 4.0 * quad * abs(c0))) if c0 else 0.0
        return s * s if c0 >= 0.0 else -s * s

    def _ideal_step(self, p: float, h: float, duty: float, valve: int) -> float:
        if valve == _VENT:
            target = 0.0
        elif duty > 0.0:
            target = self.ideal_pressure
        else:
            return p
        if self.tau == 0.0:
            return target
        return target + (p - target) * math.exp(-h / self.tau)

    def fill_curve(self, t: float, duty: float, volume: float) -> float:
        """Closed-form fill of a rigid chamber (no leak, valve closed): p(t) [Pa]."""
        rate = self.pa * self.q0 * duty / (volume * self.stall)
        return self.stall * (1.0 - math.exp(-rate * t))
