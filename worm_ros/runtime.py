"""The one ``main()`` every node shares: init, build, spin, and a clean, fail-safe exit."""
from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from worm_ros.params import ParameterError


SPIN_PERIOD_S = 0.1


def run_node(make_node: Callable[..., Node], args: Sequence[str] | None = None) -> int:
    """Create the node, spin it until SIGINT, SIGTERM or shutdown, then destroy it.

    A node whose parameters are refused exits with status 2 and a message naming the
    parameter. Nodes spin on one thread (rclpy's multi-threaded executor costs more than the
    work of these nodes), so their callbacks never run concurrently. SIGINT and SIGTERM end
    the spin within ``SPIN_PERIOD_S`` but leave the context valid, so ``destroy_node`` can still publish its last
    command: the valve controller brings the pump to its safe state there, on every exit path.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    node = None
    try:
        node = make_node()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_PERIOD_S)
    except ParameterError as error:
        print(f'{sys.argv[0]}: bad parameter: {error}', file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
