"""A bag recorded by ``worm_recorder``, read into typed arrays for the twin (no ROS here).

The bag is a rosbag2 folder (MCAP or sqlite3) holding the worm's topics under
``[/<namespace>]/worm/...``. It is read with the pure-Python ``rosbags`` library; the
worm_msgs types are taken from the definitions the bag stores, or else from the ``.msg`` texts
of ``msg_defs/msg`` in this checkout. What calibration uses:

* ``worm/actuator`` (ActuatorCommand): what the pump and valve were commanded, with the time
  of each command and the pump's cut-off pressure (0 in bags older than that field): the
  twin's input;
* ``worm/pump_status`` (PumpStatus): the chamber pressure the valve controller measured
  (``serial`` backend) or read from the twin (``sim``), whether the pump had been cut at its
  target, and the backend's name;
* ``worm/state`` (WormState): elongation and positions. They are measurements only when the
  bag is the twin's own (``sim`` backend); with the ``serial`` backend ``/worm/state`` is the
  shadow twin's prediction and is not read as data;
* ``worm/cycle`` (CycleReport): the per-cycle displacement (from the same states).

Times are the messages' header stamps (the publisher's clock: sim time under a bringup) where
set, else the recorder's reception time, in seconds from the first actuator command.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .vocabulary import Valve

#: the msg_defs of this checkout (used when a bag stores no message definitions)
MSG_DIR = Path(__file__).resolve().parent.parent / "msg_defs" / "msg"
ACTUATOR, PUMP_STATUS, STATE, CYCLE = "worm/actuator", "worm/pump_status", "worm/state", "worm/cycle"
TOPIC_TYPES = {ACTUATOR: "worm_msgs/msg/ActuatorCommand", PUMP_STATUS: "worm_msgs/msg/PumpStatus",
               STATE: "worm_msgs/msg/WormState", CYCLE: "worm_msgs/msg/CycleReport"}
REQUIRED = (ACTUATOR, PUMP_STATUS)


class BagError(ValueError):
    """A bag cannot be used: the message names the file, the topic or the time range."""


@dataclass(frozen=True)
class Recording:
    """The traces of one bag, SI units, times [s] from the first actuator command.

    Empty arrays where the bag has no such messages (or, for positions, where they are not
    measurements: the ``serial`` backend's ``/worm/state`` is the shadow twin's).
    """

    path: Path
    namespace: str                  # "" or "/r1": where the worm's topics live
    backend: str                    # PumpStatus.backend: "sim" or "serial" ("" if unset)
    start_stamp_s: float            # absolute stamp of the first command [s]
    command_time_s: np.ndarray
    pump_duty: np.ndarray           # [1]
    valve: np.ndarray               # worm_sim.vocabulary.Valve codes
    pump_cutoff_pa: np.ndarray      # the plant cuts its pump at this gauge pressure (0: none)
    pressure_time_s: np.ndarray
    pressure_pa: np.ndarray         # gauge
    target_reached: np.ndarray      # PumpStatus.target_reached: the pump was cut at its target
    state_time_s: np.ndarray
    elongation_m: np.ndarray
    front_position_m: np.ndarray
    rear_position_m: np.ndarray
    cycle_end_time_s: np.ndarray
    cycle_duration_s: np.ndarray
    cycle_displacement_m: np.ndarray
    positions_note: str = ""        # why the bag's /worm/state was not used, if it was not

    @property
    def has_positions(self) -> bool:
        return self.state_time_s.size > 0

    @property
    def end_time_s(self) -> float:
        """The last time any trace covers [s]."""
        return float(max(self.command_time_s[-1], self.pressure_time_s[-1],
                         self.state_time_s[-1] if self.has_positions else 0.0))


def worm_typestore():
    """A Jazzy typestore with worm_msgs registered from ``msg_defs/msg`` (the fallback for a bag
    that stores no message definitions, and the types tests write bags with)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(MSG_DIR.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(encoding="utf-8"), f"worm_msgs/msg/{path.stem}"))
    store.register(types)
    return store


def _typestore(connections):
    """The types of ``connections``: the definitions the bag stores, else ``msg_defs``'."""
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    stored = {}
    for c in connections:
        if c.msgdef.format == MessageDefinitionFormat.MSG and c.msgdef.data:
            stored.update(get_types_from_msg(c.msgdef.data, c.msgtype))
    if not stored:
        return worm_typestore()
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register({name: fields for name, fields in stored.items() if name not in store.fielddefs})
    return store


def _bag_folder(path: Path) -> Path:
    if not path.exists():
        raise BagError(f"bag {path}: no such file or folder")
    folder = path if path.is_dir() else path.parent
    if not (folder / "metadata.yaml").is_file():
        raise BagError(f"bag {path}: no metadata.yaml in {folder} (not a rosbag2 folder; a bag a "
                       "killed recorder left is finished by `python -m worm_ros.bag_repair`)")
    return folder


def _stamp(msg, log_time_ns: int) -> float:
    stamp = msg.header.stamp
    return stamp.sec + 1e-9 * stamp.nanosec if (stamp.sec or stamp.nanosec) else 1e-9 * log_time_ns


def _namespace(topic_names, path: Path) -> str:
    spaces = sorted({name[: -len(ACTUATOR)].rstrip("/") for name in topic_names
                     if name.endswith("/" + ACTUATOR)})
    if len(spaces) > 1:
        raise BagError(f"bag {path}: holds the worm's topics of several robots "
                       f"({', '.join(s or '/' for s in spaces)}); record one robot per bag")
    return spaces[0] if spaces else ""


