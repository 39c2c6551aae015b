"""rosbag2 bags of the worm's topics, written and read with rosbags, and kept readable on a crash.

The worm_msgs definitions are registered from the installed ``.msg`` files of the interface
package (the copies of ``msg_defs/msg`` that its build installs), so every bag stores its own
message definitions and standard rosbag2 and MCAP tools can decode it.

A bag is written so that a SIGKILL or a power cut loses about one flush period of messages (plus
their delivery latency): every ``flush_period_s`` the pending messages go to disk (an MCAP
chunk, or an sqlite3 commit), the file is synced, and ``metadata.yaml`` is rewritten. An MCAP file always ends in a valid
footer between flushes: each chunk is followed by a provisional Data End and Footer record
(with no summary section, which MCAP allows), overwritten by the next chunk. Readers that find
no summary scan the file, so the bag opens as the kill left it; ``worm_ros.bag_repair`` then
trims anything a kill cut in half and finishes the bag (see there). The storages extend
rosbags' own (``McapWriter``'s pending chunk and ``close_chunk``, ``Sqlite3Writer``'s
connection), as of rosbags 0.11; tests/ros/test_recorder_kill.py checks them.
"""
from __future__ import annotations

import fcntl
import os
import queue
import sys
import threading
import time
from collections.abc import Sequence
from io import BytesIO
from pathlib import Path

import yaml
from rosbags.interfaces import Connection
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.rosbag2.storage_mcap import (McapWriter, write_record, write_string,
                                           write_uint32, write_uint64)
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys import Stores, get_typestore, get_types_from_msg
from rosbags.typesys.store import Typestore

from worm_ros import topics
from worm_sim.gait import CycleRecord

STORAGE_PLUGINS = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}

#: The topics the recorder takes by default (relative names, see ``worm_ros.topics``), and
#: their types.
WORM_TOPICS = {
    topics.STATE: 'worm_msgs/msg/WormState',
    topics.VALVE_COMMAND: 'worm_msgs/msg/ValveCommand',
    topics.ACTUATOR: 'worm_msgs/msg/ActuatorCommand',
    topics.PUMP_STATUS: 'worm_msgs/msg/PumpStatus',
    topics.GAIT: 'worm_msgs/msg/GaitStatus',
    topics.CYCLE: 'worm_msgs/msg/CycleReport',
    topics.MARKERS: 'visualization_msgs/msg/MarkerArray',
    topics.TF: 'tf2_msgs/msg/TFMessage',
    topics.SHADOW_DEVIATION: 'worm_msgs/msg/ShadowDeviation',  # beside real hardware only
}


def cycle_record(msg) -> CycleRecord:
    """The gait's cycle record (SI) from a worm_msgs/CycleReport (rclpy's, or rosbags' from a
    bag)."""
    return CycleRecord(msg.cycle, msg.elongation, msg.displacement, msg.peak_pressure,
                       msg.duration, msg.backslip_extension, msg.backslip_contraction)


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


#: rosbag2 metadata version the bags are written in.
BAG_VERSION = 9
#: Default seconds between flushes: the most a crash loses.
DEFAULT_FLUSH_PERIOD_S = 0.25
MCAP_MAGIC = b'\x89MCAP0\r\n'
MCAP_OP_FOOTER = 0x02
MCAP_OP_METADATA = 0x0C
MCAP_OP_METADATA_INDEX = 0x0D
MCAP_OP_DATA_END = 0x0F


class BagInUseError(RuntimeError):
    """The bag is held by a running writer."""


def lock_bag(path: Path) -> int:
    """Take the bag folder's writer lock and return its file descriptor.

    The lock is an ``flock`` on the folder, so the kernel drops it when the holder dies, even
    by SIGKILL: a bag whose lock is free has no live writer. Raises ``BagInUseError``.
    """
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise BagInUseError(f'{path}: the bag is being written by a running recorder') from None
    return fd


def unlock_bag(fd: int) -> None:
    """Release a lock taken by ``lock_bag``."""
    fcntl.flock(fd, fcntl.LOCK_UN)
    os.close(fd)


