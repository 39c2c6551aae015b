"""worm_valve_controller: the only node that commands the pump and the valve.

Subscribes ``/worm/valve_command`` (worm_msgs/ValveCommand); publishes ``/worm/actuator``
(worm_msgs/ActuatorCommand, what it commanded), ``/worm/pump_status`` (worm_msgs/PumpStatus)
and, when the backend has link statistics, ``/diagnostics``. Services ``/worm/estop`` and
``/worm/reset`` (std_srvs/Trigger). The safety policy is ``worm_ros.safety``; the watchdog runs
on the steady clock, so it still fires when sim time or the commanding node stops.

An INFLATE's ``target_pressure`` is obeyed at the controller's own readings: from the first
reading at the target the pump is off (HOLD) until a command without it (``worm_sim.cutoff``);
the target is handed on to a plant that can cut at its own rate (the twin, a protocol 2 board).
A fresh reading runs a control step at once, unless the plant cuts its own pump and a step ran
within half a control period: a twin far above real time sends more states than a step per
period needs (1,000 per second at factor 5), and answering each one published a status and an
actuator command per state.
``/worm/pump_status`` is stamped with the time of the reading's sample where the backend knows
it (a board's uptime on the host's clock, ``pump_link.session.BoardClock``), else with the
control step's, as ``/worm/actuator`` always is.
With ``lockstep`` the controller answers each twin state once, when it has the commander's
command stamped with that state's sim time (see README, lockstep).

Names are relative (``worm_ros.topics``): ``/worm/...`` at the root namespace.
Only the node named by ``commander`` may write ``/worm/valve_command``: rclpy's message info
carries no publisher identity, so the ROS graph is watched instead, and any other writer on the
topic makes the controller refuse every command and vent (FAULT_COMMANDER) while it is there.
Every exit (SIGINT, SIGTERM, an exception, ``destroy_node``) ends with pump off and vent, sent
to the plant and published on ``/worm/actuator`` before the node goes away.

It is a lifecycle node (as a ros2_control hardware interface separates "communication
started" from "power circuits active"):

- configure: open the backend (the serial link, with its handshake within
  ``configure_timeout_s``, or the twin's state), create the topics, services and timers;
- activate: arm the board; valve commands are obeyed from now on (``PumpStatus.active``);
- deactivate: drop the command in force, vent, disarm the board; commands are ignored;
- cleanup, shutdown, error: vent and close the backend.

With ``autostart`` (the default) it configures and activates itself at start, so it runs alone
(``ros2 run``); ``worm_bringup`` starts it with ``autostart:=false`` and drives the transitions
(``ros2 lifecycle set /worm_valve_controller activate`` does the same by hand).
"""
from __future__ import annotations

import threading
import time
from typing import NoReturn

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.guard_condition import GuardCondition
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.publisher import Publisher
from rclpy.service import Service
from rclpy.subscription import Subscription
from rclpy.time import Time
from rclpy.timer import Timer
from std_srvs.srv import Trigger
from worm_msgs.msg import ActuatorCommand, PumpStatus, ValveCommand

from worm_sim.cutoff import check_target
from worm_sim.vocabulary import Action, Valve
from worm_ros import topics
from worm_ros.backends import BACKEND_NAMES, backend_class
from worm_ros.backends.base import PumpBackend
from worm_ros.params import (ParameterError, declare_bool, declare_choice, declare_float,
                             declare_string)
from worm_ros.qos import LOCKSTEP_CONTROL_QOS, LOCKSTEP_QOS, STATE_QOS, LockstepEntities
from worm_ros.runtime import TransitionFailed, run_node
from worm_ros.safety import DEFAULT_MAX_PRESSURE_PA, SafetyLimits, SafetySupervisor

