"""Topic-level tests of worm_valve_controller with backend:=serial against the firmware on a
pty: the host-built emulator and (arming, watchdog, over-pressure, noise) the .hex in simavr."""
from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger
from worm_msgs.msg import ActuatorCommand, PumpStatus, ValveCommand

from tests.serial.board import ROOT
from tests.serial.noise import NoiseRates, NoisyProxy
from worm_ros.qos import STATE_QOS
from worm_ros.valve_controller import ValveControllerNode

pytestmark = pytest.mark.ros
TIMEOUT_S = 30.0
#: The board's own watchdogs must have vented within this (4x its 500 ms link watchdog).
VENT_DEADLINE_S = 2.0
VENT, CLOSED = ActuatorCommand.VALVE_VENT, ActuatorCommand.VALVE_CLOSED


def serial_params(port, **extra) -> list[Parameter]:
    # The controller's own watchdog is tested on the sim backend; here a single command must
    # stay in force however slowly a loaded machine moves the emulated chamber.
    values = {'backend': 'serial', 'serial_port': str(port), 'command_timeout_s': 30.0,
              'inflate_duty': 0.8, 'max_pressure_pa': 12000.0, 'commander': '/test_probe', **extra}
    return [Parameter(k, value=v) for k, v in values.items()]


class Controller:
    """A serial valve controller in-process; with ``autostart=False`` it waits, unconfigured,
    for ``transition``."""

    def __init__(self, ros, port, **extra) -> None:
        self.ros = ros
        self.status = ros.record(PumpStatus, '/worm/pump_status')
        self.diagnostics = ros.record(DiagnosticArray, '/diagnostics')
        self.node = ros.add(ValveControllerNode, parameter_overrides=serial_params(port, **extra))
        self.commands = ros.probe.create_publisher(ValveCommand, '/worm/valve_command', STATE_QOS)
        self._lifecycle = ros.probe.create_client(ChangeState,
                                                  '/worm_valve_controller/change_state')
        if extra.get('autostart', True):
            self.wait_configured()

    def wait_configured(self) -> None:
        self.ros.wait_for(lambda: self.ros.probe.count_subscribers('/worm/valve_command') > 0,
                          TIMEOUT_S, 'the controller to subscribe')
        self.wait(lambda s: s.link_ok and s.backend == 'serial', 'the board link')

    def transition(self, transition_id: int) -> None:
        self.ros.wait_for(self._lifecycle.service_is_ready, TIMEOUT_S, 'the lifecycle service')
        reply = self.ros.wait_future(self._lifecycle.call_async(ChangeState.Request(
            transition=Transition(id=transition_id))), TIMEOUT_S, f'transition {transition_id}')
        assert reply.success, f'transition {transition_id} failed'
        if transition_id == Transition.TRANSITION_CONFIGURE:
            self.wait_configured()

    def last(self) -> PumpStatus:
        return self.status[-1]

    def wait(self, predicate, what: str, timeout_s: float = TIMEOUT_S) -> PumpStatus:
        self.ros.wait_for(lambda: self.status and predicate(self.last()), timeout_s, what)
        return self.last()

    def send(self, action: int, target_pressure_pa: float = 0.0) -> None:
        self.commands.publish(ValveCommand(action=action, target_pressure=target_pressure_pa))

    def call(self, name: str) -> Trigger.Response:
        client = self.ros.probe.create_client(Trigger, name)
        self.ros.wait_for(client.service_is_ready, TIMEOUT_S, f'{name} to be ready')
        return self.ros.wait_future(client.call_async(Trigger.Request()), TIMEOUT_S, name)

    def value(self, key: str) -> str:
        """The latest diagnostics' value for ``key``."""
        return {kv.key: kv.value for kv in self.diagnostics[-1].status[0].values}[key]

    def stat(self, key: str) -> float:
        return float(self.value(key))


def pins(board, duty: float, vent: int):
    return lambda s: abs(s['duty'] - duty) < 1e-3 and s['vent'] == vent


