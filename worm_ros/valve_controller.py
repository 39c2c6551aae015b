"""worm_valve_controller: the only node that commands the pump and the valve.

Subscribes ``/worm/valve_command`` (worm_msgs/ValveCommand); publishes ``/worm/actuator``
(worm_msgs/ActuatorCommand, what it commanded), ``/worm/pump_status`` (worm_msgs/PumpStatus)
and, when the backend has link statistics, ``/diagnostics``. Services ``/worm/estop`` and
``/worm/reset`` (std_srvs/Trigger). The safety policy is ``worm_ros.safety``; the watchdog runs
on the steady clock, so it still fires when sim time or the commanding node stops.
"""
from __future__ import annotations

import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_srvs.srv import Trigger
from worm_msgs.msg import ActuatorCommand, PumpStatus, ValveCommand

from worm_ros.backends import BACKEND_NAMES, backend_class
from worm_ros.params import declare_bool, declare_choice, declare_float
from worm_ros.qos import STATE_QOS
from worm_ros.runtime import run_node
from worm_ros.safety import Action, SafetyLimits, SafetySupervisor

VALID_ACTIONS = {int(a) for a in Action}


class ValveControllerNode(Node):
    """Turns valve commands into pump duty and valve state, under the safety policy."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('worm_valve_controller', **node_kwargs)
        backend_name = declare_choice(self, 'backend', 'sim', 'pump driver', BACKEND_NAMES)
        limits = SafetyLimits(
            max_pressure_pa=declare_float(
                self, 'max_pressure', 12000.0, 'Pa gauge: above it the pump stops', 100.0,
                150000.0),
            command_timeout_s=declare_float(
                self, 'command_timeout', 1.0,
                's (steady clock): INFLATE/HOLD not renewed within it vents', 0.05, 60.0),
            inflate_duty=declare_float(
                self, 'inflate_duty', 1.0, '1: pump PWM duty while inflating', 0.0, 1.0),
            vent_on_overpressure=declare_bool(
                self, 'vent_on_overpressure', True,
                'over max_pressure: vent (true) or hold the air (false)'))
        control_period_s = declare_float(
            self, 'control_period', 0.01, 's (steady clock) between safety checks', 0.001, 1.0)
        self._supervisor = SafetySupervisor(limits)
        self._lock = threading.Lock()

        cls = backend_class(backend_name)
        cls.declare_parameters(self)
        self._backend = cls.from_node(self)
        self._backend.safe_stop()

        self._actuator_pub = self.create_publisher(ActuatorCommand, '/worm/actuator', STATE_QOS)
        self._status_pub = self.create_publisher(PumpStatus, '/worm/pump_status', STATE_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(ValveCommand, '/worm/valve_command', self._on_command,
                                 STATE_QOS)
        self.create_service(Trigger, '/worm/estop', self._on_estop)
        self.create_service(Trigger, '/worm/reset', self._on_reset)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(control_period_s, self._control_step, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self._backend.on_reading = self._control_step
        self.get_logger().info(
            f'backend {backend_name}, max_pressure {limits.max_pressure_pa:g} Pa, '
            f'command_timeout {limits.command_timeout_s:g} s')

    def _on_command(self, msg: ValveCommand) -> None:
        if msg.action not in VALID_ACTIONS:
            self.get_logger().error(
                f'valve_command: unknown action {msg.action}, ignored (expected 0, 1 or 2)')
            return
        with self._lock:
            self._supervisor.command(Action(msg.action), time.monotonic())
        self._control_step()

    def _on_estop(self, request: Trigger.Request, response: Trigger.Response):
        with self._lock:
            self._supervisor.estop()
        self._backend.estop()
        self._control_step()
        self.get_logger().warning('e-stop latched: pump off, venting until /worm/reset')
        response.success, response.message = True, 'e-stop latched'
        return response

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        with self._lock:
            was_latched = self._supervisor.estopped
            self._supervisor.reset()
        self._backend.reset()
        self._control_step()
        response.success = True
        response.message = 'e-stop cleared' if was_latched else 'nothing was latched'
        return response

    def _control_step(self) -> None:
        """Decide and command from the latest reading; serialised, as callers run in parallel."""
        with self._lock:
            reading = self._backend.reading()
            decision = self._supervisor.decide(time.monotonic(), reading.pressure_pa,
                                               reading.link_ok, reading.fault,
                                               reading.fault_text)
            self._backend.apply(decision.pump_duty, decision.valve)
            stamp = self.get_clock().now().to_msg()
            command = ActuatorCommand(pump_duty=decision.pump_duty, valve=decision.valve)
            command.header.stamp = stamp
            self._actuator_pub.publish(command)
            status = PumpStatus(
                pressure=reading.pressure_pa, pump_duty=decision.pump_duty,
                valve=decision.valve, action=int(decision.action), backend=self._backend.name,
                link_ok=reading.link_ok, fault=decision.fault, fault_text=decision.fault_text)
            status.header.stamp = stamp
            self._status_pub.publish(status)

    def _publish_diagnostics(self) -> None:
        diagnostics = self._backend.diagnostics()
        if diagnostics is None:
            return
        status = DiagnosticStatus(
            level=bytes([diagnostics.level]), name='worm_valve_controller: pump link',
            message=diagnostics.message, hardware_id=self._backend.name,
            values=[KeyValue(key=k, value=v) for k, v in diagnostics.values.items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(array)

    def destroy_node(self) -> None:
        """Leave the pump off and the chamber vented, whatever ends the node."""
        self._backend.on_reading = None
        self._backend.safe_stop()
        self._backend.close()
        super().destroy_node()


def main(args=None) -> int:
    return run_node(ValveControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
