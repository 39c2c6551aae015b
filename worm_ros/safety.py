"""The valve controller's safety policy, as plain logic with no ROS in it.

Given the gait's requested action and what the backend reads, decide the pump duty and valve
that are actually commanded, and which faults are active. Rules, in priority order:

1. e-stop latched (until ``reset``): pump off, vent.
2. no fresh reading from the backend: pump off, vent (FAULT_LINK).
3. implausible reading or a fault the board latched: pump off, vent.
4. a writer of valve commands other than the commander: pump off, vent (FAULT_COMMANDER), and
   the command in force is dropped, so only a new command restarts anything once it is gone.
   A commander that leaves drops its command too (vent, no fault).
5. over-pressure (``pressure > max_pressure_pa``): pump off, and vent (or hold, as configured)
   until the pressure is below ``max_pressure_pa * rearm_fraction``.
6. command watchdog: INFLATE or HOLD not renewed within ``command_timeout_s``: vent (counted
   from the first decision after the controller was itself not running, ``StallGuard``)
   (FAULT_WATCHDOG). DEFLATE is already the safe state and needs no renewal.
7. target: an INFLATE with a target pressure becomes HOLD once a reading reaches the target,
   until the next command without it (``worm_sim.cutoff``).
Before the first command the controller vents, with no fault.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from worm_sim.cutoff import TargetCutoff
from worm_sim.vocabulary import REARM_FRACTION, Action, Valve, actuation
from worm_ros.bits import flag_names
from worm_ros.stall import StallGuard

class Fault(IntEnum):
    """worm_msgs/PumpStatus FAULT_* bits (the board's own bits are
    ``worm_ros.pump_link.codec.BoardFault``)."""

    OVERPRESSURE = 1
    WATCHDOG = 2
    ESTOP = 4
    LINK = 8
    SENSOR = 16
    PUMP_ON_TIME = 32
    BOARD = 64
    COMMANDER = 128


def fault_names(bits: int) -> str:
    """``ESTOP|LINK`` for PumpStatus FAULT_* bits; an unknown bit is named by its value."""
    return flag_names(bits, Fault)


#: Pa gauge: defaults of the valve controller's ``max_pressure_pa`` and the gait manager's
#: ``max_goal_pressure_pa`` (the bellows were validated up to 12 kPa).
DEFAULT_MAX_PRESSURE_PA = 15000.0
DEFAULT_MAX_GOAL_PRESSURE_PA = 12000.0

#: A crawl goal may ask for at most this fraction of the controller's ``max_pressure_pa``: the
#: rest absorbs the overshoot of the pressure past the target before the pump stops.
GOAL_PRESSURE_MARGIN = 0.8


def check_goal_pressure_margin(max_goal_pressure_pa: float, max_pressure_pa: float) -> None:
    """ValueError naming both parameters if goals could ask for a pressure that trips the
    controller's limit (``max_goal_pressure_pa`` above GOAL_PRESSURE_MARGIN of ``max_pressure_pa``)."""
    if max_goal_pressure_pa > GOAL_PRESSURE_MARGIN * max_pressure_pa:
        raise ValueError(
            f'max_goal_pressure_pa: {max_goal_pressure_pa:g} Pa is above '
            f'{GOAL_PRESSURE_MARGIN:.0%} of the valve controller\'s max_pressure_pa '
            f'({max_pressure_pa:g} Pa); lower it to {GOAL_PRESSURE_MARGIN * max_pressure_pa:g} Pa '
            'or raise max_pressure_pa')


SAFE_FAULTS = Fault.LINK | Fault.SENSOR | Fault.PUMP_ON_TIME | Fault.BOARD


@dataclass(frozen=True)
class SafetyLimits:
    """Limits of the policy; pressures in Pa gauge, times in s, duty in [0, 1]."""

    max_pressure_pa: float
    command_timeout_s: float
    inflate_duty: float
    vent_on_overpressure: bool = True
    rearm_fraction: float = REARM_FRACTION

    def __post_init__(self) -> None:
        if not self.max_pressure_pa > 0.0:
            raise ValueError(f'max_pressure_pa: must be > 0 Pa, got {self.max_pressure_pa}')
        if not self.command_timeout_s > 0.0:
            raise ValueError(f'command_timeout_s: must be > 0 s, got {self.command_timeout_s}')
        if not 0.0 <= self.inflate_duty <= 1.0:
            raise ValueError(f'inflate_duty: must be in [0, 1], got {self.inflate_duty}')
        if not 0.0 < self.rearm_fraction < 1.0:
            raise ValueError(f'rearm_fraction: must be in (0, 1), got {self.rearm_fraction}')


@dataclass(frozen=True)
class Decision:
    """What to command now: duty in [0, 1], valve, the action in force, FAULT_* bits, why;
    the INFLATE target in force (Pa, 0 if none) and whether it was reached."""

    pump_duty: float
    valve: int
    action: Action
    fault: int
    fault_text: str
    target_pa: float = 0.0
    target_reached: bool = False