def test_the_lifecycle_arms_the_board_on_activate_and_disarms_it_on_deactivate(ros, make_board):
    """configure opens the link and handshakes but leaves the board disarmed, its watchdog off
    (a host still starting cannot trip it), and commands are ignored; activate arms it and
    commands are obeyed; deactivate vents and disarms it. (Two diagnostics are a second apart:
    an ARM sent at configure shows by then.)"""
    board = make_board('emu')
    c = Controller(ros, board.link, autostart=False)
    verbs = lambda: [e.split(' ', 1)[1] for e in board.executed()]  # without the sequence numbers
    c.transition(Transition.TRANSITION_CONFIGURE)
    c.wait(lambda s: s.link_ok and not s.active, 'the link up, inactive')
    c.send(ValveCommand.INFLATE)
    seen = len(c.diagnostics)
    ros.wait_for(lambda: len(c.diagnostics) >= seen + 2, TIMEOUT_S, 'two diagnostics')
    assert c.value('board_state') == 'DISARMED'
    assert not any(v.startswith('ARM') for v in verbs()), verbs()
    assert all(s.pump_duty == 0.0 for s in c.status), 'pumped while inactive'
    c.transition(Transition.TRANSITION_ACTIVATE)
    c.wait(lambda s: s.active, 'active')
    c.send(ValveCommand.INFLATE)
    board.wait_status(pins(board, 0.8, 0))
    assert verbs().index('ARM 500') < verbs().index('SET 800 0'), verbs()
    c.transition(Transition.TRANSITION_DEACTIVATE)
    board.wait_status(lambda st: st['duty'] == 0.0 and st['vent'] == 1 and st['state'] == 0)
    c.wait(lambda s: not s.active and s.action == ValveCommand.DEFLATE, 'inactive, venting')


def test_inflate_hold_deflate_reach_the_valve_and_pressure_comes_back(ros, make_board):
    board = make_board('emu')
    c = Controller(ros, board.link)
    c.send(ValveCommand.INFLATE)
    board.wait_status(pins(board, 0.8, 0))
    inflated = c.wait(lambda s: s.pressure > 2000 and s.valve == CLOSED, 'pressure from the board')
    assert inflated.backend == 'serial' and inflated.fault == 0
    c.send(ValveCommand.HOLD)
    board.wait_status(pins(board, 0.0, 0))
    held = c.wait(lambda s: s.action == ValveCommand.HOLD and s.pump_duty == 0.0, 'holding')
    assert held.pressure > 2000
    c.send(ValveCommand.DEFLATE)
    board.wait_status(pins(board, 0.0, 1))
    c.wait(lambda s: s.pressure < 300 and s.valve == VENT, 'the chamber vented')
    c.ros.wait_for(lambda: c.diagnostics, TIMEOUT_S, '/diagnostics')
    assert c.stat('telemetry_hz_board') > 40 and c.stat('crc_errors') == 0


