"""The one ``main()`` every node shares: init, build, spin, and a clean, fail-safe exit."""
from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node

from worm_ros.params import ParameterError


def run_node(make_node: Callable[[], Node], args: Sequence[str] | None = None,
             threads: int = 2) -> int:
    """Create the node, spin it until SIGINT or shutdown, then destroy it.

    A node whose parameters are refused exits with status 2 and a message naming the
    parameter. ``destroy_node`` runs on every exit path, so a node that owns hardware (the
    valve controller) can bring it to its safe state there.
    """
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        executor = MultiThreadedExecutor(num_threads=threads)
        executor.add_node(node)
        executor.spin()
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
