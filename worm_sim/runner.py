"""Run a twin through the four-phase gait and report every cycle.

Per cycle: displacement (front), elongation (largest), back-slip in extension (rear moving
backward while INFLATING/ELONGATED) and in contraction (front moving backward while
DEFLATING/CONTRACTED), peak pressure and duration. L2 and L3 are stepped in closed loop with
the :class:`~worm_sim.gait.GaitSequencer` at ``control_dt_s``. L0 and L1 are quasi-static:
their cycle depends only on the peak pressure, so they are evaluated per cycle in closed form
(L0) or in ``increments`` pressure steps per ramp (L1); their sim time is the cycle period of
one closed-loop cycle of the same tier, and ``cycles_per_s`` counts the per-cycle evaluation
only (the one closed-loop cycle that gives the period is in ``wall_time_s``).
"""

from __future__ import annotations

import math
import numbers
import time

from .gait import CycleRecord, GaitConfig, GaitSequencer, Phase, cycle_in_display_units
from .scene import Scene
from .twin import Twin
from .vocabulary import Action, actuation



def _report(record: CycleRecord, free_elongation_m: float) -> dict[str, float]:
    """One cycle of the run's JSON (mm, kPa, s), with ``lost_elongation_mm``: the free
    elongation at the peak pressure minus the elongation reached."""
    return {**cycle_in_display_units(record),
            "lost_elongation_mm": (free_elongation_m - record.elongation_m) * 1e3}


def gait_config(scene: Scene) -> GaitConfig:
    """The scene's gait section as a GaitConfig."""
    return GaitConfig(**scene.gait)


def run(scene: Scene, tier: str, cycles: int, control_dt_s: float = 0.01,
        max_step_s: float | None = None, increments: int = 2, closed_loop: bool | None = None,
        plant_cutoff: bool = False) -> dict:
    """Run ``cycles`` cycles; returns the JSON-ready report (see the CLI's ``run``).

    ``plant_cutoff``: the INFLATE carries the target to the pump, which cuts itself at the
    tier's internal step (:meth:`Twin.step`), as the ROS system does (the twin, a protocol 2
    board); without it the pump stops only at the next control step after the sample that
    reached the target.

    A gait fault (a phase timed out) ends the run with ``fault`` set. The quasi-static tiers
    then report no cycles: their per-cycle evaluation assumes the closed-loop cycle that sets
    their clock reached the target pressure, and it did not. ``warnings`` lists every validity
    range (:mod:`worm_sim.validity`) the scene or the run left.
    """
    _check_count("cycles", cycles)
    _check_count("increments", increments)
    if not (isinstance(control_dt_s, numbers.Real) and math.isfinite(control_dt_s) and control_dt_s > 0):
        raise ValueError(f"control_dt_s: must be a finite number of seconds > 0, got {control_dt_s!r}")
    twin = Twin(scene, tier, max_step_s)
    if closed_loop is None:
        closed_loop = tier not in ("L0", "L1")
    start = time.perf_counter()
    if closed_loop:
        reports, fault = _closed_loop(twin, cycles, control_dt_s, plant_cutoff)
        sim_time = twin.state.time_s
        cycle_wall = time.perf_counter() - start
        warnings = twin.state.warnings
    else:
        clock = Twin(scene, tier, max_step_s)
        period, fault = _period(clock, control_dt_s)
        cycles_start = time.perf_counter()
        reports = [] if fault else _quasi_static(twin, cycles, scene.gait["target_pressure_pa"],
                                                 increments, period)
        cycle_wall = time.perf_counter() - cycles_start
        sim_time = period * len(reports)
        warnings = clock.state.warnings + twin.state.warnings
    wall = time.perf_counter() - start
    state = twin.state
    total = sum(r["displacement_mm"] for r in reports)
    return {
        "scene": scene.name, "tier": tier, "mode": "closed_loop" if closed_loop else "quasi_static",
        "cycles": reports,
        "totals": {"cycles": len(reports), "displacement_mm": total,
                   "mean_displacement_mm": total / len(reports) if reports else 0.0,
                   "backslip_extension_mm": sum(r["backslip_extension_mm"] for r in reports),
                   "backslip_contraction_mm": sum(r["backslip_contraction_mm"] for r in reports),
                   "final_elongation_mm": state.elongation_m * 1e3},
        "wall_time_s": wall, "sim_time_s": sim_time,
        "real_time_factor": sim_time / wall if wall > 0 else float("inf"),
        "cycles_per_s": len(reports) / cycle_wall if cycle_wall > 0 else float("inf"),
        "stable": state.stable, "unstable_reason": state.unstable_reason, "fault": fault,
        "warnings": list(dict.fromkeys(warnings)),
        "settings": {"control_dt_s": control_dt_s, "max_step_s": twin.max_step_s,
                     "plant_cutoff": plant_cutoff,
                     "increments": increments, "scene": scene.to_dict()},
    }


