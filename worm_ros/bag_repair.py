"""worm_bag_repair: finish a bag whose recorder died (SIGKILL, power cut) without closing it.

A bag written by ``worm_ros.bag.DurableWriter`` is readable as a crash leaves it, but it may end
in a record the crash cut short, its ``metadata.yaml`` counts only what the last flush had, and
its storage lacks the copy of the metadata a clean close stores. ``repair`` finishes it:

- MCAP: keeps every complete record of the data section, drops what a crash cut short at its
  end, and ends the file with the rosbag2 Metadata record and a summary pointing at it;
- sqlite3: lets sqlite roll back the transaction the crash interrupted (its hot journal),
  checks the database's integrity and stores the metadata row;

then writes ``metadata.yaml`` from what the storage holds. A bag that was closed cleanly is left
untouched, and a bag whose recorder is alive (its folder lock is held) is refused.

    worm_bag_repair PATH...    (or python -m worm_ros.bag_repair PATH...)

Each PATH is a bag folder, or a runs folder whose ``<run>/bag`` folders are all checked.
"""
from __future__ import annotations

import argparse
import os
import sqlite3
import struct
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml
from rosbags.interfaces import Connection
from rosbags.rosbag2.errors import ReaderError
from rosbags.rosbag2.storage_mcap import McapReader
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

from worm_ros.bag import (BAG_VERSION, MCAP_MAGIC, BagInUseError, bag_metadata,
                          finished_mcap_tail, lock_bag, metadata_text, provisional_mcap_tail,
                          unlock_bag, write_metadata_yaml)

STORAGE_SUFFIXES = {'.mcap': 'mcap', '.db3': 'sqlite3'}
#: Opcodes a writer puts in an MCAP data section (header, schema, channel, message, chunk,
#: message index, attachment, metadata); anything else ends the data section.
MCAP_DATA_OPCODES = frozenset({0x01, 0x03, 0x04, 0x05, 0x06, 0x07, 0x09, 0x0C})
MCAP_FOOTER_SIZE = 1 + 8 + 20  # opcode, length, summary start, summary offset start, CRC
MCAP_RECORD_HEAD = struct.Struct('<BQ')


class BagRepairError(ValueError):
    """The folder is not a bag this module can repair; the message says why."""


@dataclass(frozen=True)
class RepairReport:
    """What ``repair`` found and did to one bag."""

    path: Path
    storage: str
    repaired: bool  # False: the bag was closed cleanly (or refused) and left as it was
    messages: int
    end_ns: int  # receive time of the bag's last message (ns); 0 when there is none
    actions: tuple[str, ...] = ()
    dropped_bytes: int = 0
    problem: str = ''  # why the bag was left alone, for ``repair_runs``

    def __str__(self) -> str:
        if self.problem:
            return f'{self.path}: not repaired: {self.problem}'
        if not self.repaired:
            return f'{self.path}: closed cleanly ({self.storage}, {self.messages} messages)'
        return (f'{self.path}: repaired ({self.storage}, {self.messages} messages): '
                + '; '.join(self.actions))


def storage_file(bag: Path) -> tuple[str, Path]:
    """The storage plugin name and the one storage file of the bag folder ``bag``."""
    if not bag.is_dir():
        raise BagRepairError(f'{bag}: not a bag folder (no such folder)')
    files = [p for p in sorted(bag.iterdir()) if p.suffix in STORAGE_SUFFIXES]
    if len(files) != 1:
        found = ', '.join(p.name for p in files) or 'none'
        raise BagRepairError(f'{bag}: expected one .mcap or .db3 file, found {found}')
    return STORAGE_SUFFIXES[files[0].suffix], files[0]


def _old_digests(bag: Path) -> dict[tuple[str, str], str]:
    """Type hashes by (topic, type) from the bag's last ``metadata.yaml``, if it is readable
    (an MCAP file does not store them)."""
    try:
        info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        return {(t['topic_metadata']['name'], t['topic_metadata']['type']):
                t['topic_metadata'].get('type_description_hash', '')
                for t in info['topics_with_message_count']}
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return {}


