"""worm_bringup: start the twin, the valve controller, the gait manager and the recorder,
crawl N cycles through the ``/worm/crawl`` action, print a per-cycle table, stop cleanly.

Each node runs as its own process (as a launch file would start them), all on sim time from the
twin's ``/clock``. The run folder ``runs/<run>/`` receives the bag (``bag/``) and
``summary.json``. With ``--cycles 0`` the system keeps serving the action until SIGINT.
"""
from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import rclpy
from rclpy.action import ActionClient
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from worm_msgs.action import Crawl
from worm_msgs.msg import CycleReport

from worm_sim.tiers import TIERS
from worm_ros.backends import BACKEND_NAMES
from worm_ros.bag import STORAGE_PLUGINS, WORM_TOPICS
from worm_ros.config import default_params_file
from worm_ros.qos import REPORT_QOS

STOP_TIMEOUT_S = 5.0
TABLE_HEADER = (f'{"cycle":>5}  {"elongation mm":>13}  {"displacement mm":>15}  '
                f'{"peak pressure kPa":>17}  {"duration s":>10}')


@dataclass(frozen=True)
class CycleRow:
    """One cycle of ``summary.json`` (mm, kPa, s); the table prints the first five fields."""

    cycle: int
    elongation_mm: float
    displacement_mm: float
    peak_pressure_kpa: float
    duration_s: float
    backslip_extension_mm: float
    backslip_contraction_mm: float

    @classmethod
    def from_report(cls, msg: CycleReport) -> CycleRow:
        return cls(msg.cycle, msg.elongation * 1e3, msg.displacement * 1e3,
                   msg.peak_pressure * 1e-3, msg.duration, msg.backslip_extension * 1e3,
                   msg.backslip_contraction * 1e3)

    def line(self) -> str:
        return (f'{self.cycle:>5}  {self.elongation_mm:>13.3f}  {self.displacement_mm:>15.3f}  '
                f'{self.peak_pressure_kpa:>17.3f}  {self.duration_s:>10.3f}')


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='worm_bringup', description=__doc__.split('\n\n')[0])
    parser.add_argument('--cycles', type=int, required=True,
                        help='cycles to crawl; 0 = serve the action until SIGINT')
    parser.add_argument('--pressure-kpa', type=float, default=3.0,
                        help='inflation target, kPa gauge (default 3)')
    parser.add_argument('--real-time-factor', type=float, default=1.0,
                        help='sim seconds per wall second (default 1)')
    parser.add_argument('--scene', default='flat', help='twin scene name or path')
    parser.add_argument('--tier', default='L2', choices=tuple(TIERS))
    parser.add_argument('--backend', default='sim', choices=BACKEND_NAMES)
    parser.add_argument('--params-file', type=Path, default=None,
                        help='node parameters (default config/worm.yaml)')
    parser.add_argument('--storage', default='mcap', choices=tuple(STORAGE_PLUGINS))
    parser.add_argument('--runs-dir', type=Path, default=Path('runs'))
    parser.add_argument('--run-name', default=None, help='default: UTC time')
    parser.add_argument('--node-arg', action='append', default=[], metavar='NODE:NAME:=VALUE',
                        help='extra parameter for one node, e.g. worm_valve_controller:'
                             'serial_port:=/dev/ttyACM0 (repeatable)')
    args = parser.parse_args(argv)
    if args.cycles < 0:
        parser.error('--cycles: must be >= 0')
    if not args.pressure_kpa > 0:
        parser.error('--pressure-kpa: must be > 0')
    if not args.real_time_factor > 0:
        parser.error('--real-time-factor: must be > 0')
    return args