class SafetySupervisor:
    """Stateful policy: remembers the e-stop latch, the over-pressure latch and the watchdog."""

    def __init__(self, limits: SafetyLimits) -> None:
        self.limits = limits
        self._requested: Action | None = None
        self._requested_at_s = 0.0
        self._stall = StallGuard()  # decide() runs every control step
        self._estop = False
        self._overpressure = False
        self._intruders: tuple[str, ...] = ()
        self._void_before_ns = -1  # commands sent (source clock, ns) up to this are refused
        self._cutoff = TargetCutoff()

    @property
    def estopped(self) -> bool:
        return self._estop

    def writers(self, foreign: tuple[str, ...], commander_lost: bool, now_ns: int) -> None:
        """Who writes valve commands as of ``now_ns`` (wall clock, ns): ``foreign`` names every
        writer that is not the commander, ``commander_lost`` says the commander has just left;
        either drops the command in force. Once the foreign writers are gone, every command
        sent before ``now_ns`` stays refused, so none of theirs still in a queue can count."""
        if foreign or commander_lost:
            self._drop_command()
        if self._intruders:
            self._void_before_ns = now_ns
        self._intruders = tuple(foreign)

    def command(self, action: Action, now_s: float, sent_ns: int | None = None,
                target_pa: float = 0.0) -> None:
        """Record a valve command received at monotonic time ``now_s`` (s) and sent at
        ``sent_ns`` (the writer's wall clock, ns, if known), with its target pressure (Pa, 0:
        none; only an INFLATE's counts). Refused while a foreign writer is on the topic, since
        it cannot be told from the commander's, and when it was sent before the last foreign
        writer was seen gone."""
        if self._intruders or (sent_ns is not None and sent_ns <= self._void_before_ns):
            return
        self._requested, self._requested_at_s = Action(action), now_s
        self._cutoff.command(target_pa if action == Action.INFLATE else 0.0)

    def _drop_command(self) -> None:
        self._requested = None
        self._cutoff.command(0.0)

    def release(self) -> None:
        """Drop the command in force (the controller was deactivated): vent, no fault; only a
        new command restarts anything."""
        self._drop_command()

    def estop(self) -> None:
        """Latch the emergency stop."""
        self._estop = True

    def reset(self) -> list[str]:
        """Clear the e-stop latch; the gait must command again before anything moves. Returns
        what this cleared (empty if nothing was latched here)."""
        cleared = ['e-stop'] if self._estop else []
        self._estop = False
        self._drop_command()
        return cleared

    def decide(self, now_s: float, pressure_pa: float, link_ok: bool,
               backend_fault: int = 0, backend_fault_text: str = '',
               plant_target_reached: bool = False) -> Decision:
        """Apply the rules above at monotonic time ``now_s`` (s) to the latest reading;
        ``plant_target_reached``: the plant says it cut its pump at the target itself (its own
        reading, which this one may have missed)."""
        limits = self.limits
        self._stall.tick(now_s)
        if pressure_pa > limits.max_pressure_pa:
            self._overpressure = True
        elif pressure_pa < limits.max_pressure_pa * limits.rearm_fraction:
            self._overpressure = False

        if self._estop:
            return self._vent(Fault.ESTOP | backend_fault, 'e-stop latched', backend_fault_text)
        if not link_ok:
            return self._vent(Fault.LINK | backend_fault, 'no fresh reading', backend_fault_text)
        if backend_fault & SAFE_FAULTS:
            return self._vent(backend_fault, '', backend_fault_text)
        if self._intruders:
            return self._vent(Fault.COMMANDER | backend_fault,
                              f'valve commands refused: {", ".join(self._intruders)} is not '
                              'the commander', backend_fault_text)
        if self._requested is None:
            return Decision(0.0, Valve.VENT, Action.DEFLATE, backend_fault, backend_fault_text)

        action = self._requested
        fault, texts = backend_fault, [backend_fault_text] if backend_fault_text else []
        cutoff = self._cutoff
        if plant_target_reached:
            cutoff.trip()
        if action == Action.INFLATE and cutoff.observe(pressure_pa):
            action = Action.HOLD
        watched = action in (Action.INFLATE, Action.HOLD)
        silent_s = now_s - max(self._requested_at_s, self._stall.resumed_s)
        if watched and silent_s > limits.command_timeout_s:
            fault |= Fault.WATCHDOG
            texts.append(f'no valve command for {limits.command_timeout_s:g} s')
            action = Action.DEFLATE
        if self._overpressure:
            fault |= Fault.OVERPRESSURE
            texts.append(f'pressure above {limits.max_pressure_pa:g} Pa')
            if limits.vent_on_overpressure:
                action = Action.DEFLATE
            elif action == Action.INFLATE:
                action = Action.HOLD
        duty, valve = actuation(action, limits.inflate_duty)
        return Decision(duty, valve, action, fault, '; '.join(texts), cutoff.target_pa,
                        cutoff.reached)

    @staticmethod
    def _vent(fault: int, text: str, backend_text: str) -> Decision:
        joined = '; '.join(t for t in (text, backend_text) if t)
        return Decision(0.0, Valve.VENT, Action.DEFLATE, int(fault), joined)