def _contents(reader, digests: dict[tuple[str, str], str]
              ) -> tuple[list[Connection], int, int, int]:
    """Connections (with counts and hashes), start, duration (ns) and last message time of an
    opened rosbags storage reader, in the terms ``bag_metadata`` takes."""
    meta = reader.metadata
    connections = [c._replace(digest=c.digest or digests.get((c.topic, c.msgtype), ''))
                   for c in reader.connections]
    if not meta.message_count:
        return connections, meta.start_time, 0, 0
    return connections, meta.start_time, meta.duration - 1, meta.end_time - 1


def _mcap_finished(file: Path) -> bool:
    """Whether the MCAP file ends in a Footer that points at a summary section."""
    with file.open('rb') as stream:
        size = stream.seek(0, 2)
        if size < len(MCAP_MAGIC) + MCAP_FOOTER_SIZE + len(MCAP_MAGIC):
            return False
        stream.seek(size - MCAP_FOOTER_SIZE - len(MCAP_MAGIC))
        tail = stream.read()
    op, length = MCAP_RECORD_HEAD.unpack_from(tail)
    (summary_start,) = struct.unpack_from('<Q', tail, MCAP_RECORD_HEAD.size)
    return (tail.endswith(MCAP_MAGIC) and op == 0x02 and length == 20
            and 0 < summary_start < size)


def _mcap_record_starts(file: Path) -> list[int]:
    """File offsets of the complete data-section records, and the offset just past the last.

    The scan stops at the first record that is not a data-section record (the Data End a
    recorder keeps after its last chunk, or bytes a crash left), or that the file cuts short.
    """
    with file.open('rb') as stream:
        size = stream.seek(0, 2)
        stream.seek(0)
        if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise BagRepairError(f'{file}: not an MCAP file (no MCAP magic at its start)')
        starts = [len(MCAP_MAGIC)]
        while starts[-1] + MCAP_RECORD_HEAD.size <= size:
            stream.seek(starts[-1])
            op, length = MCAP_RECORD_HEAD.unpack(stream.read(MCAP_RECORD_HEAD.size))
            end = starts[-1] + MCAP_RECORD_HEAD.size + length
            if op not in MCAP_DATA_OPCODES or end > size:
                break
            starts.append(end)
    if len(starts) < 2:
        raise BagRepairError(f'{file}: the MCAP header record is missing or cut short')
    return starts


def _end_mcap(file: Path, offset: int, tail: bytes) -> None:
    """Cut ``file`` at ``offset``, append ``tail`` and sync it to disk."""
    with file.open('r+b') as stream:
        stream.truncate(offset)
        stream.seek(offset)
        stream.write(tail)
        stream.flush()
        os.fsync(stream.fileno())


def _repair_mcap(bag: Path, file: Path) -> RepairReport | None:
    if _mcap_finished(file):
        return None
    starts = _mcap_record_starts(file)
    with file.open('rb') as stream:
        stream.seek(starts[-1])
        rest = stream.read(len(provisional_mcap_tail()) + 1)
    # Past the last complete record: the recorder's provisional tail, or what a crash cut short.
    complete_end = starts[-1]
    dropped = 0 if rest == provisional_mcap_tail() else file.stat().st_size - complete_end
    digests = _old_digests(bag)
    # Keep every complete record; should the last complete one still not read (a power cut
    # can leave a record's length written but not all of its bytes), drop records from the end.
    while True:
        keep = starts[-1]
        _end_mcap(file, keep, provisional_mcap_tail())
        reader = McapReader(file)
        try:
            reader.open()
        except (ReaderError, ValueError, struct.error) as error:
            if len(starts) <= 2:
                raise BagRepairError(f'{file}: no readable record after the header '
                                     f'({error})') from None
            starts.pop()
            continue
        try:
            connections, start, duration, end = _contents(reader, digests)
        finally:
            reader.close()
        break
    info = bag_metadata('mcap', file.name, connections, start, duration)
    _end_mcap(file, keep, finished_mcap_tail(keep, metadata_text(info)))
    write_metadata_yaml(bag, info)
    dropped += complete_end - keep  # whole records that did not read
    actions = ((f'dropped {dropped} B that the crash left unfinished',) if dropped else ())
    return RepairReport(bag, 'mcap', True, info['message_count'], end,
                        (*actions, 'ended the MCAP file with its metadata and a footer',
                         'rewrote metadata.yaml'), dropped)


