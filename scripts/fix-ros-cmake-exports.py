"""Point the ROS wheels' exported CMake targets at this venv's Python and numpy headers.

The ros-jazzy-* wheels were built on a machine whose interpreter lived under
``/opt/python/cp312-cp312``; their ``share/*/cmake/*Export.cmake`` files name its include folders,
and CMake's generate step fails on paths that do not exist. This rewrites those two prefixes to
the running interpreter's include folder and the installed numpy's include folder. It is
idempotent: a second run changes nothing.

Usage: .venv/bin/python scripts/fix-ros-cmake-exports.py .venv
"""
import pathlib
import sys
import sysconfig

import numpy

BUILD_PREFIX = '/opt/python/cp312-cp312'
REWRITES = {
    f'{BUILD_PREFIX}/lib/python3.12/site-packages/numpy/_core/include': numpy.get_include(),
    f'{BUILD_PREFIX}/include/python3.12': sysconfig.get_paths()['include'],
}


def main(venv: str) -> int:
    changed = 0
    for path in sorted(pathlib.Path(venv, 'share').glob('*/cmake/*.cmake')):
        text = path.read_text()
        if BUILD_PREFIX not in text:
            continue
        for old, new in REWRITES.items():
            text = text.replace(old, new)
        if BUILD_PREFIX in text:
            raise SystemExit(f'{path}: unexpected path under {BUILD_PREFIX} left after rewriting')
        path.write_text(text)
        changed += 1
    print(f'fix-ros-cmake-exports: rewrote {changed} file(s)')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else '.venv'))
