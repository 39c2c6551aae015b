"""The shadow twin: the twin fed the robot's own commands, compared with its measured pressure.

:class:`Shadow` steps a :class:`~worm_sim.twin.Twin` through the pump and valve commands the
robot received (``command``, with the pump's cut-off at the INFLATE target when the command
carries one), each taking effect ``command_delay_s`` after its stamp (the delay
``calibrate`` fits), and at every measured pressure (``measure``) reports the measured minus
the predicted pressure, its RMS over the last ``window_s`` seconds, and the prediction horizon
(how long the shadow has run open loop: it is never corrected by a measurement). The
predicted pressure is read as the robot's sensor reads it: through a first-order lag of
``reading_lag_s`` (the pump board's filter, :data:`worm_sim.sensor.READING_LAG_S`), the pump
cut where that reading comes within half a count of the target, as the board cuts (0, the
default: the twin's own pressure, cut at the target, as a twin plant does). The RMS sets
the level, as ``diagnostic_msgs/DiagnosticStatus`` counts them: OK below ``warn_rms_pa``,
WARN from it, ERROR from ``error_rms_pa``. A leak, a blocked vent or a failing pump moves the
pressure away from the model's and raises the level; a calibrated scene (an overlay from
``python -m worm_sim calibrate``) lowers the deviation of a healthy robot.

Times are the commands' and measurements' stamps [s] (any origin, increasing); no ROS here
(the node is ``worm_ros.shadow_node``). Commands and measurements that come on two streams may
arrive out of stamp order (a command after readings stamped later): :meth:`observe` holds each
reading back until something stamped ``reorder_s`` later has arrived, so a command late by less
than that still acts at its stamp (:meth:`measure` compares at once).
"""

from __future__ import annotations

import bisect
import collections
import enum
import math
from dataclasses import dataclass

from .cutoff import TargetCutoff, check_target
from .scene import Scene
from .sensor import lagged_step
from .twin import Twin
from .vocabulary import Valve

#: default thresholds on the RMS deviation [Pa]: WARN ten times the board's sensor noise
#: (14 Pa, one ADC count), ERROR at a tenth of the paper's 3 kPa working pressure
WARN_RMS_PA = 150.0
ERROR_RMS_PA = 300.0
#: default RMS window [s]: about two crawl cycles
WINDOW_S = 2.0


class Level(enum.IntEnum):
    """The diagnostic level (the values of ``diagnostic_msgs/DiagnosticStatus``)."""

    OK = 0
    WARN = 1
    ERROR = 2


@dataclass(frozen=True)
class ShadowReading:
    """One comparison, SI units: pressures gauge [Pa], times [s]."""

    time_s: float
    measured_pa: float
    predicted_pa: float
    deviation_pa: float        # measured - predicted
    rms_pa: float              # RMS deviation over the window
    horizon_s: float           # open-loop prediction time: since the first command
    level: Level
    message: str


def _positive(name: str, value: float) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name}: must be a positive number, got {value!r}")
    return float(value)


#: Pa gauge: at most this measured, the chamber is taken as vented, the state the shadow's twin
#: starts in. A shadow whose first command comes while the robot's chamber holds more (it joined
#: a running robot, or subscribed after the first INFLATE) waits for a vented chamber to start.
VENTED_PA = 100.0


