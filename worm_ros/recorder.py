"""worm_recorder: records the worm's topics into a rosbag2 bag (MCAP by default).

Messages are taken serialized (raw) from the subscriptions and written unchanged, stamped with
the node's ROS time at reception (sim time under ``use_sim_time``). The bag is closed when the
node is destroyed. Until then it is flushed to disk every ``flush_period_s`` seconds and stays
readable, so a killed recorder (SIGKILL, power cut) loses at most about that much; see
``worm_ros.bag`` and ``worm_ros.bag_repair``.
"""
from __future__ import annotations

import time
from importlib import import_module
from pathlib import Path
from typing import NoReturn

from rclpy.node import Node

from worm_ros import topics
from worm_ros.bag import (DEFAULT_FLUSH_PERIOD_S, STORAGE_PLUGINS, WORM_TOPICS, BagWriter,
                          worm_typestore)
from worm_ros.params import (ParameterError, declare_bool, declare_choice, declare_float,
                             declare_string, declare_string_list)
from worm_ros.qos import LOCKSTEP_QOS, RECORD_QOS, REPORT_QOS, LockstepEntities
from worm_ros.runtime import run_node


def message_class(msgtype: str):
    """Import the rclpy class of a ``pkg/msg/Name`` type."""
    package, _, name = msgtype.split('/')
    return getattr(import_module(f'{package}.msg'), name)


class RecorderNode(LockstepEntities, Node):
    """Writes every message of the chosen topics to one bag."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('worm_recorder', **node_kwargs)
        output = declare_string(self, 'output', '',
                                'bag folder to create; empty = runs/<UTC time>/bag')
        storage = declare_choice(self, 'storage', 'mcap', 'rosbag2 storage plugin',
                                 tuple(STORAGE_PLUGINS))
        flush_period_s = declare_float(
            self, 'flush_period_s', DEFAULT_FLUSH_PERIOD_S,
            's between flushes of the bag to disk: the most a crash of the recorder loses',
            0.01, 1.0, old_name='flush_period')
        lockstep = declare_bool(
            self, 'lockstep', False,
            'subscribe as a late joiner of the lockstep streams, so that every message sent '
            'before this recorder matched is recorded too (worm_bringup --lockstep)')
        self._lockstep_entities = lockstep
        # In lockstep it takes the loop's seven messages of every step as they come, on the
        # events executor (worm_ros.runtime.make_executor): raw subscriptions and its parameter
        # services are all it has.
        self.events_executor = lockstep
        names = declare_string_list(self, 'topics', list(WORM_TOPICS),
                                    'topics to record (relative to the namespace)')
        unknown = [t for t in names if t.lstrip('/') not in WORM_TOPICS]
        if unknown:
            raise ParameterError(f'topics: unknown topic(s) {", ".join(unknown)}; known: '
                                 f'{", ".join(WORM_TOPICS)}')
        # the bag holds each topic under its full name (/worm/state, or /r1/worm/state)
        recorded = {self.resolve_topic_name(t.lstrip('/')): WORM_TOPICS[t.lstrip('/')]
                    for t in names}
        path = Path(output or f'runs/{time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())}/bag')
        try:
            self._bag = BagWriter(path, storage, recorded, worm_typestore(), flush_period_s)
        except (FileExistsError, ValueError) as error:
            raise ParameterError(str(error)) from None
        self._closed = False
        self._recording = []
        cycle_topic = self.resolve_topic_name(topics.CYCLE)
        for topic, msgtype in recorded.items():
            qos = REPORT_QOS if topic == cycle_topic else LOCKSTEP_QOS if lockstep else RECORD_QOS
            self._recording.append(self.create_subscription(
                message_class(msgtype), topic,
                lambda data, t=topic: self._bag.write(t, self.get_clock().now().nanoseconds,
                                                      data), qos, raw=True))
        self.get_logger().info(f'recording {len(recorded)} topic(s) to {path} ({storage}), '
                               f'flushed every {flush_period_s:g} s')

    @property
    def count(self) -> int:
        """Messages written to the bag so far."""
        return self._bag.count

    def _drain(self) -> None:
        """Write what the subscriptions received but the executor has not delivered yet: a stop
        ends the spin with a backlog queued, such as the valve controller's last vent."""
        for subscription in self._recording:
            while True:
                with subscription.handle:
                    taken = subscription.handle.take_message(subscription.msg_type, True)
                if taken is None:
                    break
                self._bag.write(subscription.topic_name, self.get_clock().now().nanoseconds,
                                taken[0])

    def destroy_node(self) -> None:
        if not self._closed:
            self._closed = True
            self._drain()
            count = self._bag.close()
            self.get_logger().info(f'closed {self._bag.path} with {count} message(s)')
        super().destroy_node()


def main(args=None) -> NoReturn:
    run_node(RecorderNode, args)


if __name__ == '__main__':
    main()
