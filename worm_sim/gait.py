"""The four-phase gait sequencer: pure logic, no ROS, no physics.

Phases (the paper's 1 to 4): INFLATING until the pressure reaches the target, ELONGATED
until the elongation stops growing, DEFLATING until the pressure is vented, CONTRACTED until
the elongation settles again; then one cycle is complete. Every transition is driven by the
feedback passed to :meth:`GaitSequencer.update`; every phase has a timeout that ends the
gait with a fault naming the phase. Times in s, pressures in Pa (gauge), lengths in m.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, fields

from .params import Param, ParamGroup
from .vocabulary import Action


class Phase(enum.IntEnum):
    IDLE = 0
    INFLATING = 1
    ELONGATED = 2
    DEFLATING = 3
    CONTRACTED = 4


PARAMS = ParamGroup("gait", (
    Param("target_pressure_pa", "Pa", 3000.0, "inflate until this gauge pressure (paper: 3 kPa)",
          lo=0.0, lo_open=True),
    Param("vent_pressure_pa", "Pa", 50.0, "deflation is done below this gauge pressure", lo=0.0,
          lo_open=True),
    Param("settle_rate_m_s", "m/s", 2e-3, "elongation counts as settled below this rate",
          lo=0.0, lo_open=True),
    Param("settle_time_s", "s", 0.1, "the rate must stay below settle_rate for this long", lo=0.0),
    Param("inflate_duty", "1", 1.0, "pump duty the twin's runner uses for INFLATE", lo=0.0,
          lo_open=True, hi=1.0),
    Param("inflate_timeout_s", "s", 10.0, "fault if INFLATING lasts longer", lo=0.0, lo_open=True),
    Param("elongated_timeout_s", "s", 5.0, "fault if ELONGATED lasts longer", lo=0.0, lo_open=True),
    Param("deflate_timeout_s", "s", 10.0, "fault if DEFLATING lasts longer", lo=0.0, lo_open=True),
    Param("contracted_timeout_s", "s", 5.0, "fault if CONTRACTED lasts longer", lo=0.0, lo_open=True),
), doc="four-phase sequencer")


def _default(name: str) -> float:
    return PARAMS.by_name[name].default


@dataclass(frozen=True)
class GaitConfig:
    """Sequencer settings; the defaults and checks are :data:`PARAMS`' (SceneError names the
    key)."""

    target_pressure_pa: float = _default("target_pressure_pa")
    vent_pressure_pa: float = _default("vent_pressure_pa")
    settle_rate_m_s: float = _default("settle_rate_m_s")
    settle_time_s: float = _default("settle_time_s")
    inflate_duty: float = _default("inflate_duty")
    inflate_timeout_s: float = _default("inflate_timeout_s")
    elongated_timeout_s: float = _default("elongated_timeout_s")
    deflate_timeout_s: float = _default("deflate_timeout_s")
    contracted_timeout_s: float = _default("contracted_timeout_s")

    def __post_init__(self) -> None:
        for f in fields(self):
            param = PARAMS.by_name[f.name]
            object.__setattr__(self, f.name, param.coerce(f"gait.{f.name}", getattr(self, f.name)))
        if self.vent_pressure_pa >= self.target_pressure_pa:
            raise ValueError("gait.vent_pressure_pa: must be below gait.target_pressure_pa")

    def timeout(self, phase: Phase) -> float:
        """Timeout [s] of ``phase``."""
        return {Phase.INFLATING: self.inflate_timeout_s, Phase.ELONGATED: self.elongated_timeout_s,
                Phase.DEFLATING: self.deflate_timeout_s,
                Phase.CONTRACTED: self.contracted_timeout_s}[phase]


@dataclass(frozen=True)
class CycleRecord:
    """One completed cycle, in SI units: the one cycle record of the system (the gait
    manager publishes it as worm_msgs/CycleReport; ``cycle_in_display_units`` shows it)."""

    cycle: int                 # 1-based number of the completed cycle
    elongation_m: float        # largest elongation during the cycle
    displacement_m: float      # front displacement over the cycle
    peak_pressure_pa: float
    duration_s: float
    backslip_extension_m: float = 0.0    # rear moving backward while INFLATING/ELONGATED
    backslip_contraction_m: float = 0.0  # front moving backward while DEFLATING/CONTRACTED


def cycle_in_display_units(record: CycleRecord) -> dict[str, float]:
    """``record`` as the CLI's JSON and ``summary.json`` show it: mm, kPa, s."""
    return {"cycle": record.cycle, "displacement_mm": record.displacement_m * 1e3,
            "elongation_mm": record.elongation_m * 1e3,
            "backslip_extension_mm": record.backslip_extension_m * 1e3,
            "backslip_contraction_mm": record.backslip_contraction_m * 1e3,
            "peak_pressure_kpa": record.peak_pressure_pa * 1e-3, "duration_s": record.duration_s}


@dataclass(frozen=True)
class GaitStep:
    phase: Phase
    action: Action
    cycle: int                 # completed cycles
    distance_m: float          # front displacement since start()
    done: bool
    fault: str = ""
    cycle_record: CycleRecord | None = None


_ACTION = {Phase.IDLE: Action.DEFLATE, Phase.INFLATING: Action.INFLATE,
           Phase.ELONGATED: Action.HOLD, Phase.DEFLATING: Action.DEFLATE,
           Phase.CONTRACTED: Action.DEFLATE}


