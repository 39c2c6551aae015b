"""worm_sim_node: the digital twin, a thin ROS adapter around ``worm_sim.Twin``.

Subscribes ``/worm/actuator`` (worm_msgs/ActuatorCommand) and publishes ``/worm/state``
(worm_msgs/WormState) every ``step_period_s`` of sim time, and ``/clock`` when
``publish_clock`` is true; the robot for RViz and Foxglove (``/worm/markers`` and ``/tf``, see
``worm_ros.markers``) every ``marker_period_s``. It steps on its own steady clock: one step of
``step_period_s`` sim seconds every ``step_period / real_time_factor`` wall seconds; in
lockstep (``lockstep``) one step per answer of the valve controller, paced to at most
``real_time_factor`` (0: as fast as the answers come). With real hardware it runs as a
shadow twin, fed by the same actuator commands as the pump.

It fails safe like the pump-driver board: with no valid ``/worm/actuator`` message for
``actuator_timeout_s`` seconds of steady clock (and before the first), the simulated pump stops
and the valve vents, and ``WormState.actuator_timeout`` is true. A twin that was itself not
running for a while counts the silence from its first step after (``worm_ros.stall.StallGuard``). Like a protocol 2 board it
cuts its own pump at the INFLATE target (``ActuatorCommand.pump_cutoff_pressure``), at the
tier's internal step (``worm_sim.Twin.step``), so the peak does not depend on how late the
controller is. It measures the real-time
factor it reaches over each second of wall time and warns when that falls below
``RTF_WARN_FRACTION`` of the request.
"""
from __future__ import annotations

import time
from typing import NoReturn

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from worm_msgs.msg import ActuatorCommand, WormState

import worm_sim
import worm_sim.tiers
from worm_sim.cutoff import check_target
from worm_sim.scene import parse_overrides
from worm_ros import topics
from worm_ros.config import scene_reference
from worm_ros.markers import RobotView
from worm_ros.params import (ParameterError, declare_bool, declare_choice, declare_float,
                             declare_string, declare_string_list)
from worm_ros.qos import (CONTROL_QOS, LOCKSTEP_CONTROL_QOS, LOCKSTEP_QOS, STATE_QOS,
                          LockstepEntities)
from worm_ros.real_time import RealTimeFactorMeter
from worm_ros.runtime import run_node
from worm_ros.stall import StallGuard

TIERS = tuple(worm_sim.tiers.TIERS)
VALVES = (ActuatorCommand.VALVE_CLOSED, ActuatorCommand.VALVE_VENT)
#: A second of wall time below this fraction of the requested real-time factor is reported.
RTF_WARN_FRACTION = 0.9
WARN_THROTTLE_S = 5.0


