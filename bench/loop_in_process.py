"""Benchmark: the lockstep loop's three nodes in one process, on one executor.

    .venv/bin/python bench/loop_in_process.py [--cycles N] [--repeats R]
                                             [--step-periods 0.005,0.01,0.02,0.05] [--domain 201]

``worm_bringup --lockstep`` runs the twin, the valve controller and the gait manager in three
processes, so each step crosses three of them (``bench/ros_loop.py`` measures that). Here the
same three node classes, with their defaults and what bringup sets for lockstep at
``--real-time-factor 0`` (``lockstep``, ``use_sim_time``, the twin's ``/clock``; the controller
starts itself), spin together on one ``SingleThreadedExecutor`` in this process,
without a recorder and without bringup: what the loop costs when no message leaves the
process, and so what a one-process lockstep mode could reach at best. For each twin step it
prints, over ``R`` crawls of ``N`` cycles (each with a fresh context and fresh nodes):
  - the real-time factor reached: sim seconds of the crawl per wall second, from sending the
    goal to its result;
  - twin steps per wall second, and the CPU time of this process per step (ms), which the
    machine's other work changes less than it changes the wall time;
  - the crawl's distance (mm), the same in every run.
It prints numbers; it asserts nothing.
"""
from __future__ import annotations

import argparse
import time

import rclpy
from rclpy.action import ActionClient
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from worm_msgs.action import Crawl

from worm_ros import topics
from worm_ros.gait_manager import GaitManagerNode
from worm_ros.sim_node import WormSimNode
from worm_ros.valve_controller import ValveControllerNode

from ros_loop import floats  # bench/, this script's folder

TARGET_PA = 3000.0
#: s a crawl may take before the benchmark gives up on it
CRAWL_TIMEOUT_S = 600.0


def crawl_once(cycles: int, step_s: float, domain: int) -> dict:
    """One crawl of the three nodes on one executor; its wall time, CPU time and sim time."""
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    lockstep = [Parameter('lockstep', value=True)]
    sim_time = lockstep + [Parameter('use_sim_time', value=True)]
    try:
        twin = WormSimNode(context=context, parameter_overrides=lockstep + [
            Parameter('publish_clock', value=True), Parameter('real_time_factor', value=0.0),
            Parameter('step_period_s', value=step_s)])
        gait = GaitManagerNode(context=context, parameter_overrides=sim_time)
        nodes = [twin, ValveControllerNode(context=context, parameter_overrides=sim_time), gait,
                 Node('bench_loop_in_process', context=context)]
        executor = SingleThreadedExecutor(context=context)
        for node in nodes:
            executor.add_node(node)
        client = ActionClient(nodes[-1], Crawl, topics.CRAWL)
        while not client.server_is_ready():
            executor.spin_once(timeout_sec=0.1)
        sim_start_ns = gait.get_clock().now().nanoseconds  # the twin's /clock
        wall_start_s, cpu_start_s = time.monotonic(), time.process_time()
        sent = client.send_goal_async(Crawl.Goal(cycles=cycles, pressure=TARGET_PA))
        executor.spin_until_future_complete(sent, timeout_sec=CRAWL_TIMEOUT_S)
        finished = sent.result().get_result_async()
        executor.spin_until_future_complete(finished, timeout_sec=CRAWL_TIMEOUT_S)
        wall_s = time.monotonic() - wall_start_s
        cpu_s = time.process_time() - cpu_start_s
        result = finished.result().result
        if not result.success:
            raise SystemExit(f'loop_in_process: the crawl failed: {result.message}')
        sim_s = (gait.get_clock().now().nanoseconds - sim_start_ns) * 1e-9
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    steps = sim_s / step_s
    return {'reached_rtf': sim_s / wall_s, 'steps_per_wall_s': steps / wall_s,
            'cpu_ms_per_step': 1e3 * cpu_s / steps, 'distance_mm': 1e3 * result.distance}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--cycles', type=int, default=3)
    parser.add_argument('--repeats', type=int, default=2)
    parser.add_argument('--step-periods', type=floats, default=[0.005, 0.01, 0.02, 0.05],
                        help='twin step periods (s)')
    parser.add_argument('--domain', type=int, default=201, help='ROS domain of the crawls')
    args = parser.parse_args()
    print(f'{args.cycles} cycles, {args.repeats} runs per step, the loop in one process')
    print(f'{"step s":>6} {"reached":>11} {"steps/s":>9} {"cpu ms/step":>11} {"distance mm":>11}')
    for step_s in args.step_periods:
        runs = [crawl_once(args.cycles, step_s, args.domain) for _ in range(args.repeats)]

        def span(key, fmt):
            values = [run[key] for run in runs]
            return f'{min(values):{fmt}}-{max(values):{fmt}}'
        distances = {f'{run["distance_mm"]:.4f}' for run in runs}
        print(f'{step_s:>6g} {span("reached_rtf", ".2f"):>11} '
              f'{span("steps_per_wall_s", ".0f"):>9} {span("cpu_ms_per_step", ".2f"):>11} '
              f'{" ".join(sorted(distances)):>11}')


if __name__ == '__main__':
    main()
