"""Validity ranges: where each effect's model was validated, and the warnings a run leaves it.

Every effect states its range here, beside the registry of effects, so that the ranges can be
read, printed (``python -m worm_sim params``) and checked in one place. Two kinds:

* parameter ranges (:data:`PARAMETER_RANGES`), checked once per scene, e.g. the slope;
* state ranges (:func:`state_ranges`), checked as a twin runs: the chamber pressure and the
  bellows' elongation. Their bounds may depend on the scene (the number of bellows, the
  pneumatics model, a reduced-model curve).

Leaving a range is not an error: the twin still computes, but says so in
``TwinState.warnings``, the ``warnings`` list of a run's JSON and ``/worm/state``. Bounds are
inclusive, SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: the paper's FEA of the bellows: 3, 6, 9 and 12 kPa (Fig. 7), "almost linear" in between
BELLOWS_PRESSURE_PA = (3e3, 12e3)
#: incompressible orifice law: within 5 % of a sharp-edged orifice's compressible flow below this
#: gauge pressure (expansion factor 1 - 0.41 dp / (1.4 (pa + dp)) = 0.95 at 20 kPa)
ORIFICE_LAW_PRESSURE_PA = 20e3


@dataclass(frozen=True)
class ValidRange:
    """``key`` [``unit``] was validated from ``lo`` to ``hi`` (None: unbounded) for ``effect``.

    ``key`` is a scene parameter (``section.name``) or a TwinState field (``pressure_pa``,
    ``elongation_m``). ``only_if`` = (parameter, value): the range applies only when the
    effect's parameter has that value (e.g. friction coefficients only for Coulomb friction).
    """

    effect: str
    key: str
    lo: float | None
    hi: float | None
    unit: str
    basis: str
    only_if: tuple = ()

    def contains(self, value: float) -> bool:
        return (self.lo is None or value >= self.lo) and (self.hi is None or value <= self.hi)

    def span(self) -> str:
        if self.lo is None:
            return f"<= {self.hi:g} {self.unit}"
        if self.hi is None:
            return f">= {self.lo:g} {self.unit}"
        return f"{self.lo:g} to {self.hi:g} {self.unit}"

    def warning(self, value: float, verb: str = "=") -> str:
        """The message for ``value`` outside this range."""
        return (f"{self.effect}: {self.key} {verb} {value:g} {self.unit}, outside its validated "
                f"range {self.span()} ({self.basis})")

    def to_dict(self) -> dict:
        return {"effect": self.effect, "key": self.key, "lo": self.lo, "hi": self.hi,
                "unit": self.unit, "basis": self.basis}


#: the unit cells behind the paper's Poisson's-ratio fit: 13 interior angles, 120 to 240 deg
POISSON_FIT_ANGLE = ValidRange("cellular", "angle_deg", 120.0, 240.0, "deg",
                               "the paper's fit of 13 unit cells from 120 to 240 deg")


def _coefficient(name: str) -> ValidRange:
    return ValidRange("friction", f"friction.{name}", 0.0, 1.5, "1",
                      "dry polymer on a rigid board; above it soft TPU adheres and a constant "
                      "Coulomb coefficient no longer describes it", ("model", "coulomb"))


#: every effect's parameter ranges (an effect whose model holds for every allowed value of its
#: parameters, like the pneumatics, states its range on the state in :func:`state_ranges`)
PARAMETER_RANGES = {
    "bellows": (
        ValidRange("bellows", "gait.target_pressure_pa", *BELLOWS_PRESSURE_PA, "Pa",
                   "the paper's FEA of the bellows at 3, 6, 9 and 12 kPa"),
    ),
    "cellular": (
        ValidRange("cellular", "cellular.input_max_m", None, 3e-3, "m",
                   "the paper's FEA of the cells goes to a 3 mm input (nominal strain 0.15); "
                   "the outputs are scaled linearly within it"),
    ),
    "friction": tuple(_coefficient(name) for name in (
        "mu_static_pad", "mu_kinetic_pad", "mu_static_casing", "mu_kinetic_casing")),
    "payload": tuple(
        ValidRange("payload", f"payload.{name}", 0.0, 0.1, "kg",
                   "of the order of the extremes' own 30 g; the pads' compression under load "
                   "is not modelled") for name in ("front_kg", "rear_kg")),
    "incline": (
        ValidRange("incline", "incline.angle_deg", -30.0, 30.0, "deg",
                   "the ends' loads are m g cos(angle) each: the share of the weight its moment "
                   "shifts between them, 23 mm tan(angle) / 101 mm pad span, stays below 13 %"),
    ),
    "contact3d": (
        ValidRange("contact3d", "contact3d.timestep_s", None, 2e-3, "s",
                   "the MuJoCo steps the bench checks L3 at, 0.25 to 2 ms"),
    ),
    "pneumatics": (),
}


def state_ranges(plant) -> tuple[ValidRange, ...]:
    """The state ranges of ``plant``'s effects (pressure and elongation bounds)."""
    bellows = plant.bellows
    p_lo, p_hi = bellows_pressure_range(plant)
    stroke = bellows.count * plant.scene.effects["bellows"]["bellow_stroke_limit_m"]
    ranges = [
        ValidRange("bellows", "pressure_pa", None, p_hi, "Pa",
                   "the bellows' reduced model is validated up to this pressure"),
        ValidRange("bellows", "elongation_m", None, stroke, "m",
                   f"stroke limit: {bellows.count} x bellows.bellow_stroke_limit_m"),
    ]
    pneu = plant.scene.effects.get("pneumatics")
    if pneu is not None and pneu["model"] == "dynamic":
        ranges.append(ValidRange("pneumatics", "pressure_pa", -ORIFICE_LAW_PRESSURE_PA,
                                 ORIFICE_LAW_PRESSURE_PA, "Pa",
                                 "the incompressible orifice law is within 5 % there"))
    return tuple(ranges)


