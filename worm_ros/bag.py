"""rosbag2 bags of the worm's topics, written and read with rosbags.

The worm_msgs definitions are registered from the installed ``.msg`` files of the interface
package (the copies of ``msg_defs/msg`` that its build installs), so every bag stores its own
message definitions and standard rosbag2 and MCAP tools can decode it.
"""
from __future__ import annotations

import os
import queue
import sys
import threading
from pathlib import Path

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore, get_types_from_msg
from rosbags.typesys.store import Typestore

STORAGE_PLUGINS = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}

#: The topics the recorder takes by default, and their types.
WORM_TOPICS = {
    '/worm/state': 'worm_msgs/msg/WormState',
    '/worm/valve_command': 'worm_msgs/msg/ValveCommand',
    '/worm/actuator': 'worm_msgs/msg/ActuatorCommand',
    '/worm/pump_status': 'worm_msgs/msg/PumpStatus',
    '/worm/gait': 'worm_msgs/msg/GaitStatus',
    '/worm/cycle': 'worm_msgs/msg/CycleReport',
}


def worm_msgs_share() -> Path:
    """Return the installed ``share/worm_msgs`` folder (ament index first, then this prefix)."""
    for prefix in [*filter(None, os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)),
                   sys.prefix]:
        share = Path(prefix, 'share', 'worm_msgs')
        if (share / 'msg').is_dir():
            return share
    raise FileNotFoundError('worm_msgs: no share/worm_msgs/msg in AMENT_PREFIX_PATH or '
                            f'{sys.prefix}; build msg_defs first (make env)')


def worm_typestore() -> Typestore:
    """A Jazzy typestore with every worm_msgs message registered from its ``.msg`` text."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted((worm_msgs_share() / 'msg').glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(), f'worm_msgs/msg/{path.stem}'))
    typestore.register(types)
    return typestore


class BagWriter:
    """A rosbag2 (version 9) bag written by a thread of its own.

    rosbags' sqlite3 storage may only be used from the thread that opened it, and a recorder's
    callbacks run on executor threads, so every write goes through a queue to one thread.
    ``topics`` maps each topic to its ``pkg/msg/Name`` type. Opening errors (an existing
    ``path``, an unknown storage) are raised here, in the caller's thread.
    """

    def __init__(self, path: Path, storage: str, topics: dict[str, str],
                 typestore: Typestore) -> None:
        if storage not in STORAGE_PLUGINS:
            raise ValueError(f'storage: {storage!r} is not one of '
                             f'{", ".join(STORAGE_PLUGINS)}')
        if path.exists():
            raise FileExistsError(f'output: {path} already exists; bags are never overwritten')
        self.path = path
        self.count = 0
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._opened = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(
            target=self._run, args=(STORAGE_PLUGINS[storage], topics, typestore),
            name=f'bag writer {path}', daemon=True)
        self._thread.start()
        self._opened.wait()
        if self._error is not None:
            raise self._error

    def _run(self, plugin: StoragePlugin, topics: dict[str, str], typestore) -> None:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            writer = Writer(self.path, version=9, storage_plugin=plugin)
            writer.open()
            connections = {topic: writer.add_connection(topic, msgtype, typestore=typestore)
                           for topic, msgtype in topics.items()}
        except BaseException as error:  # reported to the constructor's caller
            self._error = error
            self._opened.set()
            return
        self._opened.set()
        try:
            while (item := self._queue.get()) is not None:
                topic, timestamp_ns, data = item
                writer.write(connections[topic], timestamp_ns, data)
                self.count += 1
        finally:
            writer.close()

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Queue one serialized (CDR) message of ``topic`` received at ``timestamp_ns``."""
        self._queue.put((topic, timestamp_ns, data))

    def close(self) -> int:
        """Write what is queued, close the bag, and return how many messages it holds."""
        self._queue.put(None)
        self._thread.join()
        return self.count