class Shadow:
    """``Shadow(scene, tier, window_s, warn_rms_pa, error_rms_pa, command_delay_s, reorder_s,
    reading_lag_s)``; see the module doc."""

    def __init__(self, scene: Scene | str, tier: str = "L2", window_s: float = WINDOW_S,
                 warn_rms_pa: float = WARN_RMS_PA, error_rms_pa: float = ERROR_RMS_PA,
                 command_delay_s: float = 0.0, reorder_s: float = 0.0,
                 reading_lag_s: float = 0.0) -> None:
        self.window_s = _positive("window_s", window_s)
        self.warn_rms_pa = _positive("warn_rms_pa", warn_rms_pa)
        self.error_rms_pa = _positive("error_rms_pa", error_rms_pa)
        if self.error_rms_pa < self.warn_rms_pa:
            raise ValueError(f"error_rms_pa: {error_rms_pa} Pa must not be below warn_rms_pa "
                             f"= {warn_rms_pa} Pa")
        if not (isinstance(command_delay_s, (int, float)) and 0.0 <= command_delay_s < math.inf):
            raise ValueError(f"command_delay_s: must be a number of seconds >= 0, got {command_delay_s!r}")
        self.delay_s = float(command_delay_s)
        if not (isinstance(reorder_s, (int, float)) and 0.0 <= reorder_s < math.inf):
            raise ValueError(f"reorder_s: must be a number of seconds >= 0, got {reorder_s!r}")
        self.reorder_s = float(reorder_s)
        if not (isinstance(reading_lag_s, (int, float)) and 0.0 <= reading_lag_s < math.inf):
            raise ValueError(f"reading_lag_s: must be a number of seconds >= 0, got {reading_lag_s!r}")
        self.reading_lag_s = float(reading_lag_s)
        self._held_back: collections.deque = collections.deque()   # (stamp, pressure) to compare
        self._newest_s = -math.inf              # the latest stamp of anything received
        self.twin = Twin(scene, tier=tier)
        self._reading_pa = self.twin.state.pressure_pa   # the sensor's view of the twin
        # the board cuts its pump on that reading; the twin's own plant on its own pressure
        self._latch = TargetCutoff() if self.reading_lag_s > 0.0 else None
        self._start_s: float | None = None      # stamp of the first command: the twin's t = 0
        self._last_measured_pa: float | None = None   # the newest reading received (observe)
        self._held = (0.0, int(Valve.VENT), 0.0)    # before any command: pump off, venting
        self._pending: collections.deque = collections.deque()
        self._squares: collections.deque = collections.deque()
        self._sum = 0.0

    def command(self, time_s: float, pump_duty: float, valve: int,
                pump_cutoff_pa: float = 0.0) -> None:
        """A command the robot received at ``time_s`` [s]: ``pump_duty`` in [0, 1], ``valve``,
        and the gauge pressure [Pa] at which the plant cuts its pump (0: none)."""
        if not 0.0 <= pump_duty <= 1.0 or valve not in (Valve.CLOSED, Valve.VENT):
            raise ValueError(f"command: pump_duty {pump_duty!r} must be in [0, 1] and valve "
                             f"{valve!r} 0 or 1")
        cutoff = check_target(pump_cutoff_pa)
        if self._start_s is None:
            if self._last_measured_pa is not None and self._last_measured_pa > VENTED_PA:
                return      # joined a running robot: wait for a vented chamber, the twin's start
            self._start_s = float(time_s)
        self._newest_s = max(self._newest_s, float(time_s))
        entry = (float(time_s) + self.delay_s, (float(pump_duty), int(valve), cutoff))
        if self._pending and entry[0] < self._pending[-1][0]:     # arrived out of order
            self._pending.insert(bisect.bisect_right([e[0] for e in self._pending], entry[0]),
                                 entry)
        else:
            self._pending.append(entry)

    @property
    def time_s(self) -> float:
        """The stamp the twin has reached [s] (None before the first command)."""
        return None if self._start_s is None else self._start_s + self.twin.state.time_s

    def _advance_to(self, time_s: float) -> None:
        while self._pending and self._pending[0][0] <= time_s:
            effective, held = self._pending.popleft()
            self._step_to(effective)
            self._held = held
        self._step_to(time_s)

    def _step_to(self, time_s: float) -> None:
        dt = time_s - self.time_s
        if dt > 0.0:
            duty, valve, cutoff = self._held
            self._reading_pa = lagged_step(self.twin, dt, duty, valve, self._reading_pa,
                                           self.reading_lag_s, cutoff, self._latch)

    def observe(self, time_s: float, pressure_pa: float) -> list[ShadowReading]:
        """Hold the pressure measured at ``time_s`` [s] back, and compare every held reading
        stamped ``reorder_s`` or more before the latest stamp received (this one or a
        command's), in stamp order: the readings compared now (see :meth:`measure`)."""
        self._newest_s = max(self._newest_s, float(time_s))
        self._last_measured_pa = float(pressure_pa)
        bisect.insort(self._held_back, (float(time_s), float(pressure_pa)))
        readings = []
        while self._held_back and self._held_back[0][0] <= self._newest_s - self.reorder_s:
            reading = self.measure(*self._held_back.popleft())
            if reading is not None:
                readings.append(reading)
        return readings

    def measure(self, time_s: float, pressure_pa: float) -> ShadowReading | None:
        """Compare the pressure measured at ``time_s`` [s] with the shadow's; None before the
        first command (the shadow has nothing to predict from)."""
        if self._start_s is None or time_s < self._start_s:
            return None
        self._advance_to(float(time_s))
        state = self.twin.state
        predicted = self._reading_pa
        deviation = float(pressure_pa) - predicted
        self._squares.append((float(time_s), deviation * deviation))
        self._sum += deviation * deviation
        while self._squares[0][0] < time_s - self.window_s:
            self._sum -= self._squares.popleft()[1]
        rms = math.sqrt(max(self._sum, 0.0) / len(self._squares))
        if not state.stable:
            level, message = Level.ERROR, f"shadow twin unstable: {state.unstable_reason}"
        elif rms >= self.error_rms_pa:
            level = Level.ERROR
            message = f"pressure deviation RMS {rms:.0f} Pa >= error threshold {self.error_rms_pa:g} Pa"
        elif rms >= self.warn_rms_pa:
            level = Level.WARN
            message = f"pressure deviation RMS {rms:.0f} Pa >= warn threshold {self.warn_rms_pa:g} Pa"
        else:
            level, message = Level.OK, f"pressure deviation RMS {rms:.0f} Pa"
        return ShadowReading(float(time_s), float(pressure_pa), predicted, deviation, rms,
                             float(time_s) - self._start_s, level, message)