def bellows_pressure_range(plant) -> tuple[float, float]:
    """(lo, hi) [Pa] of the bellows' validated operating pressure: the paper's 3 to 12 kPa, or
    the pressures a reduced-model curve tabulates."""
    curve = plant.bellows.curve
    if curve is None:
        return BELLOWS_PRESSURE_PA
    return curve.x[0], curve.x[-1]


def parameter_warnings(plant) -> list[str]:
    """Warnings for the scene's parameters outside their effects' ranges."""
    scene = plant.scene
    sections = {"robot": scene.robot, "gait": scene.gait, **scene.effects}
    out = []
    for effect in scene.effects:
        for rng in PARAMETER_RANGES.get(effect, ()):
            if rng.only_if and scene.effects[effect][rng.only_if[0]] != rng.only_if[1]:
                continue
            section, _, name = rng.key.partition(".")
            value = sections[section][name]
            if rng.key == "gait.target_pressure_pa":
                message = operating_pressure_warning(plant, value, rng.key)
                out += [message] if message else []
            elif not rng.contains(value):
                out.append(rng.warning(value))
    return out


def operating_pressure_warning(plant, pressure_pa: float, key: str) -> str | None:
    """The warning for a peak (operating) pressure outside the bellows' validated range, or
    None; ``key`` names where the pressure came from. Zero, the rest state, is exact."""
    rng = PARAMETER_RANGES["bellows"][0]
    lo, hi = bellows_pressure_range(plant)
    rng = ValidRange(rng.effect, key, lo, hi, rng.unit, rng.basis)
    return None if pressure_pa == 0.0 or rng.contains(pressure_pa) else rng.warning(pressure_pa)


class Monitor:
    """The warnings of one twin: its scene's parameters once, its states as they are observed.

    :meth:`observe` costs four comparisons while every state stays in range; a warning reports
    the most extreme value reached so far, and stays once raised.
    """

    def __init__(self, plant) -> None:
        self._static = tuple(parameter_warnings(plant))
        self._ranges = state_ranges(plant)
        self._extremes: dict[tuple[int, str], float] = {}
        self.warnings: tuple[str, ...] = self._static

        def bound(key, side, pick):
            values = [getattr(r, side) for r in self._ranges
                      if r.key == key and getattr(r, side) is not None]
            return pick(values) if values else (math.inf if side == "hi" else -math.inf)
        self._p_lo, self._p_hi = bound("pressure_pa", "lo", max), bound("pressure_pa", "hi", min)
        self._e_lo, self._e_hi = bound("elongation_m", "lo", max), bound("elongation_m", "hi", min)

    def observe(self, pressure_pa: float, elongation_m: float) -> tuple[str, ...]:
        """Record a state; returns the warnings so far."""
        if (pressure_pa > self._p_hi or pressure_pa < self._p_lo or elongation_m > self._e_hi
                or elongation_m < self._e_lo):
            self._record({"pressure_pa": pressure_pa, "elongation_m": elongation_m})
        return self.warnings

    def _record(self, values: dict) -> None:
        changed = False
        for i, rng in enumerate(self._ranges):
            value = values[rng.key]
            for side, beyond in (("hi", rng.hi is not None and value > rng.hi),
                                 ("lo", rng.lo is not None and value < rng.lo)):
                seen = self._extremes.get((i, side))
                if beyond and (seen is None or (value > seen if side == "hi" else value < seen)):
                    self._extremes[(i, side)] = value
                    changed = True
        if changed:
            self.warnings = self._static + tuple(
                self._ranges[i].warning(value, "reached") for (i, _), value in self._extremes.items())
