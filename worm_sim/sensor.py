"""The pump board's pressure reading: what ``/worm/pump_status`` reports of the chamber's gauge
pressure on the serial backend (firmware/src/control.c, firmware/src/sensor.h).

Every 1 ms tick (:data:`BOARD_TICK_S`) the firmware converts one 10-bit ADC sample of an
MPX5050-class sensor to Pa (counts of :data:`COUNT_PA`) and low-passes it,
``y += (p - y) / 4`` (:data:`FILTER_GAIN`); that filtered value is what the INFLATE cut-off,
the limits and the telemetry use. Its impulse response ``g (1 - g)^k`` has its centre at
``(1 - g) / g`` ticks, so a ramp reads :data:`READING_LAG_S` (3 ms) late. The twin models the
filter as the first-order lag of that time constant (same delay, same unit gain; they differ
only in the response's spread, well under a millisecond), integrated exactly over each
internal step with the pressure linear in it (:func:`lag_step`), and cuts an INFLATE's pump
where that reading comes within half a count of the target, as the firmware does. The counts
are not modelled in a prediction (a staircase that does not depend smoothly on the
parameters): they are the reading's noise, :data:`COUNT_NOISE_PA`. :func:`firmware_reading` is the firmware's own
arithmetic, counts and all, on pressures sampled at its ticks.
"""

from __future__ import annotations

import math

import numpy as np

from .vocabulary import Valve

#: the firmware's tick, its ADC sample period [s]
BOARD_TICK_S = 1e-3
#: the firmware's low-pass gain per tick (control.c: pressure += (p - pressure) / 4)
FILTER_GAIN = 0.25
#: INFLATE's cut-off: the reading within half a count of the target (sensor.h, control.c) [Pa]
CUT_MARGIN_PA = 27.0
#: the reading's delay on a ramp [s]: the centre of the filter's impulse response
READING_LAG_S = BOARD_TICK_S * (1.0 - FILTER_GAIN) / FILTER_GAIN
#: sensor.h: Vout/Vs = 0.04 + 0.018 P[kPa] on a 10-bit ADC referenced to Vs
SENSOR_RAW_FULL, SENSOR_OFFSET_RATIO, SENSOR_RATIO_PER_PA = 1023, 0.04, 0.000018
#: one ADC count of pressure [Pa] (54.3)
COUNT_PA = 1.0 / (SENSOR_RAW_FULL * SENSOR_RATIO_PER_PA)
#: the reading's quantisation noise [Pa]: one count as a uniform error, COUNT_PA / sqrt(12)
COUNT_NOISE_PA = COUNT_PA / math.sqrt(12.0)


def lag_step(y: float, p0: float, p1: float, h: float, lag_s: float) -> float:
    """The first-order lag ``dy/dt = (p - y) / lag_s`` [Pa] after ``h`` [s] from ``y``, with the
    pressure going linearly from ``p0`` to ``p1`` over the step (exact); ``lag_s`` 0: ``p1``.
    Plain Python (the shadow node calls it live, where a JIT compile would stall it); the batch
    kernel compiles it."""
    if lag_s <= 0.0:
        return p1
    if h <= 0.0:
        return y
    e = math.exp(-h / lag_s)
    rate = (p1 - p0) / h
    # y(t) = p(t) - lag rate + (y0 - p0 + lag rate) e^{-t / lag}
    return p1 - lag_s * rate + (y - p0 + lag_s * rate) * e


def firmware_reading(pressure_pa: np.ndarray) -> np.ndarray:
    """The firmware's reading [Pa] at each tick of gauge pressures ``pressure_pa`` [Pa] sampled
    at its ticks: the ADC's count (rounded, as the host emulator's converter does; the
    ATmega328P's truncates), sensor.h's integer conversion, and control.c's integer filter
    (started at the first sample)."""
    ratio = np.clip(SENSOR_OFFSET_RATIO + SENSOR_RATIO_PER_PA * np.asarray(pressure_pa, float), 0, 1)
    raw = np.floor(ratio * SENSOR_RAW_FULL + 0.5).astype(np.int64)
    sample = _c_div(_c_div(raw * 1000000, SENSOR_RAW_FULL) - 40000, 18)
    out = np.empty(sample.size, dtype=np.int64)
    y = int(sample[0]) if sample.size else 0
    for k, p in enumerate(sample):
        y += _c_div(int(p) - y, 4)
        out[k] = y
    return out.astype(float)


def _c_div(a, b: int):
    """C's integer division (truncating toward zero) of ``a`` (int or int array) by ``b`` > 0."""
    q = np.abs(a) // b
    return np.where(np.asarray(a) < 0, -q, q) if isinstance(a, np.ndarray) else (q if a >= 0 else -q)


def lagged_step(twin, dt_s: float, pump_duty: float, valve: int, reading_pa: float,
                lag_s: float, pump_cutoff_pa: float = 0.0, latch=None) -> float:
    """Step ``twin`` (a :class:`~worm_sim.twin.Twin`) ``dt_s`` [s] under the command, one
    internal step at a time (the same steps as one ``twin.step(dt_s, ...)``), and return the
    reading [Pa] lagged by ``lag_s`` [s] from ``reading_pa`` (:func:`lag_step` on each step).
    With ``latch`` (a :class:`~worm_sim.cutoff.TargetCutoff`) the pump is cut where the
    reading comes within :data:`CUT_MARGIN_PA` of ``pump_cutoff_pa``, as the board cuts on its
    filtered reading; without, where the twin's own pressure reaches it."""
    if dt_s <= 0.0:
        return reading_pa
    n = 1 if twin.tier.fixed_step else max(1, math.ceil(dt_s / twin.max_step_s - 1e-9))
    h = dt_s / n
    if latch is not None:
        latch.command(pump_cutoff_pa if pump_duty > 0.0 else 0.0)
        if valve == Valve.VENT:
            latch.vented()
    for _ in range(n):
        p0 = twin.tier.p
        if latch is None:
            twin.step(h, pump_duty, valve, pump_cutoff_pa)
        else:
            twin.step(h, 0.0 if latch.observe(reading_pa + CUT_MARGIN_PA) else pump_duty, valve)
        reading_pa = lag_step(reading_pa, p0, twin.tier.p, h, lag_s)
    return reading_pa
