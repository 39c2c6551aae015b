"""worm_sim_node: the digital twin, a thin ROS adapter around ``worm_sim.Twin``.

Subscribes ``/worm/actuator`` (worm_msgs/ActuatorCommand) and publishes ``/worm/state``
(worm_msgs/WormState) every ``step_period`` of sim time, and ``/clock`` when
``publish_clock`` is true. It steps on its own steady clock: one step of ``step_period`` sim
seconds every ``step_period / real_time_factor`` wall seconds. With real hardware it runs as a
shadow twin, fed by the same actuator commands as the pump.
"""
from __future__ import annotations

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from worm_msgs.msg import ActuatorCommand, WormState

import worm_sim
import worm_sim.tiers
from worm_sim.scene import parse_overrides
from worm_ros.config import scene_reference
from worm_ros.params import (ParameterError, declare_bool, declare_choice, declare_float,
                             declare_string, declare_string_list)
from worm_ros.qos import CONTROL_QOS, STATE_QOS
from worm_ros.runtime import run_node

TIERS = tuple(worm_sim.tiers.TIERS)
VALVES = (ActuatorCommand.VALVE_CLOSED, ActuatorCommand.VALVE_VENT)


class WormSimNode(Node):
    """Integrates the twin under the latest actuator command and publishes its state."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('worm_sim_node', **node_kwargs)
        scene_name = declare_string(self, 'scene', 'flat', 'scene name or path of a YAML file')
        override_items = declare_string_list(
            self, 'scene_overrides', [], 'scene parameters to override, as section.key=value')
        tier = declare_choice(self, 'tier', 'L2', 'fidelity tier of the twin', TIERS)
        self._step_s = declare_float(self, 'step_period', 0.005,
                                     's of sim time advanced per tick and published', 1e-4, 0.1)
        real_time_factor = declare_float(self, 'real_time_factor', 1.0,
                                         '1: sim seconds per wall second', 0.01, 1000.0)
        publish_clock = declare_bool(self, 'publish_clock', False,
                                     'publish /clock from the twin (sim time)')
        try:
            overrides = parse_overrides(override_items)
        except ValueError as error:
            raise ParameterError(f'scene_overrides: {error}') from None
        try:
            scene = worm_sim.load_scene(scene_reference(scene_name), overrides=overrides)
            self._twin = worm_sim.Twin(scene, tier=tier)
        except ValueError as error:
            raise ParameterError(f'scene: {error}') from None
        self._duty = 0.0
        self._valve = ActuatorCommand.VALVE_VENT

        self._state_pub = self.create_publisher(WormState, '/worm/state', STATE_QOS)
        self._clock_pub = self.create_publisher(ClockMsg, '/clock', 10) if publish_clock else None
        self.create_subscription(ActuatorCommand, '/worm/actuator', self._on_actuator,
                                 CONTROL_QOS)
        self.create_timer(self._step_s / real_time_factor, self._tick,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'scene {scene_name}, tier {tier}, step {self._step_s:g} s, '
                               f'real-time factor {real_time_factor:g}')

    def _on_actuator(self, msg: ActuatorCommand) -> None:
        if not 0.0 <= msg.pump_duty <= 1.0 or msg.valve not in VALVES:
            self.get_logger().error(
                f'actuator: refused pump_duty={msg.pump_duty} valve={msg.valve} '
                '(duty must be in [0, 1], valve 0 or 1)', throttle_duration_sec=1.0)
            return
        self._duty, self._valve = float(msg.pump_duty), int(msg.valve)

    def _tick(self) -> None:
        if self._twin.state.stable:
            self._twin.step(self._step_s, self._duty, self._valve)
        state = self._twin.state
        if self._clock_pub is not None:
            stamp = Time(nanoseconds=round(state.time_s * 1e9)).to_msg()
            self._clock_pub.publish(ClockMsg(clock=stamp))
        else:
            stamp = self.get_clock().now().to_msg()
        msg = WormState(
            body_length=state.body_length_m, elongation=state.elongation_m,
            pressure=state.pressure_pa, front_position=state.front_position_m,
            rear_position=state.rear_position_m,
            front_anchor=WormState.ANCHOR_ENGAGED if state.front_anchor
            else WormState.ANCHOR_RELEASED,
            rear_anchor=WormState.ANCHOR_ENGAGED if state.rear_anchor
            else WormState.ANCHOR_RELEASED,
            front_slipping=state.front_slipping, rear_slipping=state.rear_slipping,
            tier=self._twin.tier_name, stable=state.stable, unstable_reason=state.unstable_reason,
            warnings=list(state.warnings))
        msg.header.stamp = stamp
        msg.header.frame_id = 'world'
        self._state_pub.publish(msg)


def main(args=None) -> int:
    return run_node(WormSimNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
