"""worm_gait_manager: runs N four-phase crawl cycles as the ``/worm/crawl`` action.

The phase logic is ``worm_sim.gait.GaitSequencer`` (pure, shared with the offline CLI); this
node feeds it the pressure from ``/worm/pump_status`` and the elongation and front position
from ``/worm/state``, on ROS time (so it runs under sim time), and turns its decisions into
``/worm/valve_command``. It publishes ``/worm/gait`` (GaitStatus) at every phase change and
every ``command_period_s``, and one ``/worm/cycle`` (CycleReport) per completed cycle. Valve
commands are renewed on the steady clock every ``command_period_s`` so the valve controller's
watchdog sees a live commander.

The crawl is tied to the safety state. A goal ends at once (aborted, with a message naming the
cause) on any ``PumpStatus`` fault, on ``/worm/state`` or ``/worm/pump_status`` older than
``feedback_timeout_s`` or a ROS clock that stopped advancing for as long (all on the steady clock),
on a twin that reports itself unstable, on a phase that outlasts its timeout on either clock,
and, with ``abort_on_shadow_error``, on a ``/worm/shadow/deviation`` at ERROR (the shadow twin
beside real hardware sees the measured pressure far from its model: a leak, a blocked vent, a
failing pump). A shadow that stops publishing does not stop the crawl: it is a monitor, and the
valve controller and the board keep their own limits.
Nothing is commanded between goals, so after an e-stop and ``/worm/reset`` the pump stays off
until a new goal is accepted. Goals above ``GOAL_PRESSURE_MARGIN`` of the controller's
``max_pressure_pa`` (read from ``/worm/pump_status``) are rejected.

An INFLATE carries the goal's target pressure, at which the controller and the plant stop the
pump themselves; INFLATING ends when the pressure reaches it or the status says it was reached.
With ``sensorless_settle_time_s`` (real hardware, which measures only its pressure) ELONGATED
and CONTRACTED last that long instead of waiting for the twin's elongation to settle. With
``lockstep`` the gait is driven by ``/worm/state``: each state is answered once with the valve
command stamped with its sim time, and nothing is published on the steady clock.
"""
from __future__ import annotations

import dataclasses
import time
from typing import NoReturn

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from rclpy.time import Time
from worm_msgs.action import Crawl
from worm_msgs.msg import (CycleReport, GaitStatus, PumpStatus, ShadowDeviation, ValveCommand,
                           WormState)

from worm_sim.gait import PARAMS as GAIT_PARAMS
from worm_sim.gait import GaitConfig, GaitSequencer, Phase
from worm_sim.vocabulary import Action
from worm_ros import topics
from worm_ros.params import ParameterError, declare_bool, declare_float
from worm_ros.qos import (CONTROL_QOS, LOCKSTEP_CONTROL_QOS, LOCKSTEP_QOS, REPORT_QOS,
                          STATE_QOS, LockstepEntities)
from worm_ros.runtime import run_node
from worm_ros.safety import (DEFAULT_MAX_GOAL_PRESSURE_PA, GOAL_PRESSURE_MARGIN, Fault,
                             fault_names)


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
    """One accepted goal in progress; times ``*_s`` are monotonic (steady) seconds."""

    def __init__(self, goal_handle, config: GaitConfig,
                 sensorless_settle_s: float | None) -> None:
        self.goal_handle = goal_handle
        self.sequencer = GaitSequencer(config, cycles=goal_handle.request.cycles,
                                       sensorless_settle_s=sensorless_settle_s)
        self.done = Future()
        self.result = Crawl.Result()
        self.last_feedback: tuple[int, int] | None = None
        self.started = False
        self.accepted_s = time.monotonic()
        self.phase = Phase.IDLE
        self.phase_entered_s = self.accepted_s
        self.answered_ns: int | None = None  # lockstep: sim time of the state last answered


