"""In-process ROS harness: a private context, an executor thread, and a probe node that records
what appears on topics and lets a test wait for a condition with a timeout (never a sleep)."""
from __future__ import annotations

import threading
import time
from collections import defaultdict
from collections.abc import Callable

import rclpy
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node

from worm_ros.qos import RECORD_QOS


class RosHarness:
    """Owns a context on ``domain_id``; nodes added to it spin in a background thread."""

    def __init__(self, domain_id: int) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = MultiThreadedExecutor(num_threads=4, context=self.context)
        self.probe = Node('test_probe', context=self.context)
        self.executor.add_node(self.probe)
        self._nodes: list[Node] = [self.probe]
        self._condition = threading.Condition()
        self.messages: dict[str, list] = defaultdict(list)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def add(self, make_node: Callable[..., Node], **node_kwargs) -> Node:
        """Build a node in this context and spin it."""
        node = make_node(context=self.context, **node_kwargs)
        self._nodes.append(node)
        self.executor.add_node(node)
        return node

    def remove(self, node: Node) -> None:
        """Stop spinning ``node`` and destroy it (as its process's exit would)."""
        self.executor.remove_node(node)
        self._nodes.remove(node)
        node.destroy_node()

    def record(self, msg_type, topic: str, qos=RECORD_QOS) -> list:
        """Record every message on ``topic``; returns the (live) list."""
        def callback(msg) -> None:
            with self._condition:
                self.messages[topic].append(msg)
                self._condition.notify_all()
        self.probe.create_subscription(msg_type, topic, callback, qos)
        return self.messages[topic]

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Block until ``predicate()`` holds, re-checked whenever a message arrives."""
        deadline = time.monotonic() + timeout_s
        with self._condition:
            while not predicate():
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise AssertionError(f'timed out after {timeout_s} s waiting for {what}')
                self._condition.wait(timeout=min(remaining, 0.05))

    def wait_future(self, future, timeout_s: float, what: str):
        """Wait for an rclpy future completed by the executor thread; return its result."""
        self.wait_for(future.done, timeout_s, what)
        return future.result()

    def close(self) -> None:
        self.executor.shutdown()
        self._thread.join(timeout=5.0)
        for node in reversed(self._nodes):
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)
