"""The pump-driver board over USB serial (docs/protocol.md), through ``worm_ros.pump_link``.

The node's configure opens the port and waits for the handshake (``connect``), which offers
protocol version 2 and falls back to 1 for an older board; with version 2 a pressure target
given to ``apply`` is sent with the pump command (``INFLATE``) and the board stops the pump
there itself, at its 1 kHz control rate (``plant_cuts_at_target``). Its activate
arms the board, its deactivate disarms it. Until armed the board holds the safe state by
itself and its link watchdog does not run, so a host slow to start (five processes importing
numpy, scipy and MuJoCo on a busy machine) does not trip it: ``worm_bringup`` activates the
controller just before the crawl. The link keeps the board in the state the node commands; the
board's own safety (link watchdog, over-pressure vent, on-time limit, sensor check) works
without us. Faults the board latched come back as PumpStatus bits with FAULT_BOARD set;
``reset`` (the node's ``/worm/reset``) clears them on the board.
"""
from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from worm_msgs.msg import ActuatorCommand, PumpStatus

from worm_ros.backends.base import (BackendDiagnostics, BackendReading, PumpBackend,
                                    ResetOutcome)
from worm_ros.params import ParameterError, declare_float, declare_int, declare_string
from worm_ros.pump_link import BoardFault, LinkConfig, State
from worm_ros.pump_link.process import RT_PRIORITY_MAX, LinkProcess
from worm_ros.pump_link.link import fault_names

#: The serial backend's numeric parameters: (name, default, description with unit, low, high,
#: the previous release's name). An int default declares an integer parameter.
SERIAL_PARAMETERS = (
    ('serial_baud_bps', 115200, 'baud rate', 9600, 1000000, 'serial_baud'),
    ('serial_arm_timeout_s', 0.5, 's: the board vents when it hears nothing for this long',
     0.05, 5.0, 'serial_arm_timeout'),
    ('serial_heartbeat_s', 0.1, 's: a command or heartbeat at least this often', 0.01, 1.0,
     'serial_heartbeat'),
    ('serial_reply_timeout_s', 0.2, 's: retransmit a command not answered within it', 0.01,
     2.0, 'serial_reply_timeout'),
    ('serial_reconnect_period_s', 1.0, 's between attempts to reopen a lost port', 0.1, 60.0,
     'serial_reconnect_period'),
    ('serial_telemetry_rate_hz', 50, 'Hz of board telemetry', 1, 200, 'serial_telemetry_rate'),
    ('serial_board_max_pressure_pa', 18000.0,
     'Pa: the board vents on its own above it (set above max_pressure_pa)', 500.0, 40000.0,
     'serial_board_max_pressure'),
    ('serial_pump_on_time_limit_s', 10.0,
     's: the board stops a pump that ran continuously for longer', 0.1, 60.0,
     'serial_pump_on_time_limit'),
    ('serial_host_timeout_s', 1.0,
     's: the link process (which feeds the board\'s watchdog) stops the pump and vents when '
     'this node, alive, has not spoken for this long (a hung executor)', 0.2, 10.0, None),
    ('serial_link_rt_priority', 10,
     'SCHED_FIFO priority of the link process, which feeds the board\'s watchdog (0: the '
     'normal scheduler; refused without CAP_SYS_NICE or an rtprio limit: a warning says so)',
     0, RT_PRIORITY_MAX, None),
)

BOARD_FAULT_BITS = {
    BoardFault.LINK: PumpStatus.FAULT_LINK,
    BoardFault.OVERPRESSURE: PumpStatus.FAULT_OVERPRESSURE,
    BoardFault.ONTIME: PumpStatus.FAULT_PUMP_ON_TIME,
    BoardFault.SENSOR: PumpStatus.FAULT_SENSOR,
    BoardFault.ESTOP: PumpStatus.FAULT_ESTOP,
}


def status_faults(faults: BoardFault) -> int:
    """worm_msgs/PumpStatus FAULT_* bits for the board's latched faults."""
    bits = PumpStatus.FAULT_BOARD if faults else 0
    for board_bit, status_bit in BOARD_FAULT_BITS.items():
        if faults & board_bit:
            bits |= status_bit
    return bits


class _RosLog:
    """The ROS logger under the method names the link calls."""

    def __init__(self, logger) -> None:
        self.info, self.warning, self.error = logger.info, logger.warning, logger.error


