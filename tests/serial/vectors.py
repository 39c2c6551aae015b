"""Reader of the shared protocol vectors, firmware/test/vectors.txt."""
from __future__ import annotations

import pathlib
from collections.abc import Iterator

VECTORS = pathlib.Path(__file__).resolve().parents[2] / 'firmware' / 'test' / 'vectors.txt'


def unescape(text: str) -> bytes:
    """C escapes used by the vectors: \\n \\r \\\\ \\xNN."""
    return text.encode('latin-1').decode('unicode_escape').encode('latin-1')


def records() -> Iterator[tuple[int, str, str, str | None]]:
    """(line number, kind, argument, expectation after ' => ' or None)."""
    for number, line in enumerate(VECTORS.read_text().splitlines(), 1):
        if not line or line.startswith('#'):
            continue
        line, _, expect = line.partition(' => ')
        kind, _, arg = line.partition(' ')
        yield number, kind, arg, expect or None
