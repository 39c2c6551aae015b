"""worm_recorder: records the worm's topics into a rosbag2 bag (MCAP by default).

Messages are taken serialized (raw) from the subscriptions and written unchanged, stamped with
the node's ROS time at reception (sim time under ``use_sim_time``). The bag is closed, and so
made readable, when the node is destroyed, whatever stops it.
"""
from __future__ import annotations

import threading
import time
from importlib import import_module
from pathlib import Path

from rclpy.node import Node

from worm_ros.bag import STORAGE_PLUGINS, WORM_TOPICS, open_writer, worm_typestore
from worm_ros.params import (ParameterError, declare_choice, declare_string,
                             declare_string_list)
from worm_ros.qos import REPORT_QOS, STATE_QOS
from worm_ros.runtime import run_node


def message_class(msgtype: str):
    """Import the rclpy class of a ``pkg/msg/Name`` type."""
    package, _, name = msgtype.split('/')
    return getattr(import_module(f'{package}.msg'), name)


class RecorderNode(Node):
    """Writes every message of the chosen topics to one bag."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('worm_recorder', **node_kwargs)
        output = declare_string(self, 'output', '',
                                'bag folder to create; empty = runs/<UTC time>/bag')
        storage = declare_choice(self, 'storage', 'mcap', 'rosbag2 storage plugin',
                                 tuple(STORAGE_PLUGINS))
        topics = declare_string_list(self, 'topics', list(WORM_TOPICS), 'topics to record')
        unknown = [t for t in topics if t not in WORM_TOPICS]
        if unknown:
            raise ParameterError(f'topics: unknown topic(s) {", ".join(unknown)}; known: '
                                 f'{", ".join(WORM_TOPICS)}')
        path = Path(output or f'runs/{time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())}/bag')
        typestore = worm_typestore()
        try:
            self._writer = open_writer(path, storage)
        except (FileExistsError, ValueError) as error:
            raise ParameterError(str(error)) from None
        self._lock = threading.Lock()
        self.count = 0
        for topic in topics:
            msgtype = WORM_TOPICS[topic]
            connection = self._writer.add_connection(topic, msgtype, typestore=typestore)
            qos = REPORT_QOS if topic == '/worm/cycle' else STATE_QOS
            self.create_subscription(
                message_class(msgtype), topic,
                lambda data, c=connection: self._write(c, data), qos, raw=True)
        self.path = path
        self.get_logger().info(f'recording {len(topics)} topic(s) to {path} ({storage})')

    def _write(self, connection, data: bytes) -> None:
        with self._lock:
            if self._writer is None:
                return
            self._writer.write(connection, self.get_clock().now().nanoseconds, data)
            self.count += 1

    def destroy_node(self) -> None:
        with self._lock:
            writer, self._writer = self._writer, None
        if writer is not None:
            writer.close()
            self.get_logger().info(f'closed {self.path} with {self.count} message(s)')
        super().destroy_node()


def main(args=None) -> int:
    return run_node(RecorderNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
