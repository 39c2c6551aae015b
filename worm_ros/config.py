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


def scene_reference(name_or_path: str) -> str:
    """A scene name as the path of ``<config>/scenes/<name>.yaml`` when that file exists, so
    an installed package finds its scenes; paths and unknown names pass through to worm_sim."""
    if Path(name_or_path).suffix in ('.yaml', '.yml'):
        return name_or_path
    try:
        path = config_dir() / 'scenes' / f'{name_or_path}.yaml'
    except FileNotFoundError:
        return name_or_path
    return str(path) if path.is_file() else name_or_path