def test_controller_killed_the_board_vents(board_kind, ros, make_board):
    board = make_board(board_kind)
    node = subprocess.Popen(  # inherits this test's ROS_DOMAIN_ID
        [sys.executable, '-m', 'worm_ros.valve_controller', '--ros-args',
         '-p', 'backend:=serial', '-p', f'serial_port:={board.link}',
         '-p', 'command_timeout_s:=30.0', '-p', 'inflate_duty:=1.0',
         '-p', 'commander:=/test_probe'],
        cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        commands = ros.probe.create_publisher(ValveCommand, '/worm/valve_command', STATE_QOS)
        ros.wait_for(lambda: ros.probe.count_subscribers('/worm/valve_command') > 0,
                     TIMEOUT_S, 'the controller process to subscribe')
        commands.publish(ValveCommand(action=ValveCommand.INFLATE))
        board.wait_status(pins(board, 1.0, 0), TIMEOUT_S)
        os.kill(node.pid, signal.SIGKILL)
        board.wait_status(lambda s: s['duty'] == 0 and s['vent'] == 1, VENT_DEADLINE_S)
    finally:
        node.kill()
        node.wait()


def test_cable_cut_while_inflating_the_board_vents(board_kind, ros, make_board, tmp_path):
    board = make_board(board_kind)
    cable = NoisyProxy(board.link, tmp_path / 'cable', seed=0, rates=NoiseRates.none())
    c = Controller(ros, cable.link, command_timeout_s=30.0)
    c.send(ValveCommand.INFLATE)
    board.wait_status(pins(board, 0.8, 0))
    cable.close()  # the board's pty closes under a running, still-inflating controller
    board.wait_status(lambda s: s['duty'] == 0 and s['vent'] == 1, VENT_DEADLINE_S)
    if board_kind == 'emu':
        assert board.status()['faults'] == 0x01  # its link watchdog did it (LINK)
    lost = c.wait(lambda s: not s.link_ok, 'the controller to report the link down')
    assert lost.fault & PumpStatus.FAULT_LINK and lost.valve == VENT


def test_board_overpressure_trips_and_latches(board_kind, ros, make_board):
    board = make_board(board_kind)
    # The board's own limit below the node's: the board must act by itself.
    board_limit_pa = 2500.0
    c = Controller(ros, board.link, serial_board_max_pressure_pa=board_limit_pa,
                   max_pressure_pa=12000.0)
    c.send(ValveCommand.INFLATE)
    # (A loaded machine may also trip the board's link watchdog on the way; the host clears a
    # LINK-only fault itself, so wait for the over-pressure bit rather than the first fault.)
    tripped = c.wait(lambda s: s.fault & PumpStatus.FAULT_OVERPRESSURE, 'the board to trip')
    assert tripped.fault & PumpStatus.FAULT_BOARD and 'OVERPRESSURE' in tripped.fault_text
    assert tripped.pump_duty == 0.0 and tripped.valve == VENT
    # At its limit, neither above it (no status with the pump on reads more) nor early (the
    # last one with the pump on is within two steps of the rise below the limit).
    before = list(c.status)
    pumping = [s.pressure for s in before[:before.index(tripped)] if s.pump_duty > 0.0]
    steps = [b - a for a, b in zip(pumping, pumping[1:])]
    assert len(pumping) > 2 and max(pumping) <= board_limit_pa, pumping
    assert pumping[-1] >= board_limit_pa - 2 * max(steps), pumping
    board.wait_status(lambda s: s['duty'] == 0 and s['vent'] == 1, VENT_DEADLINE_S)
    c.send(ValveCommand.DEFLATE)
    c.wait(lambda s: s.pressure < 1000, 'the board to vent')
    still = c.last()
    assert still.fault & PumpStatus.FAULT_OVERPRESSURE, 'the board cleared its latch by itself'
    reply = c.call('/worm/reset')
    assert reply.success and 'cleared: board fault OVERPRESSURE' in reply.message, reply.message
    c.wait(lambda s: s.fault == 0 and s.link_ok, 'the fault cleared')


def test_reset_says_what_the_board_would_not_clear(ros, make_board):
    board = make_board('emu')
    c = Controller(ros, board.link)
    board.control('sensor 0')  # a shorted sensor: implausible, so SENSOR latches
    c.wait(lambda s: s.fault & PumpStatus.FAULT_SENSOR, 'the board to latch SENSOR')
    refused = c.call('/worm/reset')
    assert not refused.success
    assert 'not cleared: board fault SENSOR' in refused.message, refused.message
    assert c.last().fault & PumpStatus.FAULT_SENSOR
    board.control('sensor auto')
    cleared = c.call('/worm/reset')
    assert cleared.success and 'cleared: board fault SENSOR' in cleared.message, cleared.message
    c.wait(lambda s: s.fault == 0, 'the fault cleared')


def test_noise_is_survived_at_topic_level(board_kind, ros, make_board, tmp_path):
    board = make_board(board_kind)
    proxy = NoisyProxy(board.link, tmp_path / 'noisy', seed=11)
    try:
        c = Controller(ros, proxy.link)
        for action in [ValveCommand.INFLATE, ValveCommand.HOLD, ValveCommand.DEFLATE] * 2:
            c.send(action)
            want = {ValveCommand.INFLATE: (0.8, 0), ValveCommand.HOLD: (0.0, 0),
                    ValveCommand.DEFLATE: (0.0, 1)}[action]
            board.wait_status(pins(board, *want))
            c.wait(lambda s: s.action == action and s.link_ok, f'action {action} in force')
        c.ros.wait_for(lambda: c.diagnostics and c.stat('crc_errors') > 0, TIMEOUT_S,
                       'corruption counted on /diagnostics')
    finally:
        proxy.close()
    if board_kind == 'emu':
        sent = {line.decode('ascii', 'replace')[1:-5] for line in proxy.host_lines}
        assert set(board.executed()) <= sent


def test_unplug_and_replug_recover_without_restarting_the_node(ros, make_board):
    board = make_board('emu')
    c = Controller(ros, board.link)
    c.send(ValveCommand.DEFLATE)
    board.control('unplug')
    lost = c.wait(lambda s: not s.link_ok, 'the link to be reported down')
    assert lost.fault & PumpStatus.FAULT_LINK and lost.valve == VENT
    board.control('replug')
    c.wait(lambda s: s.link_ok and s.fault == 0, 'the link back')
    c.send(ValveCommand.INFLATE)
    board.wait_status(pins(board, 0.8, 0))
    c.ros.wait_for(lambda: c.diagnostics and c.stat('reconnects') >= 1, TIMEOUT_S,
                   'the reconnect on /diagnostics')


def test_estop_is_forwarded_to_the_board_until_reset(ros, make_board):
    board = make_board('emu')
    c = Controller(ros, board.link)
    c.send(ValveCommand.INFLATE)
    board.wait_status(pins(board, 0.8, 0))
    assert c.call('/worm/estop').success
    board.wait_status(lambda s: s['faults'] & 0x10 and s['duty'] == 0 and s['vent'] == 1,
                      VENT_DEADLINE_S)
    c.send(ValveCommand.INFLATE)  # refused while latched
    c.wait(lambda s: s.fault & PumpStatus.FAULT_ESTOP, 'the e-stop on the status')
    assert board.status()['duty'] == 0
    c.call('/worm/reset')
    c.send(ValveCommand.INFLATE)
    board.wait_status(pins(board, 0.8, 0))


def test_board_faults_map_to_pump_status_bits():
    from worm_ros.backends.serial_backend import status_faults
    from worm_ros.pump_link import BoardFault
    assert status_faults(BoardFault(0)) == 0
    assert status_faults(BoardFault.OVERPRESSURE) == PumpStatus.FAULT_BOARD | PumpStatus.FAULT_OVERPRESSURE
    assert status_faults(BoardFault.SENSOR | BoardFault.ONTIME) == (
        PumpStatus.FAULT_BOARD | PumpStatus.FAULT_SENSOR | PumpStatus.FAULT_PUMP_ON_TIME)
    assert status_faults(BoardFault.ESTOP) & PumpStatus.FAULT_ESTOP
    assert status_faults(BoardFault.LINK) & PumpStatus.FAULT_LINK


@pytest.mark.parametrize('name, value, message', [
    ('serial_heartbeat_s', 0.4, 'serial_heartbeat_s'),          # more than half the arm timeout
    ('serial_arm_timeout_s', 10.0, 'serial_arm_timeout_s'),     # out of range
    ('serial_telemetry_rate_hz', 500, 'serial_telemetry_rate_hz'),
])
def test_bad_serial_parameters_are_refused_by_name(ros, tmp_path, name, value, message):
    from worm_ros.params import ParameterError
    with pytest.raises(ParameterError, match=message):
        ros.add(ValveControllerNode, parameter_overrides=serial_params(
            tmp_path / 'no-board', **{name: value}))


def test_an_inflate_target_is_cut_off_by_the_board_within_1_percent(ros, make_board):
    """Protocol version 2: the controller hands INFLATE's target to the board, which stops the
    pump at its own reading; the controller reports that the plant cut, and holds."""
    board = make_board('emu')
    c = Controller(ros, board.link)
    target_pa = 3000.0
    board.control('pressure 0')  # the peak counts from here
    c.send(ValveCommand.INFLATE, target_pa)
    reached = c.wait(lambda s: s.target_reached, 'the target reached')
    assert reached.plant_cuts_at_target and reached.target_pressure == target_pa
    board.wait_status(pins(board, 0.0, 0))  # hold: pump off, valve closed
    peak_pa = board.status()['peak']
    assert abs(peak_pa - target_pa) <= 0.01 * target_pa, peak_pa
    executed = [e.split(' ', 1)[1] for e in board.executed()]
    assert 'INFLATE 800 3000' in executed and 'SET 800 0' not in executed, executed
    c.ros.wait_for(lambda: c.diagnostics, TIMEOUT_S, '/diagnostics')
    assert c.value('pressure_cutoff') == 'board' and c.value('protocol') == '2'


def test_an_old_board_still_works_with_the_controller_cutting_off(ros, make_board):
    """A board from before version 2 (the emulator's --protocol 1): the link falls back to
    version 1, the board pumps as told, and the controller stops it at its own reading."""
    board = make_board('emu', '--protocol', '1')
    c = Controller(ros, board.link)
    target_pa = 3000.0
    board.control('pressure 0')
    c.send(ValveCommand.INFLATE, target_pa)
    reached = c.wait(lambda s: s.target_reached, 'the target reached')
    assert not reached.plant_cuts_at_target and reached.pressure >= target_pa
    board.wait_status(pins(board, 0.0, 0))  # the controller's HOLD
    assert board.status()['peak'] >= target_pa
    executed = [e.split(' ', 1)[1] for e in board.executed()]
    assert executed.index('SET 800 0') < executed.index('SET 0 0'), executed
    assert not any(e.startswith(('INFLATE', 'HELLO 2')) for e in executed), executed
    c.ros.wait_for(lambda: c.diagnostics, TIMEOUT_S, '/diagnostics')
    assert c.value('pressure_cutoff') == 'host' and c.value('protocol') == '1'