class NodeProcesses:
    """The four node processes, started together and stopped with SIGINT (then harder)."""

    MODULES = {
        'worm_sim_node': 'worm_ros.sim_node',
        'worm_valve_controller': 'worm_ros.valve_controller',
        'worm_gait_manager': 'worm_ros.gait_manager',
        'worm_recorder': 'worm_ros.recorder',
    }

    def __init__(self, params_file: Path, overrides: dict[str, list[str]]) -> None:
        self.processes: dict[str, subprocess.Popen] = {}
        for name, module in self.MODULES.items():
            command = [sys.executable, '-m', module, '--ros-args', '--params-file',
                       str(params_file)]
            for item in overrides.get(name, []):
                command += ['-p', item]
            self.processes[name] = subprocess.Popen(command)

    def first_exited(self) -> tuple[str, int] | None:
        for name, process in self.processes.items():
            if process.poll() is not None:
                return name, process.returncode
        return None

    def stop(self) -> dict[str, int]:
        """SIGINT every node, wait, escalate to SIGTERM and SIGKILL; return the exit codes."""
        for process in self.processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        deadline = time.monotonic() + STOP_TIMEOUT_S
        for name, process in self.processes.items():
            try:
                process.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                print(f'worm_bringup: {name} ignored SIGINT, terminating', file=sys.stderr)
                process.terminate()
                try:
                    process.wait(timeout=STOP_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait()
        return {name: process.returncode for name, process in self.processes.items()}


def node_overrides(args: argparse.Namespace, bag_path: Path) -> dict[str, list[str]]:
    overrides = {
        'worm_sim_node': ['publish_clock:=true', f'real_time_factor:={args.real_time_factor}',
                          f'scene:={args.scene}', f'tier:={args.tier}'],
        'worm_valve_controller': ['use_sim_time:=true', f'backend:={args.backend}'],
        'worm_gait_manager': ['use_sim_time:=true'],
        'worm_recorder': ['use_sim_time:=true', f'output:={bag_path}',
                          f'storage:={args.storage}'],
    }
    for item in args.node_arg:
        node, sep, assignment = item.partition(':')
        if not sep or node not in overrides or ':=' not in assignment:
            raise SystemExit(f'worm_bringup: --node-arg {item!r} is not NODE:NAME:=VALUE with '
                             f'NODE one of {", ".join(overrides)}')
        overrides[node].append(assignment)
    return overrides


class CrawlClient:
    """Sends one Crawl goal and collects the cycle reports while it runs."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.rows: list[CycleRow] = []
        self._client = ActionClient(node, Crawl, '/worm/crawl')
        node.create_subscription(CycleReport, '/worm/cycle', self._on_cycle, REPORT_QOS)

    def _recorder_subscribed(self) -> bool:
        """Whether the recorder's subscriptions are discovered, so the bag misses nothing."""
        return all(any(info.node_name == 'worm_recorder'
                       for info in self.node.get_subscriptions_info_by_topic(topic))
                   for topic in WORM_TOPICS)

    def _on_cycle(self, msg: CycleReport) -> None:
        row = CycleRow.from_report(msg)
        self.rows.append(row)
        print(row.line(), flush=True)

    def run(self, executor, cycles: int, pressure_pa: float, processes: NodeProcesses):
        """Return the action result; raises RuntimeError if a node dies or the goal fails."""
        def spin_until(done, what: str, timeout_s: float) -> None:
            deadline = time.monotonic() + timeout_s
            while not done():
                executor.spin_once(timeout_sec=0.1)
                exited = processes.first_exited()
                if exited:
                    raise RuntimeError(f'{exited[0]} exited with status {exited[1]} {what}')
                if time.monotonic() > deadline:
                    raise RuntimeError(f'timed out {what}')

        spin_until(self._client.server_is_ready, 'waiting for the /worm/crawl server', 30.0)
        spin_until(self._recorder_subscribed, 'waiting for the recorder to subscribe', 30.0)
        sent = self._client.send_goal_async(Crawl.Goal(cycles=cycles, pressure=pressure_pa))
        spin_until(sent.done, 'sending the goal', 30.0)
        goal = sent.result()
        if not goal.accepted:
            raise RuntimeError('the gait manager rejected the goal (see its log)')
        print(TABLE_HEADER, flush=True)
        finished = goal.get_result_async()
        spin_until(finished.done, 'during the crawl', float('inf'))
        result = finished.result().result
        # The last cycle report and the result travel on different topics, in either order.
        spin_until(lambda: len(self.rows) >= result.cycles_completed,
                   'waiting for the last cycle report', 10.0)
        return result


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    run_name = args.run_name or time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())
    run_dir = args.runs_dir / run_name
    if run_dir.exists():
        raise SystemExit(f'worm_bringup: run folder {run_dir} already exists')
    run_dir.mkdir(parents=True)
    params_file = args.params_file or default_params_file()
    processes = NodeProcesses(params_file, node_overrides(args, run_dir / 'bag'))

    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)  # argv is ours, not rcl's
    node = Node('worm_bringup', parameter_overrides=[Parameter('use_sim_time', value=True)])
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    status = 0
    result = None
    client = CrawlClient(node)
    started = time.monotonic()
    try:
        if args.cycles == 0:
            print('worm_bringup: serving /worm/crawl; Ctrl-C stops every node', flush=True)
            while processes.first_exited() is None:
                executor.spin_once(timeout_sec=0.2)
            name, code = processes.first_exited()
            print(f'worm_bringup: {name} exited with status {code}', file=sys.stderr)
            status = 1
        else:
            result = client.run(executor, args.cycles, args.pressure_kpa * 1e3, processes)
            if not result.success:
                print(f'worm_bringup: crawl failed: {result.message}', file=sys.stderr)
                status = 1
    except KeyboardInterrupt:
        print('worm_bringup: interrupted, stopping the nodes', file=sys.stderr)
    except RuntimeError as error:
        print(f'worm_bringup: {error}', file=sys.stderr)
        status = 1
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        exit_codes = processes.stop()
    wall_s = time.monotonic() - started
    summary = {
        'run': run_name,
        'settings': {'cycles': args.cycles, 'pressure_kpa': args.pressure_kpa,
                     'real_time_factor': args.real_time_factor, 'scene': args.scene,
                     'tier': args.tier, 'backend': args.backend, 'storage': args.storage,
                     'params_file': str(params_file)},
        'cycles': [asdict(row) for row in client.rows],
        'result': None if result is None else {
            'success': result.success, 'cycles_completed': result.cycles_completed,
            'distance_mm': result.distance * 1e3, 'message': result.message},
        'wall_time_s': wall_s,
        'bag': 'bag',
        'node_exit_codes': exit_codes,
    }
    (run_dir / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    if result is not None:
        print(f'total: {result.cycles_completed} cycle(s), {result.distance * 1e3:.3f} mm in '
              f'{wall_s:.1f} s wall; bag and summary in {run_dir}')
    return status


if __name__ == '__main__':
    raise SystemExit(main())