VALID_ACTIONS = {int(a) for a in Action}
#: s (steady) between looks at who writes the valve command topic.
WRITER_CHECK_PERIOD_S = 0.1
#: What rmw reports as the node of an endpoint whose node it does not know yet.
UNKNOWN_NODE_NAME = '_NODE_NAME_UNKNOWN_'
#: s: how long the last vent may take to be acknowledged by the plant's subscribers at exit
#: (about one heartbeat period of config/fastdds.xml, 50 ms, on a quiet machine).
EXIT_ACK_TIMEOUT_S = 0.5


class ValveControllerNode(LockstepEntities, LifecycleNode):
    """Turns valve commands into pump duty and valve state, under the safety policy."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('worm_valve_controller', **node_kwargs)
        autostart = declare_bool(self, 'autostart', True,
                                 'configure and activate at start (false: a lifecycle manager '
                                 'such as worm_bringup drives the transitions)')
        self._configure_timeout_s = declare_float(
            self, 'configure_timeout_s', 10.0,
            's: configure fails if the backend\'s link is not up within it', 0.1, 600.0)
        backend_name = declare_choice(self, 'backend', 'sim', 'pump driver', BACKEND_NAMES)
        limits = SafetyLimits(
            max_pressure_pa=declare_float(
                self, 'max_pressure_pa', DEFAULT_MAX_PRESSURE_PA,
                'Pa gauge: above it the pump stops', 100.0, 150000.0, old_name='max_pressure'),
            command_timeout_s=declare_float(
                self, 'command_timeout_s', 1.0,
                's (steady clock): INFLATE/HOLD not renewed within it vents', 0.05, 60.0,
                old_name='command_timeout'),
            inflate_duty=declare_float(
                self, 'inflate_duty', 1.0, '1: pump PWM duty while inflating', 0.0, 1.0),
            vent_on_overpressure=declare_bool(
                self, 'vent_on_overpressure', True,
                'over max_pressure_pa: vent (true) or hold the air (false)'))
        control_period_s = declare_float(
            self, 'control_period_s', 0.01, 's (steady clock) between safety checks', 0.001, 1.0,
            old_name='control_period')
        self._valve_command_topic = self.resolve_topic_name(topics.VALVE_COMMAND)
        self._commander = declare_string(
            self, 'commander', '',
            f'fully qualified name of the only node whose {topics.VALVE_COMMAND} is obeyed; '
            f'empty: {topics.GAIT_MANAGER_NODE} in this node\'s namespace')
        if not self._commander:
            self._commander = f'{self.get_namespace().rstrip("/")}/{topics.GAIT_MANAGER_NODE}'
        if not self._commander.startswith('/'):
            raise ParameterError(f'commander: {self._commander!r} must be a fully qualified '
                                 'node name, such as /worm_gait_manager')
        self._commander_seen = False
        self._limits = limits
        self._control_period_s = control_period_s
        self._lockstep = declare_bool(
            self, 'lockstep', False,
            'answer each twin state once, with the commander\'s command stamped with that '
            'state\'s sim time (worm_bringup --lockstep); other control steps publish only a '
            'fault that changes the pump or valve')
        self._lockstep_entities = self._lockstep
        self._sample_stamp = (None, None)  # (the last reading's sample time, its stamp)
        self._pending: ValveCommand | None = None  # lockstep: the newest command, by its stamp
        self._answered_ns: int | None = None  # lockstep: sim time of the state last answered
        self._stepped_s = -float('inf')  # steady clock of the last control step
        self._published: tuple | None = (0.0, Valve.VENT, 0.0)  # lockstep: last (duty, valve,
        # cut-off) sent; the twin starts vented
        self._supervisor = SafetySupervisor(limits)
        self._lock = threading.Lock()
        self._backend_class = backend_class(backend_name)
        self._backend_class.declare_parameters(self)
        self._backend: PumpBackend | None = None  # from configure to cleanup
        self._active = False
        self._entities: list = []  # what configure created, destroyed by cleanup
        self.get_logger().info(
            f'backend {backend_name}, max_pressure_pa {limits.max_pressure_pa:g}, '
            f'command_timeout_s {limits.command_timeout_s:g}, commander {self._commander}')
        if autostart:
            for name, transition in (('configure', self.trigger_configure),
                                     ('activate', self.trigger_activate)):
                if transition() != TransitionCallbackReturn.SUCCESS:
                    raise TransitionFailed(f'{self.get_name()}: {name} failed (see its log)')

    # Lifecycle ---------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        backend = self._backend_class.from_node(self)
        error = backend.connect(self._configure_timeout_s)
        if error is not None:
            backend.close()
            self.get_logger().error(f'configure failed: {error}')
            return TransitionCallbackReturn.FAILURE
        self._backend = backend
        stream_qos = LOCKSTEP_QOS if self._lockstep else STATE_QOS
        self._actuator_pub = self.create_publisher(ActuatorCommand, topics.ACTUATOR, stream_qos)
        self._status_pub = self.create_publisher(PumpStatus, topics.PUMP_STATUS, stream_qos)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        # A fresh reading runs the control step on the executor: the twin's state is taken
        # there already; a snapshot from the serial link's process wakes it (a guard condition).
        if backend.readings_on_executor:
            backend.on_reading, on_reading_entities = self._on_reading, []
        else:
            guard = self.create_guard_condition(self._on_reading)
            backend.on_reading, on_reading_entities = guard.trigger, [guard]
        self._entities = [
            self._actuator_pub, self._status_pub, self._diagnostics_pub, *on_reading_entities,
            self.create_subscription(ValveCommand, topics.VALVE_COMMAND, self._on_command,
                                     LOCKSTEP_CONTROL_QOS if self._lockstep else STATE_QOS),
            self.create_service(Trigger, topics.ESTOP, self._on_estop),
            self.create_service(Trigger, topics.RESET, self._on_reset),
            self.create_timer(self._control_period_s, self._control_step, clock=steady),
            self.create_timer(1.0, self._publish_diagnostics, clock=steady),
            self.create_timer(WRITER_CHECK_PERIOD_S, self._check_writers, clock=steady)]
        self._control_step()
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._backend.activate()
        self._active = True
        self.get_logger().info('active: obeying valve commands')
        self._control_step()
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self._lock:
            self._active = False
            self._supervisor.release()
        self._control_step()
        self._backend.deactivate()
        self.get_logger().info('inactive: vented; valve commands are ignored')
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def _on_command(self, msg: ValveCommand, info: dict) -> None:
        """A valve command with its message info (``source_timestamp``: the writer's wall
        clock, ns)."""
        if not self._active:
            self.get_logger().warning(
                f'inactive: valve command {msg.action} ignored (activate the node first)',
                throttle_duration_sec=5.0)
            return
        if msg.action not in VALID_ACTIONS:
            self.get_logger().error(
                f'valve_command: unknown action {msg.action}, ignored (expected 0, 1 or 2)',
                throttle_duration_sec=1.0)
            return
        error = self._target_error(msg.target_pressure)
        if error:
            self.get_logger().error(f'valve_command: {error}, ignored', throttle_duration_sec=1.0)
            return
        self._check_writers()  # who is writing, before the command counts
        if self._lockstep:
            self._pending = msg
            self._answer()
            return
        with self._lock:
            self._supervisor.command(Action(msg.action), time.monotonic(),
                                     info.get('source_timestamp'), msg.target_pressure)
        self._control_step()

    def _on_reading(self) -> None:
        if self._lockstep:
            self._answer()
        elif self._backend.plant_cuts_at_target and \
                time.monotonic() - self._stepped_s < 0.5 * self._control_period_s:
            return  # a twin far above real time sends states faster than they need answers
        self._control_step()

    def _answer(self) -> None:
        """Lockstep: once the twin's state and the commander's command for it (stamped with
        its sim time) are both here, take the command, decide on that state and publish the
        answer stamped with the same sim time; the twin then advances one step."""
        command, reading = self._pending, self._backend.reading()
        sample_ns = reading.sample_time_ns
        if command is None or sample_ns is None or sample_ns == self._answered_ns \
                or Time.from_msg(command.header.stamp).nanoseconds != sample_ns:
            return
        with self._lock:
            self._supervisor.command(Action(command.action), time.monotonic(), None,
                                     command.target_pressure)
        self._answered_ns = sample_ns
        self._control_step(Time(nanoseconds=sample_ns).to_msg())
        self._backend.answered()

    def _target_error(self, target_pa: float) -> str:
        """Why a command's target pressure cannot be obeyed, '' if it can."""
        try:
            check_target(target_pa)
        except ValueError as error:
            return str(error)
        if target_pa > self._limits.max_pressure_pa:
            return (f'target_pressure {target_pa:g} Pa is above max_pressure_pa '
                    f'{self._limits.max_pressure_pa:g} Pa')
        return ''

    def _on_estop(self, request: Trigger.Request, response: Trigger.Response):
        with self._lock:
            self._supervisor.estop()
        self._backend.estop()
        self._control_step()
        self.get_logger().warning('e-stop latched: pump off, venting until '
                                  f'{self.resolve_topic_name(topics.RESET)}')
        response.success, response.message = True, 'e-stop latched'
        return response

    def _check_writers(self) -> None:
        """Refuse commands while a node other than the commander writes them; drop the
        command in force when the commander leaves the graph."""
        # A writer whose node the graph cannot name yet (discovery has matched the endpoint but
        # not yet read its participant's node list) is left until it can be named.
        writers = {f'{info.node_namespace.rstrip("/")}/{info.node_name}'
                   for info in self.get_publishers_info_by_topic(self._valve_command_topic)
                   if info.node_name != UNKNOWN_NODE_NAME}
        foreign = tuple(sorted(writers - {self._commander}))
        present = self._commander in writers
        lost = self._commander_seen and not present
        self._commander_seen = present
        if foreign:
            self.get_logger().error(
                f'{self._valve_command_topic} is also written by {", ".join(foreign)}; only '
                f'{self._commander} may command the pump: refusing every command, venting',
                throttle_duration_sec=5.0)
        if lost:
            self.get_logger().warning(f'commander {self._commander} left: venting')
        with self._lock:
            self._supervisor.writers(foreign, lost, time.time_ns())

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        with self._lock:
            cleared = self._supervisor.reset()
        plant = self._backend.reset()
        self._control_step()
        cleared += plant.cleared
        not_cleared = list(plant.not_cleared)
        response.success = not not_cleared
        parts = [f'cleared: {", ".join(cleared)}' if cleared else 'nothing was latched here']
        if not_cleared:
            parts.append(f'not cleared: {"; ".join(not_cleared)}')
        response.message = '; '.join(parts)
        self.get_logger().info(f'{topics.RESET}: {response.message}')
        return response

    def _control_step(self, answer_stamp=None) -> None:
        """Decide and command from the latest reading (on the executor; the lock serialises it
        with ``destroy_node``'s final vent). In lockstep only an answer (``answer_stamp``, the
        sim time of the state it answers) or a fault that changes the pump or valve is
        published: anything else would advance the twin past a state the gait has not seen."""
        with self._lock:
            reading = self._backend.reading()
            self._stepped_s = time.monotonic()
            decision = self._supervisor.decide(self._stepped_s, reading.pressure_pa,
                                               reading.link_ok, reading.fault,
                                               reading.fault_text, reading.target_reached)
            cutoff_pa = decision.target_pa if decision.action == Action.INFLATE else 0.0
            # the command's time is when it goes to the plant: a node preempted in the send (a
            # loaded machine) would otherwise stamp it after the plant had acted on it
            now, now_s = self.get_clock().now(), time.monotonic()
            self._backend.apply(decision.pump_duty, decision.valve, cutoff_pa)
            sent = (decision.pump_duty, decision.valve, cutoff_pa)
            if self._lockstep and answer_stamp is None and (sent == self._published
                                                            or not decision.fault):
                return  # the twin waits for answers; between them only a fault is news
            self._published = sent
            stamp = answer_stamp or now.to_msg()
            command = ActuatorCommand(pump_duty=decision.pump_duty, valve=decision.valve,
                                      pump_cutoff_pressure=cutoff_pa)
            command.header.stamp = stamp
            self._actuator_pub.publish(command)
            status = PumpStatus(
                pressure=reading.pressure_pa, pump_duty=decision.pump_duty,
                valve=decision.valve, action=int(decision.action), backend=self._backend.name,
                link_ok=reading.link_ok, fault=decision.fault, fault_text=decision.fault_text,
                max_pressure=self._limits.max_pressure_pa, active=self._active,
                target_pressure=decision.target_pa, target_reached=decision.target_reached,
                plant_cuts_at_target=self._backend.plant_cuts_at_target)
            # the reading's own time where the plant tells it (a board's sample): the control
            # step's stamp is later by the telemetry's age, tens of ms that jitter under load
            # (one stamp per sample: a reading published again keeps it)
            if answer_stamp is None and reading.sample_s is not None:
                if self._sample_stamp[0] != reading.sample_s:
                    age = Duration(seconds=max(0.0, now_s - reading.sample_s))
                    self._sample_stamp = (reading.sample_s, (now - age).to_msg())
                status.header.stamp = self._sample_stamp[1]
            else:
                status.header.stamp = stamp
            self._status_pub.publish(status)

    def _publish_diagnostics(self) -> None:
        diagnostics = self._backend.diagnostics()
        if diagnostics is None:
            return
        status = DiagnosticStatus(
            level=bytes([diagnostics.level]), name=f'{self.get_fully_qualified_name()}: pump link',
            message=diagnostics.message, hardware_id=self._backend.name,
            values=[KeyValue(key=k, value=v) for k, v in diagnostics.values.items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(array)

    def _close(self) -> None:
        """Leave the pump off and the chamber vented and close the backend: the plant is told
        (the board vents and disarms before its port closes), and the last ``/worm/actuator``
        message, which the twin obeys, is the vent, acknowledged before it goes on. Nothing
        to do if not configured."""
        if self._backend is None:
            return
        self._backend.on_reading = None
        with self._lock:
            self._active = False
            self._backend.safe_stop()
            command = ActuatorCommand(pump_duty=0.0, valve=Valve.VENT)
            # In lockstep it carries the sim time of the last state answered, so the twin
            # obeys it without taking it for the answer to the state it waits on.
            command.header.stamp = self.get_clock().now().to_msg() if not self._lockstep \
                else Time(nanoseconds=self._answered_ns or 0).to_msg()
            self._actuator_pub.publish(command)
        if not self._actuator_pub.wait_for_all_acked(Duration(seconds=EXIT_ACK_TIMEOUT_S)):
            # A reader acknowledges on the writer's heartbeat (config/fastdds.xml) and asks
            # then for a lost sample; a reader too busy to answer in time may miss the vent.
            # The twin's own watchdog is the backstop.
            self.get_logger().warning(f'exit: vent sent on {self._actuator_pub.topic_name}, not yet '
                                   f'acknowledged after {EXIT_ACK_TIMEOUT_S:g} s')
        self._backend.close()
        self._backend = None
        destroy = {Publisher: self.destroy_publisher, Subscription: self.destroy_subscription,
                   Service: self.destroy_service, Timer: self.destroy_timer,
                   GuardCondition: self.destroy_guard_condition}
        for entity in self._entities:
            destroy[type(entity)](entity)
        self._entities = []

    def destroy_node(self) -> None:
        """Vent and close whatever ends the node (``_close``), and end its DDS participant.

        rclpy's ``LifecycleNode.destroy_node`` (Jazzy) leaves the lifecycle state machine,
        which holds the rcl node: the node, and with it the process's Fast DDS participant,
        would run on until the process ends (see ``worm_ros.runtime._spin_node``)."""
        self._close()
        super().destroy_node()
        self._state_machine.destroy_when_not_in_use()


def main(args=None) -> NoReturn:
    run_node(ValveControllerNode, args)


if __name__ == '__main__':
    main()
