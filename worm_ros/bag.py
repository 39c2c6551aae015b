"""rosbag2 bags of the worm's topics, written and read with rosbags.

The worm_msgs definitions are registered from the installed ``.msg`` files of the interface
package (the copies of ``msg_defs/msg`` that its build installs), so every bag stores its own
message definitions and standard rosbag2 and MCAP tools can decode it.
"""
from __future__ import annotations

import os
import sys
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


def open_writer(path: Path, storage: str) -> Writer:
    """Open a new rosbag2 (version 9) bag at ``path``, which must not exist yet."""
    try:
        plugin = STORAGE_PLUGINS[storage]
    except KeyError:
        raise ValueError(f'storage: {storage!r} is not one of '
                         f'{", ".join(STORAGE_PLUGINS)}') from None
    if path.exists():
        raise FileExistsError(f'output: {path} already exists; rosbag2 bags are never '
                              'overwritten')
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = Writer(path, version=9, storage_plugin=plugin)
    writer.open()
    return writer
