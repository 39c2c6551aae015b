"""The simulated plant: pressure comes from the digital twin's ``/worm/state``.

The twin integrates whatever the valve controller publishes on ``/worm/actuator``, so this
backend has nothing to send: ``apply`` only records the command, and the readings are the
twin's. The INFLATE target reaches the twin on that topic too (``pump_cutoff_pressure``), and
the twin cuts its pump at its own samples, as a protocol 2 board does at its ADC rate. A twin that stops publishing (for longer than ``sim_state_timeout_s``) is a lost link, counted
from the controller's own resume when it was itself not running (``worm_ros.stall.StallGuard``: the
states sent meanwhile are still queued); a twin that reports itself unstable is an implausible
sensor. In lockstep the twin waits for
the controller's answer to each state before it sends the next, so only a twin that is late
after an answer is lost.
"""
from __future__ import annotations

import threading
import time

from rclpy.node import Node
from rclpy.time import Time
from worm_msgs.msg import ActuatorCommand, PumpStatus, WormState

from worm_ros import topics
from worm_ros.backends.base import BackendReading, PumpBackend, ResetOutcome
from worm_ros.params import declare_float
from worm_ros.qos import CONTROL_QOS, LOCKSTEP_CONTROL_QOS
from worm_ros.stall import StallGuard


class SimBackend(PumpBackend):
    """Reads the twin's pressure; commands reach the twin through ``/worm/actuator``."""

    name = 'sim'
    readings_on_executor = True  # the twin's state comes in on a subscription

    def __init__(self, node: Node, state_timeout_s: float, lockstep: bool = False) -> None:
        self._state_timeout_s = state_timeout_s
        self._lockstep = lockstep
        self._lock = threading.Lock()
        self._state: WormState | None = None
        self._stamp_s: float | None = None
        self._answered_s: float | None = None  # lockstep: when the latest state was answered
        self._stall = StallGuard()  # readings are taken every control step
        self._duty = 0.0
        self._valve = ActuatorCommand.VALVE_VENT
        self._node = node
        self._subscription = node.create_subscription(
            WormState, topics.STATE, self._on_state,
            LOCKSTEP_CONTROL_QOS if lockstep else CONTROL_QOS)

    @classmethod
    def declare_parameters(cls, node: Node) -> None:
        declare_float(node, 'sim_state_timeout_s', 0.5,
                      's (steady clock): a twin silent for longer is a lost link', 0.01, 60.0,
                      old_name='sim_state_timeout')

    @classmethod
    def from_node(cls, node: Node) -> SimBackend:
        return cls(node, node.get_parameter('sim_state_timeout_s').value,
                   node.get_parameter('lockstep').value)

    def _on_state(self, msg: WormState) -> None:
        with self._lock:
            self._state = msg
            self._stamp_s = time.monotonic()
            self._answered_s = None
        self.notify_reading()

    def answered(self) -> None:
        with self._lock:
            self._answered_s = time.monotonic()

    @property
    def plant_cuts_at_target(self) -> bool:
        return True

    def apply(self, pump_duty: float, valve: int, target_pressure_pa: float = 0.0) -> None:
        with self._lock:
            self._duty, self._valve = pump_duty, valve

    def reading(self) -> BackendReading:
        with self._lock:
            state, stamp_s, duty, valve = self._state, self._stamp_s, self._duty, self._valve
            answered_s = self._answered_s
        if state is None:
            return BackendReading(0.0, duty, valve, link_ok=False, fault=PumpStatus.FAULT_LINK,
                                  fault_text='no state from the twin yet')
        now_s = time.monotonic()
        self._stall.tick(now_s)
        if self._lockstep:  # a twin waiting for our answer is not late
            fresh = answered_s is None or \
                now_s - max(answered_s, self._stall.resumed_s) <= self._state_timeout_s
        else:
            fresh = now_s - max(stamp_s, self._stall.resumed_s) <= self._state_timeout_s
        fault, text = 0, ''
        if not fresh:
            fault, text = PumpStatus.FAULT_LINK, 'twin state is stale'
        elif not state.stable:
            fault, text = PumpStatus.FAULT_SENSOR, f'twin unstable: {state.unstable_reason}'
        return BackendReading(state.pressure, duty, valve, link_ok=fresh, fault=fault,
                              fault_text=text, stamp_s=stamp_s,
                              target_reached=state.pump_cut_at_target,
                              sample_time_ns=Time.from_msg(state.header.stamp).nanoseconds)

    def close(self) -> None:
        """Stop listening to the twin (the node's cleanup)."""
        self._node.destroy_subscription(self._subscription)

    def estop(self) -> None:
        """Nothing to forward: the node commands the safe state on ``/worm/actuator``."""

    def reset(self) -> ResetOutcome:
        """The twin latches nothing."""
        return ResetOutcome()

    def safe_stop(self) -> None:
        self.apply(0.0, ActuatorCommand.VALVE_VENT)
