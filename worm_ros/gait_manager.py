"""worm_gait_manager: runs N four-phase crawl cycles as the ``/worm/crawl`` action.

The phase logic is ``worm_sim.gait.GaitSequencer`` (pure, shared with the offline CLI); this
node feeds it the pressure from ``/worm/pump_status`` and the elongation and front position
from ``/worm/state``, on ROS time (so it runs under sim time), and turns its decisions into
``/worm/valve_command``. It publishes ``/worm/gait`` (GaitStatus) at every phase change and
every ``command_period``, and one ``/worm/cycle`` (CycleReport) per completed cycle. Valve
commands are renewed on the steady clock every ``command_period`` so the valve controller's
watchdog sees a live commander.
"""
from __future__ import annotations

import dataclasses
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from worm_msgs.action import Crawl
from worm_msgs.msg import CycleReport, GaitStatus, PumpStatus, ValveCommand, WormState

from worm_sim.gait import PARAMS as GAIT_PARAMS
from worm_sim.gait import GaitConfig, GaitSequencer, Phase, ValveAction
from worm_ros.params import ParameterError, declare_float
from worm_ros.qos import CONTROL_QOS, REPORT_QOS, STATE_QOS
from worm_ros.runtime import run_node


# The valve controller owns the pump duty; the offline runner's inflate_duty is not a gait
# manager parameter.
NOT_NODE_PARAMETERS = {'inflate_duty'}


def declare_gait_config(node: Node) -> GaitConfig:
    """Declare one float parameter per ``GaitConfig`` field, with the unit and range of
    ``worm_sim.gait.PARAMS``; a bad combination is refused with the field's name."""
    values = {}
    for field in dataclasses.fields(GaitConfig):
        if field.name in NOT_NODE_PARAMETERS:
            continue
        param = GAIT_PARAMS.by_name[field.name]
        low = 0.0 if param.lo is None else param.lo
        high = 1e9 if param.hi is None else param.hi
        values[field.name] = declare_float(node, field.name, param.default,
                                           f'{param.unit}: {param.doc}', low, high)
    try:
        return GaitConfig(**values)
    except ValueError as error:
        raise ParameterError(str(error)) from None


class _Run:
    """One accepted goal in progress."""

    def __init__(self, goal_handle, config: GaitConfig) -> None:
        self.goal_handle = goal_handle
        self.sequencer = GaitSequencer(config, cycles=goal_handle.request.cycles)
        self.done = Future()
        self.result = Crawl.Result()
        self.last_feedback: tuple[int, int] | None = None
        self.started = False