class GaitManagerNode(LockstepEntities, Node):
    """Action server that sequences the inflate / hold / deflate / rest phases."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('worm_gait_manager', **node_kwargs)
        self._config = declare_gait_config(self)
        self._max_goal_pressure_pa = declare_float(
            self, 'max_goal_pressure_pa', DEFAULT_MAX_GOAL_PRESSURE_PA,
            'Pa gauge: goals asking for more are rejected',
            100.0, 150000.0, old_name='max_goal_pressure')
        command_period_s = declare_float(
            self, 'command_period_s', 0.1,
            's (steady clock) between renewals of the valve command', 0.005, 10.0,
            old_name='command_period')
        self._feedback_timeout_s = declare_float(
            self, 'feedback_timeout_s', 1.0,
            's (steady clock): /worm/state, /worm/pump_status or the ROS clock standing still '
            'for longer aborts the crawl', 0.05, 60.0, old_name='feedback_timeout')
        self._start_timeout_s = declare_float(
            self, 'start_timeout_s', 10.0,
            's (steady clock) a goal waits for a fault-free /worm/pump_status before aborting',
            0.1, 600.0, old_name='start_timeout')
        self._wall_timeout_scale = declare_float(
            self, 'wall_timeout_scale', 1.0,
            '1: phase timeouts on the steady clock are this many times the sim-time ones (set '
            'it to 1/real_time_factor when the twin runs slower than real time)', 1.0, 1000.0)
        self._sensorless_settle_s = declare_float(
            self, 'sensorless_settle_time_s', 0.0,
            's: for a robot that measures only its pressure (real hardware), ELONGATED and '
            'CONTRACTED each last this long and /worm/state\'s elongation (a model\'s) drives '
            'no transition; 0: settle on that elongation', 0.0, 60.0) or None
        for phase in ('elongated', 'contracted'):
            limit_s = getattr(self._config, f'{phase}_timeout_s')
            if self._sensorless_settle_s is not None and self._sensorless_settle_s >= limit_s:
                raise ParameterError(
                    f'sensorless_settle_time_s: {self._sensorless_settle_s:g} s is not below '
                    f'{phase}_timeout_s ({limit_s:g} s): every {phase.upper()} phase would time out')
        self._lockstep = declare_bool(
            self, 'lockstep', False,
            'drive the gait from /worm/state: answer each state once, with the valve command '
            'stamped with its sim time, and publish nothing on the steady clock '
            '(worm_bringup --lockstep)')
        self._lockstep_entities = self._lockstep
        abort_on_shadow_error = declare_bool(
            self, 'abort_on_shadow_error', False,
            'abort the crawl while /worm/shadow/deviation reports ERROR (worm_shadow, beside '
            'real hardware)')
        self._run: _Run | None = None
        self._shadow: ShadowDeviation | None = None
        self._state: WormState | None = None
        self._state_s: float | None = None
        self._status: PumpStatus | None = None
        self._status_s: float | None = None
        self._clock_ns: int | None = None
        self._clock_moved_s = time.monotonic()
        self._action = Action.DEFLATE

        stream_qos = LOCKSTEP_QOS if self._lockstep else STATE_QOS
        self._valve_pub = self.create_publisher(ValveCommand, topics.VALVE_COMMAND, stream_qos)
        self._gait_pub = self.create_publisher(GaitStatus, topics.GAIT, stream_qos)
        self._cycle_pub = self.create_publisher(CycleReport, topics.CYCLE, REPORT_QOS)
        self.create_subscription(WormState, topics.STATE, self._on_state,
                                 LOCKSTEP_CONTROL_QOS if self._lockstep else CONTROL_QOS)
        self.create_subscription(PumpStatus, topics.PUMP_STATUS, self._on_pump_status,
                                 CONTROL_QOS)
        if abort_on_shadow_error:
            self.create_subscription(ShadowDeviation, topics.SHADOW_DEVIATION,
                                     self._on_shadow, STATE_QOS)
        self.create_timer(command_period_s, self._tick,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._action_server = ActionServer(
            self, Crawl, topics.CRAWL, execute_callback=self._execute,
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
        self._check_against_controller(pressure)
        return dataclasses.replace(self._config, target_pressure_pa=pressure)

    def _check_against_controller(self, pressure_pa: float) -> None:
        """ValueError if the controller's limit (when known) would trip at ``pressure_pa``."""
        limit = self._status.max_pressure if self._status is not None else 0.0
        if limit > 0.0 and pressure_pa > GOAL_PRESSURE_MARGIN * limit:
            raise ValueError(
                f'pressure {pressure_pa:g} Pa is above {GOAL_PRESSURE_MARGIN:.0%} of the valve '
                f'controller\'s max_pressure_pa {limit:g}: the overshoot would trip it')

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
        try:
            config = self._goal_config(goal_handle.request)
        except ValueError as error:  # the controller's limit became known after acceptance
            goal_handle.abort()
            return Crawl.Result(success=False, message=f'goal refused: {error}')
        run = _Run(goal_handle, config, self._sensorless_settle_s)
        if self._run is not None:
            goal_handle.abort()
            return Crawl.Result(success=False, message='a crawl is already running')
        self._run = run
        self.get_logger().info(f'crawl: {goal_handle.request.cycles} cycle(s) at '
                               f'{config.target_pressure_pa:g} Pa')
        if self._lockstep and self._state is not None:
            self._answer_state(run, self._state)  # the twin waits on it
        await run.done
        return run.result

    # Feedback from the plant -----------------------------------------------------------------
    def _on_state(self, msg: WormState) -> None:
        self._state, self._state_s = msg, time.monotonic()
        if self._lockstep and self._run is not None:
            self._answer_state(self._run, msg)

    def _answer_state(self, run: _Run, state: WormState) -> None:
        """Lockstep: advance the gait once on ``state``, at its sim time, and answer it with
        the valve command stamped with that time (the controller waits for it)."""
        if self._stopped_by_safety(run):
            return
        stamp = Time.from_msg(state.header.stamp)
        if stamp.nanoseconds == run.answered_ns:
            return
        run.answered_ns = stamp.nanoseconds
        t_s = stamp.nanoseconds * 1e-9
        if not run.started:
            run.sequencer.start(t_s, state.front_position, state.rear_position)
            run.started = True
            self._clock_moved_s = max(self._clock_moved_s, time.monotonic())
        self._advance(run, t_s, state.pressure, state, state.pump_cut_at_target,
                      stamp.to_msg())
        # The next state and the controller's answer are due from now: their silence counts
        # from here, not from a state that waited for this goal.
        self._state_s = self._status_s = time.monotonic()

    def _on_shadow(self, msg: ShadowDeviation) -> None:
        self._shadow = msg
        if self._run is not None and msg.level == ShadowDeviation.ERROR:
            self._stopped_by_safety(self._run)

    def _on_pump_status(self, msg: PumpStatus) -> None:
        self._status, self._status_s = msg, time.monotonic()
        run, state = self._run, self._state
        if run is None or self._stopped_by_safety(run) or self._lockstep:
            return
        if state is None:
            return
        now_ns = self.get_clock().now().nanoseconds
        if not run.started:
            try:
                self._check_against_controller(run.sequencer.config.target_pressure_pa)
            except ValueError as error:
                self._finish(run, 'abort', str(error))
                return
            if not now_ns:
                return  # no /clock yet (discovery under way): wait, up to start_timeout_s
            if msg.fault or not msg.active:
                return  # a link still coming up, a controller not yet active: wait, as above
            run.sequencer.start(now_ns * 1e-9, state.front_position, state.rear_position)
            run.started = True
            # The stopped-clock check counts from the start, not from before this goal.
            self._clock_moved_s = max(self._clock_moved_s, time.monotonic())
        self._advance(run, now_ns * 1e-9, msg.pressure, state, msg.target_reached)

    def _advance(self, run: _Run, t_s: float, pressure_pa: float, state: WormState,
                 target_reached: bool, answer_stamp=None) -> None:
        """Run the sequencer on one sample of feedback and act on its step: command, result,
        cycle report, feedback; end the goal on a fault or when done."""
        # The twin's cut pressure is the plant's peak only where the twin is the plant; beside
        # a board it is a shadow's prediction, and the board's readings are the measurement.
        twin_is_plant = self._status is None or self._status.backend == 'sim'
        step = run.sequencer.update(t_s, pressure_pa, state.elongation, state.front_position,
                                    state.rear_position, target_reached,
                                    state.pump_cut_pressure if twin_is_plant else 0.0)
        if answer_stamp is None or not (step.done or step.fault):
            # The state that ends the crawl goes unanswered: the lockstep loop rests on it, so
            # a run ends on the same step however late bringup stops the nodes.
            self._command(step.action, answer_stamp)
        run.result.cycles_completed = step.cycle
        run.result.distance = step.distance_m
        if step.cycle_record is not None:
            self._publish_cycle(step.cycle_record)
        if step.phase != run.phase:
            run.phase, run.phase_entered_s = step.phase, time.monotonic()
        if (step.cycle, int(step.phase)) != run.last_feedback:
            run.last_feedback = (step.cycle, int(step.phase))
            self._publish_gait(run)
            run.goal_handle.publish_feedback(Crawl.Feedback(
                cycle=step.cycle, phase=int(step.phase), distance=step.distance_m))
        if step.fault:
            self._finish(run, 'abort', step.fault)
        elif step.done:
            self._finish(run, 'succeed', '')

    def _stopped_by_safety(self, run: _Run) -> bool:
        """End ``run`` if the client cancelled it or the safety state says stop; True if so.
        Checked on every pump status and on the steady-clock tick, so it holds when no
        feedback comes at all."""
        if run.goal_handle.is_cancel_requested:
            self._finish(run, 'canceled', 'cancelled by the client')
            return True
        cause = self._safety_cause(run)
        if cause is not None:
            self._finish(run, 'abort', cause)
            return True
        return False

    def _safety_cause(self, run: _Run) -> str | None:
        """Why ``run`` must stop now, or None."""
        now_s = time.monotonic()
        status, state, shadow = self._status, self._state, self._shadow
        if shadow is not None and shadow.level == ShadowDeviation.ERROR:
            return (f'shadow twin ERROR: measured {shadow.measured_pressure:.0f} Pa against '
                    f'{shadow.predicted_pressure:.0f} Pa predicted, RMS deviation '
                    f'{shadow.rms_deviation:.0f} Pa over {shadow.window:g} s')
        if not run.started:
            # Before the first command, a link still coming up is waited for; any other fault
            # (an e-stop, a board fault) ends the goal at once.
            if status is not None and status.fault & ~Fault.LINK:
                return self._fault_cause(status)
            if now_s - run.accepted_s > self._start_timeout_s:
                topic = self.resolve_topic_name(topics.PUMP_STATUS)
                why = f'no {topic} (is the valve controller running?)' if status is None else \
                    self._fault_cause(status) if status.fault else \
                    'the valve controller is not active (lifecycle state inactive)'
                return f'not started within {self._start_timeout_s:g} s: {why}'
            return None
        if status is None:  # lockstep: the controller has not answered the first state yet
            # The first answer closes a loop of three just-started processes, as the start
            # does elsewhere: it gets the start's time, not the feedback timeout (a loaded
            # machine took over 1 s).
            if now_s - run.accepted_s > self._start_timeout_s:
                return (f'no {self.resolve_topic_name(topics.PUMP_STATUS)} for '
                        f'{now_s - run.accepted_s:.1f} s (more than start_timeout_s '
                        f'{self._start_timeout_s:g} s): the valve controller is lost')
            return None
        if status.fault:
            return self._fault_cause(status)
        if not status.active:
            return 'the valve controller was deactivated'
        if state is not None and not state.stable:
            return f'twin unstable: {state.unstable_reason}'
        timeout_s = self._feedback_timeout_s
        for topic, stamp_s, source in ((topics.PUMP_STATUS, self._status_s, 'valve controller'),
                                       (topics.STATE, self._state_s, 'twin')):
            if now_s - stamp_s > timeout_s:
                return (f'no {self.resolve_topic_name(topic)} for {now_s - stamp_s:.1f} s '
                        f'(more than feedback_timeout_s {timeout_s:g} s): the {source} is lost'
                        f'{self._lockstep_position(run, status)}')
        if now_s - self._clock_moved_s > timeout_s:
            return (f'the ROS clock has not advanced for {now_s - self._clock_moved_s:.1f} s '
                    f'(more than feedback_timeout_s {timeout_s:g} s): is /clock stopped?')
        phase_limit_s = run.sequencer.config.timeout(run.phase) * self._wall_timeout_scale \
            if run.phase != Phase.IDLE else float('inf')
        if now_s - run.phase_entered_s > phase_limit_s:
            return (f'timeout in phase {run.phase.name} after {phase_limit_s:g} s on the steady '
                    'clock')
        return None

    def _lockstep_position(self, run: _Run, status: PumpStatus) -> str:
        """Where a stalled lockstep loop stands: the state this node answered last and the
        state the controller answered last (its status carries that state's sim time), so a
        stall names the hop that did not happen."""
        if not self._lockstep or run.answered_ns is None:
            return ''
        controller_s = Time.from_msg(status.header.stamp).nanoseconds * 1e-9
        return (f' (lockstep: the gait answered the state of t={run.answered_ns * 1e-9:.3f} s, '
                f'the controller the state of t={controller_s:.3f} s)')

    @staticmethod
    def _fault_cause(status: PumpStatus) -> str:
        text = f': {status.fault_text}' if status.fault_text else ''
        return f'pump fault {fault_names(status.fault)}{text}'

    def _finish(self, run: _Run, outcome: str, message: str) -> None:
        self._command(Action.DEFLATE)
        run.result.success = outcome == 'succeed'
        run.result.message = message
        getattr(run.goal_handle, outcome)()
        if message:
            self.get_logger().warning(f'crawl ended: {message}')
        self._run = None
        self._publish_gait(None)
        run.done.set_result(True)

    # Outputs ---------------------------------------------------------------------------------
    def _command(self, action: Action, answer_stamp=None) -> None:
        """Command ``action``: a lockstep answer always (stamped with the sim time of the
        state it answers), otherwise only a change (the tick renews it)."""
        changed = action != self._action
        self._action = action
        if changed or answer_stamp is not None:
            self._send(action, answer_stamp)

    def _tick(self) -> None:
        """Steady-clock tick: watch the clock and the safety state, renew the command."""
        now_ns = self.get_clock().now().nanoseconds
        if now_ns != self._clock_ns:
            self._clock_ns, self._clock_moved_s = now_ns, time.monotonic()
        run = self._run
        if run is not None and not self._stopped_by_safety(run):
            if run.started and not self._lockstep:
                self._send(self._action)
        if not self._lockstep:  # in lockstep the gait status changes only with a state
            self._publish_gait(self._run)

    def _send(self, action: Action, stamp=None) -> None:
        """Publish ``action``; an INFLATE carries the goal's target pressure, at which the valve
        controller (and the plant, where it can) stops the pump."""
        run = self._run
        target_pa = run.sequencer.config.target_pressure_pa \
            if action == Action.INFLATE and run is not None else 0.0
        msg = ValveCommand(action=int(action), target_pressure=target_pa)
        msg.header.stamp = stamp or self.get_clock().now().to_msg()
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
        """Deflate, and end a running goal so that its client gets a result. The DEFLATE goes
        out only as a change: after a finished crawl the last command already deflates, and a
        message sent as the node goes away may or may not reach a recorder, which made two
        lockstep runs' bags differ by one valve command."""
        if self._run is not None:
            self._finish(self._run, 'abort', 'the gait manager is shutting down')
        self._command(Action.DEFLATE)
        self._action_server.destroy()
        super().destroy_node()


def main(args=None) -> NoReturn:
    run_node(GaitManagerNode, args)


if __name__ == '__main__':
    main()