def _check_count(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name}: must be a whole number >= 1, got {value!r}")


def _closed_loop(twin: Twin, cycles: int, dt: float,
                 plant_cutoff: bool = False) -> tuple[list[dict], str]:
    cfg = gait_config(twin.scene)
    seq = GaitSequencer(cfg, cycles)
    s = twin.state
    step = seq.start(s.time_s, s.front_position_m, s.rear_position_m)
    reports: list[dict] = []
    while not step.done:
        cutoff_pa = cfg.target_pressure_pa if plant_cutoff and step.action == Action.INFLATE \
            else 0.0
        s = twin.step(dt, *actuation(step.action, cfg.inflate_duty), cutoff_pa)
        if not s.stable:
            return reports, ""
        step = seq.update(s.time_s, s.pressure_pa, s.elongation_m, s.front_position_m,
                          s.rear_position_m, twin.cutoff.reached)
        rec = step.cycle_record
        if rec is not None:
            reports.append(_report(rec, twin.plant.bellows.free_elongation(rec.peak_pressure_pa)))
    return reports, step.fault


def _period(clock: Twin, dt: float) -> tuple[float, str]:
    """Duration [s] of one closed-loop cycle of ``clock`` (the quasi-static tiers' clock)."""
    reports, fault = _closed_loop(clock, 1, dt)
    return (reports[0]["duration_s"] if reports else 0.0), fault


def _quasi_static(twin: Twin, cycles: int, peak_pa: float, increments: int,
                  period: float) -> list[dict]:
    cycle = twin.tier.cycle
    free = twin.plant.bellows.free_elongation(peak_pa)
    reports = []
    for n in range(1, cycles + 1):
        disp, elong, b_ext, b_con = cycle(peak_pa, increments)
        twin.validity.observe(peak_pa, elong)
        reports.append(_report(CycleRecord(n, elong, disp, peak_pa, period, b_ext, b_con), free))
        if not twin.tier.stable:
            break
    return reports


def learned_settle_time_s(scene: Scene, tier: str = "L2", control_dt_s: float = 0.01) -> float:
    """The settle time of a robot that measures only its pressure (``GaitSequencer``'s
    ``sensorless_settle_s``), learned from the twin: the longer of its ELONGATED and
    CONTRACTED phases in a second closed-loop cycle (the first starts from rest). ValueError
    if the twin's gait faults or goes unstable."""
    twin = Twin(scene, tier)
    cfg = gait_config(scene)
    sequencer = GaitSequencer(cfg, cycles=2)
    s = twin.state
    step = sequencer.start(s.time_s, s.front_position_m, s.rear_position_m)
    phase, entered_s = step.phase, s.time_s
    durations: dict[Phase, float] = {}
    while not step.done:
        s = twin.step(control_dt_s, *actuation(step.action, cfg.inflate_duty))
        if not s.stable:
            raise ValueError(f"settle time: the twin went unstable: {s.unstable_reason}")
        step = sequencer.update(s.time_s, s.pressure_pa, s.elongation_m, s.front_position_m,
                                s.rear_position_m)
        if step.phase != phase:
            durations[phase] = s.time_s - entered_s
            phase, entered_s = step.phase, s.time_s
    if step.fault:
        raise ValueError(f"settle time: the twin's gait faulted: {step.fault}")
    return max(durations[Phase.ELONGATED], durations[Phase.CONTRACTED])
