"""A recorder killed with SIGKILL keeps its bag, and ``worm_bag_repair`` finishes it.

The recorder runs as its own process while the probe publishes ``/worm/gait`` at a steady rate,
each message carrying a counter (``cycle``) and the wall time it was sent (``header.stamp``).
After the SIGKILL, what the bag holds is compared with what was sent: the seconds lost are the
send time of the last message published before the kill minus that of the last one in the bag.
"""
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from worm_msgs.msg import GaitStatus

from rclpy.serialization import serialize_message

from worm_ros.bag import STORAGE_PLUGINS, BagInUseError, BagWriter, DurableWriter, worm_typestore
from worm_ros.bag_repair import main as repair_main
from worm_ros.bag_repair import repair, repair_runs
from worm_ros.qos import RECORD_QOS

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[2]
RATE_HZ = 100.0
MAX_LOSS_S = 1.0
#: Messages sent while the recorder listens before it is killed (3 s at RATE_HZ).
SENT_BEFORE_KILL = 300


class StampedGait:
    """Publishes GaitStatus at ``RATE_HZ`` with an increasing ``cycle`` and the send time."""

    def __init__(self, ros) -> None:
        self._ros = ros
        self._lock = threading.Lock()
        self.sent: list[float] = []  # wall time (s) at which message ``cycle == i`` was sent
        self.listened_from = None  # index of the first message sent while the recorder listened
        self._publisher = ros.probe.create_publisher(GaitStatus, '/worm/gait', RECORD_QOS)
        self._timer = ros.probe.create_timer(1.0 / RATE_HZ, self._publish)

    def _publish(self) -> None:
        with self._lock:
            now_s = time.time()
            msg = GaitStatus(cycle=len(self.sent))
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(time.time_ns(), 10**9)
            if self.listened_from is None and self._publisher.get_subscription_count() > 0:
                self.listened_from = len(self.sent)
            self._publisher.publish(msg)
            self.sent.append(now_s)

    def sent_while_listened(self) -> int:
        with self._lock:
            return 0 if self.listened_from is None else len(self.sent) - self.listened_from

    def stop(self) -> None:
        with self._lock:
            self._timer.cancel()


def stamp_s(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def read_with_anyreader(bag: Path) -> list:
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == '/worm/gait']
        return [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]


def read_with_mcap(bag: Path) -> list:
    [mcap_file] = bag.glob('*.mcap')
    with mcap_file.open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return [msg for _, _, _, msg in reader.iter_decoded_messages(topics=['/worm/gait'])]


