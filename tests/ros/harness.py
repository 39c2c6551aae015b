"""In-process ROS harness: a private context, each node on its own executor thread, and a probe
node that records what appears on topics and lets a test wait for a condition with a timeout
(never a sleep).

Every node under test spins on a ``SingleThreadedExecutor`` of its own, on a thread of its own,
as it does in production (``worm_ros.runtime.run_node``: one node, one thread). An earlier
harness spun all of a test's nodes and the probe in one shared ``MultiThreadedExecutor``; there
the valve controller's 100 Hz control timer ran at about 2 Hz (measured), so watchdogs tripped
and statuses the tests waited for came seconds late or not at all.
"""
from __future__ import annotations

import threading
import time
from collections import defaultdict
from collections.abc import Callable

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from worm_ros.discovery import PeerHandshake
from worm_ros.qos import RECORD_QOS

#: Generous on purpose: a condition that holds normally returns within milliseconds, so a long
#: timeout costs nothing when things work and absorbs a loaded machine when they are slow.
DEFAULT_TIMEOUT_S = 30.0


class _Spinner:
    """One node spinning on its own single-threaded executor, on its own thread.

    The thread spins in short slices until told to stop, as ``run_node`` does, and the executor
    is shut down only after the thread has left it: shutting an executor down from another
    thread while it spins races in rclpy (a handler made after the shutdown triggers a guard
    condition that is already gone).
    """

    SLICE_S = 0.05

    def __init__(self, node: Node, context: Context) -> None:
        self.node = node
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, name=f'spin {node.get_name()}',
                                       daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        try:
            while not self._stop.is_set():
                self.executor.spin_once(timeout_sec=self.SLICE_S)
        except ExternalShutdownException:
            pass

    def stop(self) -> None:
        """Stop spinning and wait for the thread; the node is left to its owner to destroy."""
        self._stop.set()
        self.thread.join(timeout=5.0)
        if self.thread.is_alive():
            raise RuntimeError(f'{self.node.get_name()}: executor thread did not stop in 5 s')
        self.executor.shutdown(timeout_sec=0.0)


class RosHarness:
    """Owns a context on ``domain_id``; every node added to it spins on its own thread."""

    def __init__(self, domain_id: int) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.probe = Node('test_probe', context=self.context)
        self._spinners: dict[Node, _Spinner] = {self.probe: _Spinner(self.probe, self.context)}
        self._condition = threading.Condition()
        self.messages: dict[str, list] = defaultdict(list)

    def add(self, make_node: Callable[..., Node], **node_kwargs) -> Node:
        """Build a node in this context and spin it on an executor thread of its own."""
        node = make_node(context=self.context, **node_kwargs)
        self._spinners[node] = _Spinner(node, self.context)
        return node

    def remove(self, node: Node) -> None:
        """Stop spinning ``node`` and destroy it (as its process's exit would)."""
        self._spinners.pop(node).stop()
        node.destroy_node()

    def record(self, msg_type, topic: str, qos=RECORD_QOS) -> list:
        """Record every message on ``topic``; returns the (live) list."""
        def callback(msg) -> None:
            with self._condition:
                self.messages[topic].append(msg)
                self._condition.notify_all()
        self.probe.create_subscription(msg_type, topic, callback, qos)
        return self.messages[topic]

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float = DEFAULT_TIMEOUT_S,
                 what: str = 'a condition') -> None:
        """Block until ``predicate()`` holds, re-checked whenever a message arrives."""
        deadline = time.monotonic() + timeout_s
        with self._condition:
            while not predicate():
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise AssertionError(f'timed out after {timeout_s} s waiting for {what}')
                self._condition.wait(timeout=min(remaining, 0.05))

    def wait_future(self, future, timeout_s: float = DEFAULT_TIMEOUT_S,
                    what: str = 'a future'):
        """Wait for an rclpy future completed by an executor thread; return its result."""
        self.wait_for(future.done, timeout_s, what)
        return future.result()

    def on_probe(self, fn: Callable, *args, **kwargs):
        """Run ``fn(*args, **kwargs)`` on the probe's executor thread; return what it returns.

        For rclpy's ActionClient calls (``send_goal_async``, ``cancel_goal_async``,
        ``get_result_async``): they register the request only after sending it, without a
        lock, so from another thread a reply the executor takes in between is dropped
        ("Ignoring unexpected goal response") and its future never completes. A soak's
        ``make test`` beside two busy loops hit it."""
        task = self._spinners[self.probe].executor.create_task(fn, *args, **kwargs)
        self.wait_for(task.done, DEFAULT_TIMEOUT_S, f'{fn.__name__} on the probe thread')
        return task.result()

    def wait_discovered_by(self, peer: str, timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
        """Wait until ``peer``, a node in another process, answers the probe: only then are
        the replies to the probe's clients made before this call sure to arrive."""
        handshake = PeerHandshake(self.probe, peer)
        self.wait_for(handshake, timeout_s, f'{peer} to discover the probe')

    def close(self) -> None:
        """Stop every executor first, then destroy the nodes, the probe last."""
        for spinner in reversed(list(self._spinners.values())):
            spinner.stop()
        for node in reversed(list(self._spinners)):
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)