def bag_metadata(storage: str, file_name: str, connections: Sequence[Connection],
                 start_ns: int, duration_ns: int) -> dict:
    """The ``rosbag2_bagfile_information`` of a one-file bag, as rosbags' Writer writes it.

    Each connection's ``msgcount`` is its message count; times are in ns.
    """
    count = sum(c.msgcount for c in connections)
    return {
        'version': BAG_VERSION,
        'storage_identifier': storage,
        'relative_file_paths': [file_name],
        'duration': {'nanoseconds': duration_ns},
        'starting_time': {'nanoseconds_since_epoch': start_ns},
        'message_count': count,
        'topics_with_message_count': [
            {'topic_metadata': {'name': c.topic, 'type': c.msgtype,
                                'serialization_format': c.ext.serialization_format,
                                'offered_qos_profiles': dump_qos_v9(c.ext.offered_qos_profiles),
                                'type_description_hash': c.digest},
             'message_count': c.msgcount}
            for c in connections],
        'compression_format': '',
        'compression_mode': '',
        'files': [{'path': file_name, 'starting_time': {'nanoseconds_since_epoch': start_ns},
                   'duration': {'nanoseconds': duration_ns}, 'message_count': count}],
        'custom_data': None,
        'ros_distro': 'rosbags',
    }


def metadata_text(info: dict) -> str:
    """``info`` as YAML, the form a storage file keeps its own copy of the metadata in."""
    return yaml.safe_dump(info, default_flow_style=False, sort_keys=False).strip()


