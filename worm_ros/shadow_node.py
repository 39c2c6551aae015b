"""worm_shadow: the shadow twin, watching the real pump's pressure (``worm_sim.shadow``).

Subscribes ``/worm/actuator`` (worm_msgs/ActuatorCommand, what the valve controller commanded)
and ``/worm/pump_status`` (worm_msgs/PumpStatus, what it measured); a twin of its own is fed
the commands at their stamps, and every fresh pressure reading (``link_ok``) is compared with
the twin's, each once a message stamped ``reorder_s`` later has come (the two topics arrive in
any order under load: a command must not reach the twin after the readings it preceded).
Publishes ``/worm/shadow/deviation`` (worm_msgs/ShadowDeviation) per reading and a
``/diagnostics`` status (OK / WARN / ERROR on the RMS deviation's thresholds
``warn_rms_pa`` / ``error_rms_pa``) every ``diagnostics_period_s`` and at every change of
level. The gait manager aborts its crawl on ERROR when its ``abort_on_shadow_error`` is set.

The scene may carry a calibrated overlay: ``scene_overrides: ['@plant.yaml']`` (from
``python -m worm_sim calibrate``), with ``command_delay_s`` the delay it fitted. ``worm_bringup
--backend serial`` starts it.
"""
from __future__ import annotations

from typing import NoReturn

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.time import Time
from worm_msgs.msg import ActuatorCommand, PumpStatus, ShadowDeviation

import worm_sim
import worm_sim.tiers
from worm_sim.scene import parse_overrides
from worm_sim.sensor import READING_LAG_S
from worm_sim.shadow import ERROR_RMS_PA, WARN_RMS_PA, WINDOW_S, Level, Shadow
from worm_ros import topics
from worm_ros.config import scene_reference
from worm_ros.params import (ParameterError, declare_choice, declare_float, declare_string,
                             declare_string_list)
from worm_ros.qos import RECORD_QOS, STATE_QOS
from worm_ros.runtime import run_node


def _seconds(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


class ShadowNode(Node):
    """Runs :class:`worm_sim.shadow.Shadow` on the robot's commands and pressure readings."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('worm_shadow', **node_kwargs)
        scene_name = declare_string(self, 'scene', 'flat', 'scene name or path of a YAML file')
        override_items = declare_string_list(
            self, 'scene_overrides', [],
            'scene parameters to override, as section.key=value or @overlay.yaml')
        tier = declare_choice(self, 'tier', 'L2', 'fidelity tier of the shadow twin',
                              tuple(worm_sim.tiers.TIERS))
        delay = declare_float(self, 'command_delay_s', 0.0,
                              's from a command stamp to its effect (calibrate fits it)', 0.0, 1.0)
        reorder = declare_float(
            self, 'reorder_s', 0.1,
            's a reading waits for a command stamped before it (the two topics arrive in any '
            'order under load); each deviation comes this much later', 0.0, 5.0)
        lag = declare_float(
            self, 'reading_lag_s', 0.0,
            f's the pressure sensor reads late: the pump board\'s filter {READING_LAG_S:g} s '
            '(config/worm.yaml); 0: the twin\'s own pressure', 0.0, 1.0)
        window = declare_float(self, 'window_s', WINDOW_S, 's of readings in the RMS', 0.01, 600.0)
        warn = declare_float(self, 'warn_rms_pa', WARN_RMS_PA,
                             'Pa: RMS deviation from which the status is WARN', 0.0, 1e6)
        error = declare_float(self, 'error_rms_pa', ERROR_RMS_PA,
                              'Pa: RMS deviation from which the status is ERROR', 0.0, 1e6)
        period = declare_float(self, 'diagnostics_period_s', 1.0,
                               's (steady) between /diagnostics statuses', 0.05, 60.0)
        try:
            scene = worm_sim.load_scene(scene_reference(scene_name),
                                        overrides=parse_overrides(override_items))
            self._shadow = Shadow(scene, tier, window, warn, error, delay, reorder, lag)
        except ValueError as exc:
            raise ParameterError(f'scene: {exc}') from None
        self._reading = None
        self._level: Level | None = None
        self._deviation_pub = self.create_publisher(ShadowDeviation, topics.SHADOW_DEVIATION,
                                                    STATE_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        # every command and reading, as a recorder takes them: on a loaded machine the node
        # stalls for longer than STATE_QOS's ten samples (0.1 s of commands), and a command it
        # never saw leaves its twin an inflation behind (beside a busy test suite a run compared
        # 810 of 890 readings and missed an inflation that a replay of its bag predicts)
        self.create_subscription(ActuatorCommand, topics.ACTUATOR, self._on_actuator, RECORD_QOS)
        self.create_subscription(PumpStatus, topics.PUMP_STATUS, self._on_status, RECORD_QOS)
        self.create_timer(period, self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'shadow of scene {scene_name} ({tier}), thresholds WARN {warn:g} '
                               f'Pa, ERROR {error:g} Pa over {window:g} s')

    def _on_actuator(self, msg: ActuatorCommand) -> None:
        try:
            self._shadow.command(_seconds(msg.header.stamp), float(msg.pump_duty), int(msg.valve),
                                 float(msg.pump_cutoff_pressure))
        except ValueError as exc:
            self.get_logger().error(f'actuator: {exc}', throttle_duration_sec=1.0)

    def _on_status(self, msg: PumpStatus) -> None:
        if not msg.link_ok:                  # no fresh reading: nothing measured
            return
        for reading in self._shadow.observe(_seconds(msg.header.stamp), msg.pressure):
            self._publish(reading, Time(nanoseconds=round(reading.time_s * 1e9)).to_msg())

    def _publish(self, reading, stamp) -> None:
        self._reading = reading
        out = ShadowDeviation(measured_pressure=reading.measured_pa,
                              predicted_pressure=reading.predicted_pa,
                              deviation=reading.deviation_pa, rms_deviation=reading.rms_pa,
                              window=self._shadow.window_s, horizon=reading.horizon_s,
                              level=int(reading.level))
        out.header.stamp = stamp
        self._deviation_pub.publish(out)
        if reading.level != self._level:
            self._on_level(reading)

    def _on_level(self, reading) -> None:
        self._level = reading.level
        text = f'shadow {reading.level.name}: {reading.message}'
        if reading.level == Level.ERROR:     # one call site per severity (rclpy's rule)
            self.get_logger().error(text)
        elif reading.level == Level.WARN:
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)
        self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        reading = self._reading
        if reading is None:
            return
        status = DiagnosticStatus(
            level=bytes([int(reading.level)]), name=f'{self.get_fully_qualified_name()}: shadow twin',
            message=reading.message, hardware_id='shadow twin',
            values=[KeyValue(key=k, value=f'{v:.6g}') for k, v in (
                ('measured_pressure_pa', reading.measured_pa),
                ('predicted_pressure_pa', reading.predicted_pa),
                ('deviation_pa', reading.deviation_pa), ('rms_deviation_pa', reading.rms_pa),
                ('horizon_s', reading.horizon_s), ('warn_rms_pa', self._shadow.warn_rms_pa),
                ('error_rms_pa', self._shadow.error_rms_pa))])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(array)


def main(args=None) -> NoReturn:
    run_node(ShadowNode, args)


if __name__ == '__main__':
    main()
