"""Progress bars of the long commands (``bench``, ``fea study``, ``fea bench``, ``sweep``).

One tqdm bar on stderr (count, rate, time left), drawn only when stderr is a terminal: a
command whose stderr goes to a file or a pipe (a test, a CI log) stays quiet, as it does when
asked (``--json``, ``--quiet``). Its output on stdout is never touched, so ``> file`` still
shows the bar on the terminal.
"""

from __future__ import annotations

import sys


def bar(iterable=None, total: int | None = None, desc: str = "", unit: str = "it",
        quiet: bool = False):
    """A tqdm bar over ``iterable`` (or of ``total`` steps, advanced with ``update``), off when
    ``quiet`` or when stderr is not a terminal; use it as a context manager."""
    from tqdm import tqdm

    return tqdm(iterable, total=total, desc=desc, unit=unit, file=sys.stderr,
                dynamic_ncols=True, disable=quiet or not sys.stderr.isatty())