def read_bag(path: str | Path) -> Recording:
    """Read a ``worm_recorder`` bag. Raises :class:`BagError` naming what is missing or broken:
    the file, a required topic (``/worm/actuator``, ``/worm/pump_status``), a topic with no
    message, no INFLATE command, no pressure within the commands' time range, a truncated file."""
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError
    from rosbags.serde import SerdeError
    from rosbags.typesys import TypesysError

    path = Path(path)
    folder = _bag_folder(path)
    messages: dict[str, list] = {topic: [] for topic in TOPIC_TYPES}
    try:
        with Reader(folder) as reader:
            namespace = _namespace([c.topic for c in reader.connections], path)
            wanted = {f"{namespace}/{topic}": topic for topic in TOPIC_TYPES}
            present = {c.topic for c in reader.connections}
            for full in (f"{namespace}/{t}" for t in REQUIRED):
                if full not in present:
                    raise BagError(f"bag {path}: topic {full} is not in the bag (it has: "
                                   f"{', '.join(sorted(present)) or 'no topics'})")
            connections = [c for c in reader.connections if c.topic in wanted]
            store = _typestore(connections)
            for connection, log_time_ns, raw in reader.messages(connections=connections):
                msg = store.deserialize_cdr(raw, connection.msgtype)
                messages[wanted[connection.topic]].append((_stamp(msg, log_time_ns), msg))
    except BagError:
        raise
    except (ReaderError, SerdeError, TypesysError, struct.error, EOFError, OSError, KeyError,
            ValueError, AssertionError, IndexError) as exc:
        raise BagError(f"bag {path}: cannot be read, the file is truncated or corrupt "
                       f"({type(exc).__name__}: {exc}); a bag a killed recorder left is finished "
                       "by `python -m worm_ros.bag_repair`") from None
    return _recording(path, namespace, messages)


def _recording(path: Path, namespace: str, messages: dict) -> Recording:
    for topic in REQUIRED:
        if not messages[topic]:
            raise BagError(f"bag {path}: topic {namespace}/{topic} has no messages")
    commands = sorted(messages[ACTUATOR], key=lambda item: item[0])
    t_cmd = np.array([t for t, _ in commands])
    duty = np.array([float(m.pump_duty) for _, m in commands])
    valve = np.array([int(m.valve) for _, m in commands], dtype=np.int64)
    cutoff = np.array([float(getattr(m, "pump_cutoff_pressure", 0.0)) for _, m in commands])
    bad = np.flatnonzero(~((duty >= 0.0) & (duty <= 1.0)) | ~np.isin(valve, [int(v) for v in Valve])
                         | ~(np.isfinite(cutoff) & (cutoff >= 0.0)))
    if bad.size:
        i = bad[0]
        raise BagError(f"bag {path}: {namespace}/{ACTUATOR} at {t_cmd[i] - t_cmd[0]:.3f} s has "
                       f"pump_duty={duty[i]} valve={valve[i]} pump_cutoff_pressure={cutoff[i]} "
                       "(duty in [0, 1], valve 0 or 1, cut-off >= 0 Pa)")
    t0, t_end = t_cmd[0], t_cmd[-1]
    span = f"between {0.0:.3f} s and {t_end - t0:.3f} s (from the first command, stamp {t0:.3f} s)"
    if not np.any((duty > 0.0) & (valve == Valve.CLOSED)):
        raise BagError(f"bag {path}: no INFLATE in {namespace}/{ACTUATOR} {span}: no command with "
                       "pump_duty > 0 and the valve closed, so the pressure says nothing about the pump")
    status = sorted(messages[PUMP_STATUS], key=lambda item: item[0])
    inside = [(t, m) for t, m in status if t0 <= t <= t_end + 1e-9]
    if len(inside) < 2:
        first, last = status[0][0] - t0, status[-1][0] - t0
        raise BagError(f"bag {path}: {namespace}/{PUMP_STATUS} has {len(inside)} pressure(s) {span}; "
                       f"its messages span {first:.3f} s to {last:.3f} s")
    backend = inside[-1][1].backend
    p_time = np.array([t for t, _ in inside]) - t0
    pressure = np.array([float(m.pressure) for _, m in inside])
    states = [(t, m) for t, m in sorted(messages[STATE], key=lambda item: item[0]) if t0 <= t <= t_end + 1e-9]
    note = ""
    if states and backend == "serial":
        note = (f"{namespace}/{STATE} is the shadow twin's prediction (backend serial), not a "
                "measurement: positions not used")
        states = []
    elif not states:
        note = f"no {namespace}/{STATE} {span}: pressure only"
    cycles = [(t, m) for t, m in sorted(messages[CYCLE], key=lambda item: item[0])
              if t0 <= t - m.duration and t <= t_end + 1e-9] if states else []
    return Recording(
        path=path, namespace=namespace, backend=backend, start_stamp_s=float(t0),
        command_time_s=t_cmd - t0, pump_duty=duty, valve=valve, pump_cutoff_pa=cutoff,
        pressure_time_s=p_time, pressure_pa=pressure,
        target_reached=np.array([bool(getattr(m, "target_reached", False)) for _, m in inside]),
        state_time_s=np.array([t for t, _ in states]) - t0 if states else np.zeros(0),
        elongation_m=np.array([m.elongation for _, m in states]),
        front_position_m=np.array([m.front_position for _, m in states]),
        rear_position_m=np.array([m.rear_position for _, m in states]),
        cycle_end_time_s=np.array([t for t, _ in cycles]) - t0 if cycles else np.zeros(0),
        cycle_duration_s=np.array([m.duration for _, m in cycles]),
        cycle_displacement_m=np.array([m.displacement for _, m in cycles]),
        positions_note=note)
