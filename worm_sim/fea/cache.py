"""Reduced models cached by their inputs: a design is solved by the FE once, then read back.

The key is a SHA-256 of the design (its canonical JSON: sorted keys, the values as given)
and of the FE's own source files, so a changed design or a changed FE model misses the
cache and a repeated design does not. Files are ``<folder>/<key>.json``, the reduced model
``fea reduce`` writes, written atomically (a killed sweep leaves whole files only).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from .reduce import check_design, reduce_design, write

_FEA_SOURCES = sorted(Path(__file__).parent.glob("*.py"))


def default_folder() -> Path:
    """The user's cache folder for reduced models (``$XDG_CACHE_HOME`` or ``~/.cache``)."""
    root = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(root) / "worm_sim" / "reduced_models"


def design_key(design: dict) -> str:
    """The cache key of ``design``: its inputs and the FE code that would solve them."""
    digest = hashlib.sha256(json.dumps(design, sort_keys=True, separators=(",", ":")).encode())
    for source in _FEA_SOURCES:
        digest.update(source.read_bytes())
    return digest.hexdigest()[:24]


def reduced_model(design: dict, folder: Path) -> tuple[Path, bool]:
    """(absolute path of the reduced-model JSON of ``design``, whether the FE solved it now).
    The design is validated first (ValueError names the key); FE failures raise as ``fea
    reduce``'s. The path is absolute: a scene resolves a relative one against its own folder."""
    check_design(design)
    path = Path(folder).resolve() / f"{design_key(design)}.json"
    if path.is_file():
        return path, False
    model = reduce_design(design)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp")
    write(model, tmp)
    tmp.replace(path)
    return path, True