class GaitManagerNode(Node):
    """Action server that sequences the inflate / hold / deflate / rest phases."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('worm_gait_manager', **node_kwargs)
        self._config = declare_gait_config(self)
        self._max_goal_pressure_pa = declare_float(
            self, 'max_goal_pressure', 12000.0, 'Pa gauge: goals asking for more are rejected',
            100.0, 150000.0)
        command_period_s = declare_float(
            self, 'command_period', 0.1, 's (steady clock) between renewals of the valve command',
            0.005, 10.0)
        self._run: _Run | None = None
        self._state: WormState | None = None
        self._action = ValveAction.DEFLATE

        self._valve_pub = self.create_publisher(ValveCommand, '/worm/valve_command', STATE_QOS)
        self._gait_pub = self.create_publisher(GaitStatus, '/worm/gait', STATE_QOS)
        self._cycle_pub = self.create_publisher(CycleReport, '/worm/cycle', REPORT_QOS)
        self.create_subscription(WormState, '/worm/state', self._on_state, CONTROL_QOS)
        self.create_subscription(PumpStatus, '/worm/pump_status', self._on_pump_status,
                                 CONTROL_QOS)
        self.create_timer(command_period_s, self._renew_command,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._action_server = ActionServer(
            self, Crawl, '/worm/crawl', execute_callback=self._execute,
            goal_callback=self._on_goal, cancel_callback=lambda _: CancelResponse.ACCEPT)

    # Action server ---------------------------------------------------------------------------
    def _goal_config(self, goal: Crawl.Goal) -> GaitConfig:
        """The gait settings for ``goal``; ValueError says what is wrong with the goal."""
        if goal.cycles < 1:
            raise ValueError('cycles must be at least 1')
        pressure = goal.pressure or self._config.target_pressure_pa
        if not 0.0 < pressure <= self._max_goal_pressure_pa:
            raise ValueError(f'pressure {pressure:g} Pa outside (0, '
                             f'{self._max_goal_pressure_pa:g}] Pa')
        return dataclasses.replace(self._config, target_pressure_pa=pressure)

    def _on_goal(self, goal: Crawl.Goal) -> GoalResponse:
        try:
            self._goal_config(goal)
            if self._run is not None:
                raise ValueError('a crawl is already running')
        except ValueError as error:
            self.get_logger().error(f'crawl goal rejected: {error}')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    async def _execute(self, goal_handle) -> Crawl.Result:
        """Runs as a coroutine on the executor; the feedback callbacks drive the goal."""
        config = self._goal_config(goal_handle.request)
        run = _Run(goal_handle, config)
        if self._run is not None:
            goal_handle.abort()
            return Crawl.Result(success=False, message='a crawl is already running')
        self._run = run
        self.get_logger().info(f'crawl: {goal_handle.request.cycles} cycle(s) at '
                               f'{config.target_pressure_pa:g} Pa')
        await run.done
        return run.result

    # Feedback from the plant -----------------------------------------------------------------
    def _on_state(self, msg: WormState) -> None:
        self._state = msg

    def _on_pump_status(self, msg: PumpStatus) -> None:
        state = self._state
        run = self._run
        if run is None or state is None:
            return
        now_s = self.get_clock().now().nanoseconds * 1e-9
        if not run.started:
            run.sequencer.start(now_s, state.front_position, state.rear_position)
            run.started = True
        if run.goal_handle.is_cancel_requested:
            self._finish(run, 'canceled', 'cancelled by the client')
            return
        step = run.sequencer.update(now_s, msg.pressure, state.elongation, state.front_position,
                                    state.rear_position)
        self._command(step.action)
        run.result.cycles_completed = step.cycle
        run.result.distance = step.distance_m
        if step.cycle_record is not None:
            self._publish_cycle(step.cycle_record)
        if (step.cycle, int(step.phase)) != run.last_feedback:
            run.last_feedback = (step.cycle, int(step.phase))
            self._publish_gait(run)
            run.goal_handle.publish_feedback(Crawl.Feedback(
                cycle=step.cycle, phase=int(step.phase), distance=step.distance_m))
        if step.fault:
            self._finish(run, 'abort', step.fault)
        elif step.done:
            self._finish(run, 'succeed', '')

    def _finish(self, run: _Run, outcome: str, message: str) -> None:
        self._command(ValveAction.DEFLATE)
        run.result.success = outcome == 'succeed'
        run.result.message = message
        getattr(run.goal_handle, outcome)()
        if message:
            self.get_logger().warning(f'crawl ended: {message}')
        self._run = None
        self._publish_gait(None)
        run.done.set_result(True)

    # Outputs ---------------------------------------------------------------------------------
    def _command(self, action: ValveAction) -> None:
        changed = action != self._action
        self._action = action
        if changed:
            self._send(action)

    def _renew_command(self) -> None:
        if self._run is not None:
            self._send(self._action)
        self._publish_gait(self._run)

    def _send(self, action: ValveAction) -> None:
        msg = ValveCommand(action=int(action))
        msg.header.stamp = self.get_clock().now().to_msg()
        self._valve_pub.publish(msg)

    def _publish_gait(self, run: _Run | None) -> None:
        msg = GaitStatus(phase=int(run.sequencer.phase if run is not None else Phase.IDLE))
        if run is not None:
            msg.cycle = run.result.cycles_completed
            msg.cycles_goal = run.goal_handle.request.cycles
            msg.distance = run.result.distance
            msg.target_pressure = run.sequencer.config.target_pressure_pa
        msg.header.stamp = self.get_clock().now().to_msg()
        self._gait_pub.publish(msg)

    def _publish_cycle(self, record) -> None:
        msg = CycleReport(cycle=record.cycle, elongation=record.elongation_m,
                          displacement=record.displacement_m,
                          backslip_extension=record.backslip_extension_m,
                          backslip_contraction=record.backslip_contraction_m,
                          peak_pressure=record.peak_pressure_pa, duration=record.duration_s)
        msg.header.stamp = self.get_clock().now().to_msg()
        self._cycle_pub.publish(msg)

    def destroy_node(self) -> None:
        self._send(ValveAction.DEFLATE)
        self._action_server.destroy()
        super().destroy_node()


def main(args=None) -> int:
    return run_node(GaitManagerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