class WormSimNode(LockstepEntities, Node):
    """Integrates the twin under the latest actuator command and publishes its state."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('worm_sim_node', **node_kwargs)
        scene_name = declare_string(self, 'scene', 'flat', 'scene name or path of a YAML file')
        override_items = declare_string_list(
            self, 'scene_overrides', [], 'scene parameters to override, as section.key=value')
        tier = declare_choice(self, 'tier', 'L2', 'fidelity tier of the twin', TIERS)
        self._step_s = declare_float(self, 'step_period_s', 0.005,
                                     's of sim time advanced per tick and published', 1e-4, 0.1,
                                     old_name='step_period')
        self._real_time_factor = declare_float(
            self, 'real_time_factor', 1.0,
            '1: sim seconds per wall second (at most, in lockstep; 0 there: as fast as the '
            'answers come)', 0.0, 1000.0)
        self._lockstep = declare_bool(
            self, 'lockstep', False,
            'advance one step only once the valve controller has answered the state of the step '
            '(an /worm/actuator stamped with its sim time): deterministic, worm_bringup --lockstep')
        self._lockstep_entities = self._lockstep
        if self._real_time_factor < 0.01 and not (self._lockstep and self._real_time_factor == 0):
            raise ParameterError(f'real_time_factor: {self._real_time_factor:g} is below 0.01; '
                                 '0 (as fast as the answers come) needs lockstep:=true')
        self._actuator_timeout_s = declare_float(
            self, 'actuator_timeout_s', 0.5,
            's (steady clock): no /worm/actuator for longer stops the pump and vents', 0.01, 60.0,
            old_name='actuator_timeout')
        publish_clock = declare_bool(self, 'publish_clock', False,
                                     'publish /clock from the twin (sim time)')
        marker_period_s = declare_float(self, 'marker_period_s', 0.04,
                                        's of sim time between /worm/markers and /tf', 1e-3, 10.0)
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
        self._cutoff_pa = 0.0
        self._actuator_stamp_s: float | None = None  # steady clock of the last valid command
        self._stall = StallGuard()  # the watchdog's silence counts from the step after a stall
        self._rtf_meter = RealTimeFactorMeter(window_s=1.0)
        self._answered = False  # lockstep: the state last published has its answer

        self._state_pub = self.create_publisher(
            WormState, topics.STATE, LOCKSTEP_QOS if self._lockstep else STATE_QOS)
        self._clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, 10) if publish_clock else None
        self._robot_view = RobotView(self, marker_period_s,
                                     LOCKSTEP_QOS if self._lockstep else STATE_QOS)
        self.create_subscription(ActuatorCommand, topics.ACTUATOR, self._on_actuator,
                                 LOCKSTEP_CONTROL_QOS if self._lockstep else CONTROL_QOS)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if not self._lockstep:
            self.create_timer(self._step_s / self._real_time_factor, self._tick, clock=steady)
        elif self._real_time_factor > 0:  # paced: a step at most every step / factor
            self.create_timer(self._step_s / self._real_time_factor, self._lockstep_tick,
                              clock=steady)
        self.get_logger().info(f'scene {scene_name}, tier {tier}, step {self._step_s:g} s, '
                               f'real-time factor {self._real_time_factor:g}, actuator_timeout '
                               f'{self._actuator_timeout_s:g} s'
                               f'{", lockstep" if self._lockstep else ""}')
        if self._lockstep:
            self._publish(timed_out=False)  # the first state, which waits for its answer

    def _on_actuator(self, msg: ActuatorCommand) -> None:
        try:
            cutoff_pa = check_target(msg.pump_cutoff_pressure)
        except ValueError:
            cutoff_pa = -1.0
        if not 0.0 <= msg.pump_duty <= 1.0 or msg.valve not in VALVES or cutoff_pa < 0.0:
            self.get_logger().error(
                f'actuator: refused pump_duty={msg.pump_duty} valve={msg.valve} '
                f'pump_cutoff_pressure={msg.pump_cutoff_pressure} (duty must be in [0, 1], '
                'valve 0 or 1, cut-off a finite pressure >= 0 Pa)', throttle_duration_sec=1.0)
            return
        self._duty, self._valve, self._cutoff_pa = float(msg.pump_duty), int(msg.valve), cutoff_pa
        self._actuator_stamp_s = time.monotonic()
        if not self._lockstep:
            return
        stamp_ns = Time.from_msg(msg.header.stamp).nanoseconds
        if stamp_ns == self._sample_ns():
            self._answered = True
            if self._real_time_factor == 0:
                self._tick()
        elif not self._answered:
            # Obeyed (a vent or a fault's stop) but no answer: if the loop stalls, this says
            # that the controller spoke, and of which state.
            self.get_logger().info(
                f'lockstep: an {self.resolve_topic_name(topics.ACTUATOR)} of t={stamp_ns * 1e-9:.3f} s'
                f' while the state of t={self._twin.state.time_s:.3f} s waits for its answer',
                throttle_duration_sec=1.0)

    def _sample_ns(self) -> int:
        """Sim time (ns) of the current state: the stamp of what it publishes, and of the
        controller's answer to it."""
        return round(self._twin.state.time_s * 1e9)

    def _lockstep_tick(self) -> None:
        if self._answered:
            self._tick()

    def _actuator_timed_out(self, now_s: float) -> bool:
        """Whether the watchdog holds the pump off: no valid command yet, or none lately."""
        if self._actuator_stamp_s is None:
            return True
        silent_s = now_s - max(self._actuator_stamp_s, self._stall.resumed_s)
        if silent_s <= self._actuator_timeout_s:
            return False
        self.get_logger().warning(
            f'no {self.resolve_topic_name(topics.ACTUATOR)} for {silent_s:.2f} s '
            f'(actuator_timeout {self._actuator_timeout_s:g} s): pump stopped, valve venting',
            throttle_duration_sec=WARN_THROTTLE_S)
        return True

    def _check_real_time_factor(self, now_s: float, sim_s: float) -> None:
        achieved = self._rtf_meter.sample(now_s, sim_s)
        if achieved is not None and achieved < RTF_WARN_FRACTION * self._real_time_factor:
            self.get_logger().warning(
                f'real-time factor {achieved:.2f} reached over the last '
                f'{self._rtf_meter.window_s:g} s, {self._real_time_factor:g} requested',
                throttle_duration_sec=WARN_THROTTLE_S)

    def _tick(self) -> None:
        """Advance one step under the latest command and publish the state."""
        self._answered = False
        now_s = time.monotonic()
        self._stall.tick(now_s)
        timed_out = self._actuator_timed_out(now_s)
        if self._twin.state.stable:
            duty, valve = (0.0, ActuatorCommand.VALVE_VENT) if timed_out else (self._duty,
                                                                              self._valve)
            self._twin.step(self._step_s, duty, valve, self._cutoff_pa)
            if not self._lockstep:  # a lockstep twin waits as long as the loop makes it
                self._check_real_time_factor(now_s, self._twin.state.time_s)
        self._publish(timed_out)

    def _publish(self, timed_out: bool) -> None:
        """Publish the twin's state (and ``/clock``), stamped with sim time when this twin is
        the clock or runs in lockstep."""
        state = self._twin.state
        if self._clock_pub is not None or self._lockstep:
            stamp = Time(nanoseconds=self._sample_ns()).to_msg()
        else:
            stamp = self.get_clock().now().to_msg()
        if self._clock_pub is not None:
            self._clock_pub.publish(ClockMsg(clock=stamp))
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
            pump_cut_at_target=self._twin.cutoff.reached,
            pump_cut_pressure=self._twin.cutoff.reached_at_pa, actuator_timeout=timed_out,
            warnings=list(state.warnings))
        msg.header.stamp = stamp
        msg.header.frame_id = 'world'
        self._state_pub.publish(msg)
        self._robot_view.publish(msg, state.time_s)


def main(args=None) -> NoReturn:
    run_node(WormSimNode, args)


if __name__ == '__main__':
    main()