class SerialBackend(PumpBackend):
    name = 'serial'

    #: s: how long ``reset`` waits for telemetry showing the board's faults cleared.
    RESET_CONFIRM_S = 1.0

    def __init__(self, config: LinkConfig, logger=None, host_timeout_s: float = 1.0,
                 rt_priority: int = 0) -> None:
        # The link runs in a process of its own (worm_ros.pump_link.process): in this one its
        # I/O thread waited for the GIL behind the executor, and the board's watchdog vented.
        self._link = LinkProcess(config, logger, on_telemetry=lambda _: self.notify_reading(),
                                 host_timeout_s=host_timeout_s, rt_priority=rt_priority)
        self._link.set_output(0.0, ActuatorCommand.VALVE_VENT)
        self._link.start()

    @classmethod
    def declare_parameters(cls, node: Node) -> None:
        declare_string(node, 'serial_port', '/dev/ttyACM0', 'serial device of the pump driver')
        for name, default, description, low, high, old_name in SERIAL_PARAMETERS:
            declare = declare_int if isinstance(default, int) else declare_float
            declare(node, name, default, description, low, high, old_name=old_name)
        cls.link_config(node)  # refuse a bad combination at start, not at configure

    @classmethod
    def from_node(cls, node: Node) -> SerialBackend:
        return cls(cls.link_config(node), _RosLog(node.get_logger()),
                   node.get_parameter('serial_host_timeout_s').value,
                   node.get_parameter('serial_link_rt_priority').value)

    @staticmethod
    def link_config(node: Node) -> LinkConfig:
        """The link's configuration from ``node``'s parameters; ParameterError naming the
        parameter for a combination the board or the link refuses (checked when declared)."""
        p = {name: node.get_parameter(name).value for name in (
            'serial_port', 'serial_baud_bps', 'serial_arm_timeout_s', 'serial_heartbeat_s',
            'serial_reply_timeout_s', 'serial_reconnect_period_s', 'serial_telemetry_rate_hz',
            'serial_board_max_pressure_pa', 'serial_pump_on_time_limit_s')}
        if p['serial_heartbeat_s'] > p['serial_arm_timeout_s'] / 2:
            raise ParameterError(
                f'serial_heartbeat_s: {p["serial_heartbeat_s"]} s must be at most half of '
                f'serial_arm_timeout_s ({p["serial_arm_timeout_s"]} s)')
        return LinkConfig(
            port=p['serial_port'], baud=p['serial_baud_bps'],
            arm_timeout_ms=round(p['serial_arm_timeout_s'] * 1000),
            heartbeat_s=p['serial_heartbeat_s'], reply_timeout_s=p['serial_reply_timeout_s'],
            reconnect_s=p['serial_reconnect_period_s'], telemetry_hz=p['serial_telemetry_rate_hz'],
            # the host gives the board the silence the board gives the host
            stale_s=max(p['serial_arm_timeout_s'], 5.0 / p['serial_telemetry_rate_hz']),
            max_pressure_pa=round(p['serial_board_max_pressure_pa']),
            max_on_ms=round(p['serial_pump_on_time_limit_s'] * 1000))

    def connect(self, timeout_s: float) -> str | None:
        if self._link.wait_for(lambda: self._link.ready, timeout_s):
            return None
        return (f'no handshake with the pump driver on {self._link.config.port} within '
                f'{timeout_s:g} s (is it plugged in, and running the worm firmware?)')

    def activate(self) -> None:
        self._link.arm()  # from here on the board's watchdog guards the outputs

    def deactivate(self) -> None:
        self._link.safe_stop()  # pump off, vent, disarmed

    def apply(self, pump_duty: float, valve: int, target_pressure_pa: float = 0.0) -> None:
        self._link.set_output(pump_duty, valve, target_pressure_pa)

    @property
    def plant_cuts_at_target(self) -> bool:
        """True while the board negotiated protocol version 2 and so stops the pump at the
        target by itself; an older board leaves the cut-off to the node."""
        return self._link.cuts_at_target

    def reading(self) -> BackendReading:
        tlm, stamp_s, sample_s = self._link.latest_sampled()
        if tlm is None:
            return BackendReading(0.0, 0.0, ActuatorCommand.VALVE_VENT, link_ok=False,
                                  fault=PumpStatus.FAULT_LINK,
                                  fault_text=f'no telemetry from {self._link.config.port} yet')
        link_ok = self._link.link_ok()
        fault = status_faults(tlm.faults)
        text = f'board fault {fault_names(tlm.faults)}' if tlm.faults else ''
        if not link_ok:
            fault |= PumpStatus.FAULT_LINK
            age = time.monotonic() - stamp_s
            text = '; '.join(filter(None, [text, self._link.why_not_ok()
                                            or f'board link down (last telemetry {age:.1f} s ago)']))
        return BackendReading(float(tlm.pressure_pa), tlm.duty / 1000.0, tlm.valve, link_ok,
                              fault, text, stamp_s,
                              target_reached=link_ok and self._link.stopped_at_target,
                              sample_s=sample_s)

    def estop(self) -> None:
        self._link.estop()

    def reset(self) -> ResetOutcome:
        """Clear the board's latched faults and wait for its telemetry to confirm."""
        latched = self._board_faults()
        self._link.clear()
        if not latched:
            return ResetOutcome()
        self._link.wait_for(lambda: not self._board_faults(), self.RESET_CONFIRM_S)
        left = self._board_faults()
        cleared = latched & ~left
        return ResetOutcome(
            cleared=(f'board fault {fault_names(cleared)}',) if cleared else (),
            not_cleared=(f'board fault {fault_names(left)}: the board refused CLEAR (it keeps a '
                         'fault while its condition lasts, e.g. pressure at or above 90 % of '
                         'its limit, or an implausible sensor)',) if left else ())

    def _board_faults(self) -> BoardFault:
        tlm, _ = self._link.latest()
        return tlm.faults if tlm is not None else BoardFault(0)

    def safe_stop(self) -> None:
        self._link.set_output(0.0, ActuatorCommand.VALVE_VENT)

    def diagnostics(self) -> BackendDiagnostics:
        stats = self._link.stats()
        board = self._link.board_state
        boot = self._link.boot
        if not self._link.link_ok():
            level, message = DiagnosticStatus.ERROR, 'board link down'
        elif board is not None and board[0] == State.FAULT:
            level, message = DiagnosticStatus.WARN, f'board fault {fault_names(board[1])}'
        else:
            level, message = DiagnosticStatus.OK, 'board link up'
        values = {'port': self._link.config.port,
                  'board_state': board[0].name if board else 'unknown',
                  'firmware': f'{boot.fw_name} {boot.fw_version} (reset {boot.reset_cause})'
                  if boot else 'unknown',
                  'pressure_cutoff': 'board' if self.plant_cuts_at_target else 'host'}
        values.update({k: f'{v:.3f}' if isinstance(v, float) else str(v)
                       for k, v in stats.items()})
        return BackendDiagnostics(int.from_bytes(level), message, values)

    def close(self) -> None:
        self._link.safe_stop()
        self._link.close()