class GaitSequencer:
    """Runs ``cycles`` crawl cycles from feedback. ``IDLE`` means vent (the safe state).

    ``sensorless_settle_s``: a robot with no elongation sensor (real hardware measures only the
    pressure) ends ELONGATED and CONTRACTED after this many seconds, and its transitions use
    measured pressure and time only; None settles on the elongation passed to :meth:`update`.
    """

    def __init__(self, config: GaitConfig, cycles: int,
                 sensorless_settle_s: float | None = None) -> None:
        if not isinstance(cycles, int) or cycles < 1:
            raise ValueError(f"cycles: must be an integer >= 1, got {cycles!r}")
        if sensorless_settle_s is not None and not (math.isfinite(sensorless_settle_s)
                                                    and sensorless_settle_s > 0):
            raise ValueError("sensorless_settle_s: must be a finite time > 0 s, got "
                             f"{sensorless_settle_s!r}")
        self.sensorless_settle_s = sensorless_settle_s
        self.config = config
        self.cycles = cycles
        self.phase = Phase.IDLE
        self.completed = 0
        self.fault = ""
        self._done = False
        self._origin = 0.0
        self._distance = 0.0

    @property
    def done(self) -> bool:
        return self._done

    def start(self, t_s: float, front_position_m: float,
              rear_position_m: float | None = None) -> GaitStep:
        """Begin the first cycle at time ``t_s``."""
        self.completed, self.fault, self._done = 0, "", False
        self._origin = front_position_m
        self._distance = 0.0
        self._positions = (front_position_m, rear_position_m)
        self._begin_cycle(t_s, front_position_m)
        return self._step(None)

    def _begin_cycle(self, t_s: float, front: float) -> None:
        self._cycle_t0, self._cycle_front0 = t_s, front
        self._peak_p, self._peak_e = 0.0, float("-inf")
        self._backslip_ext = self._backslip_con = 0.0
        self._enter(Phase.INFLATING, t_s)

    def _enter(self, phase: Phase, t_s: float) -> None:
        self.phase = phase
        self._phase_t0 = t_s
        self._last = None            # (t, elongation) of the previous update in this phase
        self._calm_since = None      # time since which the elongation rate has been small

    def _settled(self, t_s: float, elongation_m: float) -> bool:
        if self.sensorless_settle_s is not None:
            return t_s - self._phase_t0 >= self.sensorless_settle_s
        last, self._last = self._last, (t_s, elongation_m)
        if last is None or t_s <= last[0]:
            return False
        rate = abs(elongation_m - last[1]) / (t_s - last[0])
        if rate >= self.config.settle_rate_m_s:
            self._calm_since = None
            return False
        if self._calm_since is None:
            self._calm_since = last[0]
        return t_s - self._calm_since >= self.config.settle_time_s

    def update(self, t_s: float, pressure_pa: float, elongation_m: float,
               front_position_m: float, rear_position_m: float | None = None,
               target_reached: bool = False) -> GaitStep:
        """Advance the phase logic with the latest feedback; returns what to command.

        With ``rear_position_m`` the cycle records also count back-slip: the rear moving
        backward while extending, the front moving backward while contracting.
        ``target_reached`` says that whatever cut the pump at the INFLATE target has done so
        (its reading reached it even if this one, later, is lower): INFLATING ends as well.
        """
        if self._done or self.phase == Phase.IDLE:
            return self._step(None)
        cfg = self.config
        self._count_backslip(front_position_m, rear_position_m)
        self._distance = front_position_m - self._origin
        self._peak_p = max(self._peak_p, pressure_pa)
        self._peak_e = max(self._peak_e, elongation_m)
        if t_s - self._phase_t0 > cfg.timeout(self.phase):
            self.fault = (f"timeout in phase {self.phase.name} after {cfg.timeout(self.phase):g} s "
                          f"(pressure {pressure_pa:.0f} Pa, elongation {elongation_m * 1e3:.2f} mm)")
            self._done = True
            self.phase = Phase.IDLE
            return self._step(None)
        record = None
        if self.phase == Phase.INFLATING:
            if target_reached or pressure_pa >= cfg.target_pressure_pa:
                self._enter(Phase.ELONGATED, t_s)
        elif self.phase == Phase.ELONGATED:
            if self._settled(t_s, elongation_m):
                self._enter(Phase.DEFLATING, t_s)
        elif self.phase == Phase.DEFLATING:
            if pressure_pa <= cfg.vent_pressure_pa:
                self._enter(Phase.CONTRACTED, t_s)
        elif self.phase == Phase.CONTRACTED and self._settled(t_s, elongation_m):
            self.completed += 1
            record = CycleRecord(self.completed, self._peak_e, front_position_m - self._cycle_front0,
                                 self._peak_p, t_s - self._cycle_t0, self._backslip_ext,
                                 self._backslip_con)
            if self.completed >= self.cycles:
                self._done = True
                self.phase = Phase.IDLE
            else:
                self._begin_cycle(t_s, front_position_m)
        return self._step(record)

    def _count_backslip(self, front_m: float, rear_m: float | None) -> None:
        """Add the backward motion since the last update to the phase that was in force."""
        last_front, last_rear = self._positions
        self._positions = (front_m, rear_m)
        if self.phase in (Phase.INFLATING, Phase.ELONGATED):
            if rear_m is not None and last_rear is not None:
                self._backslip_ext += max(0.0, last_rear - rear_m)
        else:
            self._backslip_con += max(0.0, last_front - front_m)

    def _step(self, record: CycleRecord | None) -> GaitStep:
        return GaitStep(self.phase, _ACTION[self.phase], self.completed, self._distance,
                        self._done, self.fault, record)
