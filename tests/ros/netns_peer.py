"""A test's eyes and hands inside a network namespace: a small ROS process that reports on
stdout, one JSON object a line, and (``operate``) takes crawl goals on stdin.

The two-host test (``tests/ros/test_two_hosts.py``) cannot put its own ROS participant in both
namespaces, so it starts one of these in each with ``ip netns exec``:

- ``watch``: on the controller's host, reports every change of what the valve controller
  commands (``/worm/actuator``: pump duty, valve) and of its status (``/worm/pump_status``:
  fault bits, link, active), each stamped with ``time.monotonic()`` at receipt (the monotonic
  clock is one for the whole machine, so the test compares it with its own);
- ``operate``: on the other host, an action client of ``/worm/crawl``; it prints ``ready`` once
  the server is discovered, and for each stdin line ``crawl N`` sends a goal of N cycles and
  prints ``accepted`` (or ``rejected``), each change of the feedback's (cycle, phase) and the
  ``result``.
"""
from __future__ import annotations

import argparse
import json
import os
import queue
import sys
import threading
import time

import rclpy
from rclpy.action import ActionClient
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from worm_msgs.action import Crawl
from worm_msgs.msg import ActuatorCommand, PumpStatus

from worm_ros import topics
from worm_ros.discovery import PeerHandshake
from worm_ros.qos import RECORD_QOS
from worm_ros.runtime import supervisor_pid

SPIN_SLICE_S = 0.05


def report(event: str, **fields) -> None:
    print(json.dumps({'event': event, 't': time.monotonic(), **fields}), flush=True)


class Watch:
    """Reports each change of the controller's command and status."""

    def __init__(self, node: Node) -> None:
        self._last: dict[str, tuple] = {}
        node.create_subscription(ActuatorCommand, topics.ACTUATOR, self._on_actuator,
                                 RECORD_QOS)
        node.create_subscription(PumpStatus, topics.PUMP_STATUS, self._on_status, RECORD_QOS)

    def _changed(self, event: str, values: tuple) -> bool:
        if self._last.get(event) == values:
            return False
        self._last[event] = values
        return True

    def _on_actuator(self, msg: ActuatorCommand) -> None:
        if self._changed('actuator', (msg.pump_duty, msg.valve)):
            report('actuator', pump_duty=msg.pump_duty, valve=msg.valve)

    def _on_status(self, msg: PumpStatus) -> None:
        if self._changed('status', (msg.fault, msg.link_ok, msg.active)):
            report('status', fault=msg.fault, fault_text=msg.fault_text, link_ok=msg.link_ok,
                   active=msg.active)

    def poll(self) -> None:
        pass


class Operate:
    """Sends the crawl goals read from stdin and reports what becomes of them."""

    def __init__(self, node: Node) -> None:
        self._client = ActionClient(node, Crawl, topics.CRAWL)
        self._discovered = PeerHandshake(node, 'worm_gait_manager')
        self._ready = False
        self._lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read_stdin, daemon=True).start()
        self._phase: tuple[int, int] | None = None

    def _read_stdin(self) -> None:
        for line in sys.stdin:
            self._lines.put(line)

    def poll(self) -> None:
        if not self._ready and self._client.server_is_ready() and self._discovered():
            self._ready = True
            report('ready')
        while self._ready:
            try:
                words = self._lines.get_nowait().split()
            except queue.Empty:
                return
            if len(words) != 2 or words[0] != 'crawl' or not words[1].isdigit():
                report('error', message=f'expected "crawl N", got {" ".join(words)!r}')
                continue
            self._phase = None
            sent = self._client.send_goal_async(Crawl.Goal(cycles=int(words[1])),
                                                feedback_callback=self._on_feedback)
            sent.add_done_callback(self._on_sent)

    def _on_feedback(self, msg) -> None:
        key = (msg.feedback.cycle, msg.feedback.phase)
        if key != self._phase:
            self._phase = key
            report('feedback', cycle=key[0], phase=key[1])

    def _on_sent(self, future) -> None:
        goal = future.result()
        report('accepted' if goal.accepted else 'rejected')
        if goal.accepted:
            goal.get_result_async().add_done_callback(self._on_result)

    @staticmethod
    def _on_result(future) -> None:
        answer = future.result()
        result = answer.result
        report('result', status=answer.status, success=result.success,
               cycles_completed=result.cycles_completed, distance_m=result.distance,
               message=result.message)


ROLES = {'watch': Watch, 'operate': Operate}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('role', choices=tuple(ROLES))
    args = parser.parse_args(argv)
    parent = supervisor_pid()  # the test session: this peer stops when it dies
    if parent is not None and os.getppid() != parent:
        raise SystemExit(f'netns_peer: the test session (pid {parent}) is already gone')
    rclpy.init()
    node = Node(f'netns_{args.role}')
    role = ROLES[args.role](node)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_SLICE_S)
            role.poll()
    except KeyboardInterrupt:
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