def write_metadata_yaml(bag: Path, info: dict) -> None:
    """Replace ``bag/metadata.yaml`` atomically and durably with ``info``."""
    tmp = bag / 'metadata.yaml.tmp'
    with tmp.open('w', encoding='utf8') as stream:
        stream.write(metadata_text({'rosbag2_bagfile_information': info}) + '\n')
        stream.flush()
        os.fsync(stream.fileno())
    os.replace(tmp, bag / 'metadata.yaml')
    folder = os.open(bag, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(folder)
    finally:
        os.close(folder)


def _mcap_end(out: BytesIO, summary_start: int, summary: bytes) -> bytes:
    """Append a Data End record, ``summary`` at ``summary_start`` (0: none), the Footer and
    the closing magic to ``out``; return its bytes. CRCs are left 0 (not computed)."""
    record = BytesIO()
    write_uint32(record, 0)
    write_record(out, MCAP_OP_DATA_END, record)
    out.write(summary)
    record = BytesIO()
    write_uint64(record, summary_start)
    write_uint64(record, 0)  # no summary offset section
    write_uint32(record, 0)
    write_record(out, MCAP_OP_FOOTER, record)
    out.write(MCAP_MAGIC)
    return out.getvalue()


def provisional_mcap_tail() -> bytes:
    """The end a recorder keeps after its last chunk: Data End and a Footer with no summary
    section, so a reader scans the data section."""
    return _mcap_end(BytesIO(), 0, b'')


def finished_mcap_tail(offset: int, metadata: str) -> bytes:
    """The end a repair gives an MCAP file at file position ``offset``.

    The ``rosbag2`` Metadata record holding ``metadata`` (as rosbag2 keeps a copy of its
    metadata in the file), Data End, a summary section with only that record's Metadata Index,
    and a Footer pointing at it. Having no chunk index, readers still scan the data section; a
    summary at all marks the file as finished.
    """
    entries = BytesIO()
    write_string(entries, 'serialized_metadata')
    write_string(entries, metadata)
    record = BytesIO()
    write_string(record, 'rosbag2')
    write_uint32(record, entries.tell())
    record.write(entries.getbuffer())
    out = BytesIO()
    write_record(out, MCAP_OP_METADATA, record)
    metadata_length = out.tell()
    index = BytesIO()
    record = BytesIO()
    write_uint64(record, offset)
    write_uint64(record, metadata_length)
    write_string(record, 'rosbag2')
    write_record(index, MCAP_OP_METADATA_INDEX, record)
    data_end_length = 1 + 8 + 4
    return _mcap_end(out, offset + metadata_length + data_end_length, index.getvalue())


class _FlushedMcapStorage(McapWriter):
    """rosbags' MCAP storage, kept a valid MCAP file at every flush.

    Schemas and channels go to the data section at once (rosbags puts them in the first chunk),
    and every chunk is followed by the ``provisional_mcap_tail()``, which the next chunk
    overwrites. Closing writes the full summary over the last provisional tail; that summary is
    always longer than the tail, so no stale byte survives it.
    """

    def add_msgtype(self, connection: Connection) -> None:
        super().add_msgtype(connection)
        self._spill_definitions()

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        super().add_connection(connection, offered_qos_profiles)
        self._spill_definitions()

    def _spill_definitions(self) -> None:
        """Move the pending chunk's schema or channel record to the data section, unless the
        chunk already holds messages (then the record stays before them, in the chunk)."""
        if not self.chunk.msgs:
            self.bio.write(self.chunk.bio.getvalue())
            self.chunk.bio = BytesIO()
            self._end_provisionally()

    def close_chunk(self) -> None:
        super().close_chunk()
        self._end_provisionally()

    def _end_provisionally(self) -> None:
        """Write the provisional tail, hand the file to the OS, and step back over the tail."""
        tail_start = self.bio.tell()
        self.bio.write(provisional_mcap_tail())
        self.bio.flush()
        self.bio.seek(tail_start)

    def flush(self) -> None:
        """Write the pending chunk and sync the file to disk."""
        if self.chunk.msgs:
            self.close_chunk()
        os.fsync(self.bio.fileno())


class _CommittedSqlite3Storage(Sqlite3Writer):
    """rosbags' sqlite3 storage with a commit at every flush (rosbags commits only on close).

    sqlite3's default rollback journal with ``synchronous=FULL`` makes each commit durable.
    """

    def flush(self) -> None:
        """Commit the messages written since the last flush."""
        self.conn.commit()


class DurableWriter(Writer):
    """rosbags' rosbag2 Writer (version 9) whose bag outlives the writer's process.

    ``flush()`` puts every message written so far on disk and rewrites ``metadata.yaml``; the
    bag folder is locked (``lock_bag``) from ``open()`` to ``close()``.
    """

    STORAGE_PLUGINS = {StoragePlugin.SQLITE3: _CommittedSqlite3Storage,
                       StoragePlugin.MCAP: _FlushedMcapStorage}

    def __init__(self, path: Path, storage_plugin: StoragePlugin) -> None:
        super().__init__(path, version=BAG_VERSION, storage_plugin=storage_plugin)
        self._lock_fd: int | None = None

    def open(self) -> None:
        super().open()
        self._lock_fd = lock_bag(self.path)

    def metadata(self) -> dict:
        """The bag's metadata as of the messages written so far."""
        written = self.max_timestamp >= self.min_timestamp
        return bag_metadata(
            self.storage_plugin.name.lower(), self.storage.path.name,
            [c._replace(msgcount=self.counts[c.id]) for c in self.connections],
            self.min_timestamp, self.max_timestamp - self.min_timestamp if written else 0)

    def flush(self) -> None:
        """Make every message written so far survive a crash, and describe them."""
        self.storage.flush()
        write_metadata_yaml(self.path, self.metadata())

    def close(self) -> None:
        try:
            super().close()
        finally:
            self._unlock()

    def abort(self) -> None:
        try:
            super().abort()
        finally:
            self._unlock()

    def _unlock(self) -> None:
        if self._lock_fd is not None:
            unlock_bag(self._lock_fd)
            self._lock_fd = None


class BagWriter:
    """A rosbag2 (version 9) bag written by a thread of its own, flushed every ``flush_period_s``.

    rosbags' sqlite3 storage may only be used from the thread that opened it, and a recorder's
    callbacks run on executor threads, so every write goes through a queue to one thread. That
    thread flushes the bag (``DurableWriter.flush``) once right after opening it, so it is
    readable from the start, then at most ``flush_period_s`` after any message it has taken.
    ``topics`` maps each topic to its ``pkg/msg/Name`` type. Opening errors (an existing
    ``path``, an unknown storage) are raised here, in the caller's thread.
    """

    def __init__(self, path: Path, storage: str, topics: dict[str, str],
                 typestore: Typestore, flush_period_s: float = DEFAULT_FLUSH_PERIOD_S) -> None:
        if storage not in STORAGE_PLUGINS:
            raise ValueError(f'storage: {storage!r} is not one of '
                             f'{", ".join(STORAGE_PLUGINS)}')
        if not flush_period_s > 0:
            raise ValueError(f'flush_period_s: {flush_period_s} s is not positive')
        if path.exists():
            raise FileExistsError(f'output: {path} already exists; bags are never overwritten')
        self.path = path
        self.count = 0
        self._flush_period_s = flush_period_s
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
            writer = DurableWriter(self.path, plugin)
            writer.open()
            connections = {topic: writer.add_connection(topic, msgtype, typestore=typestore)
                           for topic, msgtype in topics.items()}
            writer.flush()
        except BaseException as error:  # reported to the constructor's caller
            self._error = error
            self._opened.set()
            return
        self._opened.set()
        try:
            flushed = 0
            due = time.monotonic() + self._flush_period_s
            while True:
                try:
                    item = self._queue.get(timeout=max(0.0, due - time.monotonic()))
                except queue.Empty:
                    item = ()
                if item is None:
                    break
                if item:
                    topic, timestamp_ns, data = item
                    writer.write(connections[topic], timestamp_ns, data)
                    self.count += 1
                if time.monotonic() >= due:
                    if self.count != flushed:
                        writer.flush()
                        flushed = self.count
                    due = time.monotonic() + self._flush_period_s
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
