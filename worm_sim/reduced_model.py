"""Load a reduced-model JSON (schema ``worm_sim.reduced_model/1``, see docs/contracts.md).

The file is written by ``python -m worm_sim fea reduce``; the twin only reads it. Every
problem raises :class:`SceneError` naming the JSON key.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from .params import Param, SceneError

_COUNT = Param("count", "1", 8, "bellows in the stack", kind=int, lo=1)
_COMPLIANCE = Param("compliance_m_per_pa", "m/Pa", 0.0, "one bellow's compliance", lo=0.0, lo_open=True)

SCHEMA = "worm_sim.reduced_model/1"


@dataclass(frozen=True)
class Curve:
    """A monotone table y(x) in SI units, linearly interpolated, extrapolated with end slopes."""

    x: tuple[float, ...]
    y: tuple[float, ...]


@dataclass(frozen=True)
class ReducedModel:
    """What the twin uses from a reduced model. Lengths in m, pressures in Pa."""

    source: str
    bellow_count: int
    compliance_m_per_pa: float
    bellow_curve: Curve | None          # pressure [Pa] -> ONE bellow's elongation [m]
    cs2_curve: Curve | None             # CS input [m] -> CS2 output toward the ground [m]
    cs1_low_curve: Curve | None         # CS input [m] -> CS1 smaller pad lift [m]
    cs1_high_curve: Curve | None        # CS input [m] -> CS1 larger pad lift [m]


def _curve(obj: dict, xkey: str, ykey: str, where: str) -> Curve:
    try:
        xs = [float(v) for v in obj[xkey]]
        ys = [float(v) for v in obj[ykey]]
    except KeyError as exc:
        raise SceneError(f"{where}.{exc.args[0]}: missing") from None
    except (TypeError, ValueError):
        raise SceneError(f"{where}: {xkey}/{ykey} must be lists of numbers") from None
    if not all(math.isfinite(v) for v in xs + ys):
        raise SceneError(f"{where}: {xkey}/{ykey} must be finite numbers")
    if len(xs) != len(ys) or len(xs) < 2:
        raise SceneError(f"{where}: {xkey} and {ykey} need the same length, at least 2")
    if any(b <= a for a, b in zip(xs, xs[1:])):
        raise SceneError(f"{where}.{xkey}: must be strictly increasing")
    return Curve(tuple(xs), tuple(ys))


def load_reduced_model(path: str | Path) -> ReducedModel:
    """Read and validate ``path``."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except OSError as exc:
        raise SceneError(f"robot.reduced_model: cannot read {path}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise SceneError(f"robot.reduced_model: {path} is not JSON: {exc}") from None
    if not isinstance(data, dict):
        raise SceneError(f"robot.reduced_model: {path} must hold a JSON object, got {data!r}")
    if data.get("schema") != SCHEMA:
        raise SceneError(f"schema: expected {SCHEMA!r}, got {data.get('schema')!r} in {path}")
    bellow = data.get("bellow")
    if not isinstance(bellow, dict):
        raise SceneError(f"bellow: missing in {path}")
    try:
        count = _COUNT.coerce("bellow.count", bellow["count"])
        compliance = _COMPLIANCE.coerce("bellow.compliance_m_per_pa", bellow["compliance_m_per_pa"])
    except KeyError as exc:
        raise SceneError(f"bellow.{exc.args[0]}: missing in {path}") from None
    bellow_curve = None
    if bellow.get("curve") is not None:
        bellow_curve = _curve(bellow["curve"], "pressure_pa", "elongation_m", "bellow.curve")
    cellular = data.get("cellular") or {}
    cs1, cs2 = cellular.get("cs1") or {}, cellular.get("cs2") or {}
    cs2_curve = _curve(cs2, "input_m", "output_m", "cellular.cs2") if "input_m" in cs2 else None
    cs1_low = cs1_high = None
    if "input_m" in cs1:
        cs1_low = _curve(cs1, "input_m", "output_low_m", "cellular.cs1")
        cs1_high = _curve(cs1, "input_m", "output_high_m", "cellular.cs1")
    return ReducedModel(str(data.get("source", "")), count, compliance, bellow_curve,
                        cs2_curve, cs1_low, cs1_high)


def interpolate(curve: Curve, x: float) -> float:
    """Piecewise-linear ``curve(x)``, linear extrapolation beyond both ends."""
    xs, ys = curve.x, curve.y
    if x <= xs[0]:
        i = 0
    elif x >= xs[-1]:
        i = len(xs) - 2
    else:
        lo, hi = 0, len(xs) - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if xs[mid] <= x:
                lo = mid
            else:
                hi = mid
        i = lo
    x0, x1, y0, y1 = xs[i], xs[i + 1], ys[i], ys[i + 1]
    return y0 + (y1 - y0) * (x - x0) / (x1 - x0)


def slope(curve: Curve, x: float) -> float:
    """d curve / dx at ``x`` (of the segment containing x)."""
    xs, ys = curve.x, curve.y
    i = 0
    while i < len(xs) - 2 and xs[i + 1] <= x:
        i += 1
    return (ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i])
