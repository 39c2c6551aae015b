"""Where the project's configuration lives: installed share folder, or the source tree."""
from __future__ import annotations

import os
from pathlib import Path

SOURCE_CONFIG = Path(__file__).resolve().parent.parent / 'config'


def config_dir() -> Path:
    """``config/`` of the source tree (editable install) or ``share/worm_ros/config``."""
    if SOURCE_CONFIG.is_dir():
        return SOURCE_CONFIG
    for prefix in filter(None, os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)):
        candidate = Path(prefix, 'share', 'worm_ros', 'config')
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError('worm_ros: no config folder in the source tree or AMENT_PREFIX_PATH')


def default_params_file() -> Path:
    """The nodes' parameter file, ``config/worm.yaml``."""
    return config_dir() / 'worm.yaml'