def record_and_kill(ros, bag: Path, storage: str, signum: int = signal.SIGKILL) -> float:
    """Record with a recorder process, send it ``signum``; return the send time (s) of the last
    message published before the signal."""
    gait = StampedGait(ros)
    recorder = subprocess.Popen(
        [sys.executable, '-m', 'worm_ros.recorder', '--ros-args',
         '-p', f'output:={bag}', '-p', f'storage:={storage}'],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        ros.wait_for(lambda: gait.sent_while_listened() >= SENT_BEFORE_KILL
                     or recorder.poll() is not None, 60.0,
                     f'{SENT_BEFORE_KILL} messages sent to the recording recorder')
        assert recorder.poll() is None, recorder.stderr.read()
        last_sent_s = time.time()
        os.kill(recorder.pid, signum)
        assert recorder.wait(timeout=10.0) == (-signum if signum == signal.SIGKILL else 0)
    finally:
        gait.stop()
        if recorder.poll() is None:
            recorder.kill()
            recorder.wait(timeout=10.0)
        recorder.stderr.close()
    return max(t for t in gait.sent if t <= last_sent_s)


def assert_kept(messages: list, last_sent_s: float) -> float:
    """The bag's messages are an unbroken run of the counter; return the seconds lost."""
    cycles = [m.cycle for m in messages]
    assert cycles, 'the bag holds no /worm/gait message'
    assert cycles == list(range(cycles[0], cycles[-1] + 1))
    lost_s = last_sent_s - stamp_s(messages[-1])
    assert lost_s <= MAX_LOSS_S, f'{lost_s:.3f} s of messages lost'
    return lost_s


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_sigkilled_recorder_loses_at_most_a_second_and_both_readers_open_the_bag(
        ros, tmp_path, storage):
    bag = tmp_path / 'bag'
    last_sent_s = record_and_kill(ros, bag, storage)

    # Readable as the kill left it ...
    direct = read_with_anyreader(bag)
    lost_s = assert_kept(direct, last_sent_s)
    if storage == 'mcap':
        assert [m.cycle for m in read_with_mcap(bag)] == [m.cycle for m in direct]

    # ... and the repair (what worm_bringup runs over a damaged bag) finishes it without loss.
    report = repair(bag)
    assert report.repaired and report.messages >= len(direct)
    repaired = read_with_anyreader(bag)
    assert [m.cycle for m in repaired[:len(direct)]] == [m.cycle for m in direct]
    assert_kept(repaired, last_sent_s)
    if storage == 'mcap':
        assert [m.cycle for m in read_with_mcap(bag)] == [m.cycle for m in repaired]
    assert not repair(bag).repaired, 'a repaired bag needs no second repair'
    print(f'{storage}: {lost_s:.3f} s lost, {len(direct)} messages kept')


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_sigterm_closes_the_bag_cleanly(ros, tmp_path, storage):
    bag = tmp_path / 'bag'
    last_sent_s = record_and_kill(ros, bag, storage, signal.SIGTERM)
    assert_kept(read_with_anyreader(bag), last_sent_s)
    assert not repair(bag).repaired


# The repair itself, on bags whose crash is simulated by copying the folder while the writer is
# open (the copy is what the disk holds at that instant, with no writer's lock on it).

def gait_bytes(cycle: int) -> bytes:
    return serialize_message(GaitStatus(cycle=cycle))


def open_writer(bag: Path, storage: str):
    writer = DurableWriter(bag, STORAGE_PLUGINS[storage])
    writer.open()
    connection = writer.add_connection('/worm/gait', 'worm_msgs/msg/GaitStatus',
                                       typestore=worm_typestore())
    writer.flush()
    return writer, connection


def write_gait(writer, connection, cycles) -> None:
    for cycle in cycles:
        writer.write(connection, 1_000 + cycle, gait_bytes(cycle))


def test_repair_drops_a_chunk_cut_short_and_keeps_every_whole_one(tmp_path):
    writer, gait = open_writer(tmp_path / 'live', 'mcap')
    try:
        write_gait(writer, gait, range(10))
        writer.flush()
        last_chunk_at = writer.storage.bio.tell()  # where the next chunk overwrites the tail
        write_gait(writer, gait, range(10, 20))
        writer.flush()
        shutil.copytree(tmp_path / 'live', tmp_path / 'bag')
    finally:
        writer.close()
    [mcap_file] = (tmp_path / 'bag').glob('*.mcap')
    os.truncate(mcap_file, last_chunk_at + 40)  # the crash cut the second chunk short

    report = repair(tmp_path / 'bag')
    assert report.repaired and report.messages == 10 and report.dropped_bytes == 40
    assert report.end_ns == 1_009
    assert [m.cycle for m in read_with_anyreader(tmp_path / 'bag')] == list(range(10))
    assert [m.cycle for m in read_with_mcap(tmp_path / 'bag')] == list(range(10))


def test_repair_rolls_back_the_transaction_a_crash_interrupted(tmp_path):
    writer, gait = open_writer(tmp_path / 'live', 'sqlite3')
    try:
        write_gait(writer, gait, range(10))
        writer.flush()
        write_gait(writer, gait, range(10, 15))  # inserted, not committed: a hot journal
        shutil.copytree(tmp_path / 'live', tmp_path / 'bag')
    finally:
        writer.close()
    assert list((tmp_path / 'bag').glob('*.db3-journal'))

    report = repair(tmp_path / 'bag')
    assert report.repaired and report.messages == 10
    assert any('rolled back' in action for action in report.actions)
    assert [m.cycle for m in read_with_anyreader(tmp_path / 'bag')] == list(range(10))


def closed_bag(bag: Path, storage: str, count: int) -> Path:
    writer = BagWriter(bag, storage, {'/worm/gait': 'worm_msgs/msg/GaitStatus'},
                       worm_typestore())
    for cycle in range(count):
        writer.write('/worm/gait', 1_000 + cycle, gait_bytes(cycle))
    writer.close()
    return bag


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_cleanly_closed_bag_is_left_untouched(tmp_path, storage):
    bag = closed_bag(tmp_path / 'bag', storage, 5)
    before = {p.name: p.read_bytes() for p in bag.iterdir()}

    report = repair(bag)
    assert not report.repaired and report.messages == 5 and report.end_ns == 1_004
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_closed_bag_that_lost_its_metadata_yaml_gets_it_back(tmp_path, storage):
    bag = closed_bag(tmp_path / 'bag', storage, 5)
    (bag / 'metadata.yaml').unlink()  # the writer died after closing the storage
    report = repair(bag)
    assert report.repaired and report.actions == ('rewrote metadata.yaml',)
    assert [m.cycle for m in read_with_anyreader(bag)] == list(range(5))


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_bag_being_recorded_is_refused(tmp_path, storage):
    writer = BagWriter(tmp_path / 'bag', storage, {'/worm/gait': 'worm_msgs/msg/GaitStatus'},
                       worm_typestore())
    try:
        with pytest.raises(BagInUseError, match='running recorder'):
            repair(tmp_path / 'bag')
    finally:
        writer.close()
    assert not repair(tmp_path / 'bag').repaired


def test_repair_runs_finishes_damaged_bags_and_names_what_it_cannot(tmp_path, capsys):
    runs = tmp_path / 'runs'
    writer, gait = open_writer(tmp_path / 'live', 'mcap')
    try:
        write_gait(writer, gait, range(3))
        writer.flush()
        shutil.copytree(tmp_path / 'live', runs / 'killed' / 'bag')
    finally:
        writer.close()
    shutil.copytree(tmp_path / 'live', runs / 'closed' / 'bag')
    (runs / 'empty' / 'bag').mkdir(parents=True)

    reports = {r.path.parent.name: r for r in repair_runs(runs)}
    assert set(reports) == {'killed', 'closed', 'empty'}
    assert reports['killed'].repaired and reports['killed'].messages == 3
    assert reports['killed'].dropped_bytes == 0  # it ended in the recorder's provisional tail
    assert not reports['closed'].repaired and not reports['closed'].problem
    assert 'expected one .mcap or .db3 file' in reports['empty'].problem
    assert not repair_runs(runs)[1].repaired  # the killed run's bag is finished now

    assert repair_main([str(runs / 'killed' / 'bag')]) == 0
    assert 'closed cleanly' in capsys.readouterr().out
    assert repair_main([str(runs)]) == 1  # the empty bag folder
    assert repair_main([str(tmp_path / 'nope')]) == 1
    assert 'nope: no such folder' in capsys.readouterr().err