def _repair_sqlite3(bag: Path, file: Path) -> RepairReport | None:
    hot_journal = file.with_name(file.name + '-journal').exists()
    database = sqlite3.connect(file)  # the first read rolls back a hot journal
    try:
        finished = database.execute('SELECT count(*) FROM metadata').fetchone()[0] > 0
        if finished and not hot_journal:
            return None
        (check,) = database.execute('PRAGMA integrity_check').fetchone()
        if check != 'ok':
            raise BagRepairError(f'{file}: sqlite3 integrity check failed: {check}')
        connections, start, duration, end = _read_storage('sqlite3', file, _old_digests(bag))
        info = bag_metadata('sqlite3', file.name, connections, start, duration)
        database.execute('DELETE FROM metadata')
        database.execute('INSERT INTO metadata(metadata_version, metadata) VALUES(?, ?)',
                         (BAG_VERSION, metadata_text(info)))
        database.commit()
    finally:
        database.close()
    write_metadata_yaml(bag, info)
    actions = ('rolled back the transaction the crash interrupted',) if hot_journal else ()
    return RepairReport(bag, 'sqlite3', True, info['message_count'], end,
                        (*actions, 'stored the metadata in the database',
                         'rewrote metadata.yaml'))


def _read_storage(storage: str, file: Path, digests: dict[tuple[str, str], str]):
    """``_contents`` of a finished storage file."""
    reader = (McapReader if storage == 'mcap' else Sqlite3Reader)(file)
    reader.open()
    try:
        return _contents(reader, digests)
    finally:
        reader.close()


def _closed_report(bag: Path, storage: str, file: Path) -> RepairReport:
    """The report on a bag whose storage was closed cleanly, from its ``metadata.yaml``; one
    that is missing (the writer died between the two) is written from the storage."""
    try:
        info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        count = info['message_count']
        end = info['starting_time']['nanoseconds_since_epoch'] + info['duration']['nanoseconds']
        return RepairReport(bag, storage, False, count, end if count else 0)
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        pass
    connections, start, duration, end = _read_storage(storage, file, {})
    info = bag_metadata(storage, file.name, connections, start, duration)
    write_metadata_yaml(bag, info)
    return RepairReport(bag, storage, True, info['message_count'], end, ('rewrote metadata.yaml',))


def repair(path: Path | str) -> RepairReport:
    """Finish the bag folder ``path`` if its writer died; leave a cleanly closed bag as it is.

    Raises ``BagInUseError`` while a recorder writes the bag, and ``BagRepairError`` when the
    folder holds no repairable bag.
    """
    bag = Path(path)
    storage, file = storage_file(bag)
    lock = lock_bag(bag)
    try:
        report = (_repair_mcap if storage == 'mcap' else _repair_sqlite3)(bag, file)
        return report or _closed_report(bag, storage, file)
    finally:
        unlock_bag(lock)


def repair_runs(runs_dir: Path | str) -> list[RepairReport]:
    """Repair every damaged ``<run>/bag`` under ``runs_dir``; return a report per bag checked.

    A bag that cannot be repaired, or is being recorded, gets a report naming the problem
    instead of an exception, so a start-up that calls this is never stopped by an old run.
    """
    reports = []
    for bag in sorted(p for p in Path(runs_dir).glob('*/bag') if p.is_dir()):
        try:
            reports.append(repair(bag))
        except (BagRepairError, BagInUseError, OSError, ReaderError) as error:
            reports.append(RepairReport(bag, '', False, 0, 0, problem=str(error)))
    return reports


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='worm_bag_repair', description='Finish bags whose recorder was killed.')
    parser.add_argument('paths', nargs='+', type=Path,
                        help='bag folder, or runs folder whose <run>/bag folders are checked')
    args = parser.parse_args(argv)
    status = 0
    for path in args.paths:
        if not path.is_dir():
            print(f'worm_bag_repair: {path}: no such folder', file=sys.stderr)
            status = 1
            continue
        is_bag = any(p.suffix in STORAGE_SUFFIXES for p in path.iterdir())
        try:
            reports = [repair(path)] if is_bag else repair_runs(path)
        except (BagRepairError, BagInUseError, ReaderError) as error:
            print(f'worm_bag_repair: {error}', file=sys.stderr)
            status = 1
            continue
        for report in reports:
            print(report)
            status |= bool(report.problem)
    return status


if __name__ == '__main__':
    raise SystemExit(main())
