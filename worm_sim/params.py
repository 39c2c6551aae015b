"""Typed, validated scene parameters.

Every parameter is declared once with a unit, a default and a valid range. A scene section
(an effect, or one of the always-present groups ``robot`` and ``gait``) is a
:class:`ParamGroup`; :meth:`ParamGroup.resolve` turns user values (numbers or strings from
``--set key=value``) into a plain ``dict`` of checked values, or raises :class:`SceneError`
naming the offending key.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from pathlib import Path


class SceneError(ValueError):
    """A scene or parameter is invalid. The message names the key (``section.key``)."""


@dataclass(frozen=True)
class Param:
    """One parameter.

    ``kind`` is ``float``, ``int``, ``str`` or ``bool``. ``lo``/``hi`` bound numbers
    (inclusive unless ``lo_open``); ``choices`` restricts strings.
    """

    name: str
    unit: str
    default: object
    doc: str
    kind: type = float
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple = ()

    def coerce(self, key: str, raw: object) -> object:
        """:meth:`convert` ``raw``; a bad value raises SceneError naming ``key`` and the value."""
        try:
            return self.convert(raw)
        except ValueError as exc:
            raise SceneError(f"{key}: {exc}") from None

    def convert(self, raw: object) -> object:
        """``raw`` (a YAML value or a ``--set`` string) as this parameter's type, range-checked.

        Numbers must be finite; an ``int`` (a count) must be a whole number, ``2.5`` is refused
        rather than truncated; ``True``/``False`` are not numbers; a ``str`` parameter takes
        only text. Raises ValueError describing the problem and quoting ``raw``.
        """
        if self.kind is bool:
            value = _to_bool(raw)
        elif self.kind is str:
            if not isinstance(raw, str):
                raise ValueError(f"expected text, got {raw!r}")
            value = raw
        else:
            value = self._number(raw)
        if self.kind in (float, int):
            if self.lo is not None and (value < self.lo or (self.lo_open and value == self.lo)):
                relation = ">" if self.lo_open else ">="
                raise ValueError(f"must be {relation} {self.lo:g} {self.unit}, got {raw!r}")
            if self.hi is not None and value > self.hi:
                raise ValueError(f"must be <= {self.hi:g} {self.unit}, got {raw!r}")
        if self.choices and value not in self.choices:
            raise ValueError(f"must be one of {list(self.choices)}, got {raw!r}")
        return value

    def _number(self, raw: object) -> float | int:
        expected = "an integer" if self.kind is int else "a number"
        if isinstance(raw, bool) or not isinstance(raw, (str, numbers.Real)):
            raise ValueError(f"expected {expected} [{self.unit}], got {raw!r}")
        try:
            value = float(raw.strip() if isinstance(raw, str) else raw)
        except (ValueError, OverflowError):
            raise ValueError(f"expected {expected} [{self.unit}], got {raw!r}") from None
        if not math.isfinite(value):
            raise ValueError(f"must be finite, got {raw!r}")
        if self.kind is float:
            return value
        if not value.is_integer():
            raise ValueError(f"must be a whole number (a count), got {raw!r}")
        return int(raw) if isinstance(raw, numbers.Integral) else int(value)


def _to_bool(raw: object) -> bool:
    if isinstance(raw, bool):
        return raw
    text = str(raw).strip().lower()
    if text in ("1", "true", "yes", "on"):
        return True
    if text in ("0", "false", "no", "off"):
        return False
    raise ValueError(f"expected true or false, got {raw!r}")


@dataclass(frozen=True)
class ParamGroup:
    """The parameters of one scene section, e.g. the ``friction`` effect."""

    section: str
    params: tuple[Param, ...]
    doc: str = ""
    by_name: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "by_name", {p.name: p for p in self.params})

    def resolve(self, values: dict | None) -> dict:
        """Defaults overlaid with ``values``; unknown keys and bad values raise SceneError."""
        values = values or {}
        if not isinstance(values, dict):
            raise SceneError(f"{self.section}: expected a mapping of parameters, got {values!r}")
        out = {p.name: p.default for p in self.params}
        for name, raw in values.items():
            if name not in self.by_name:
                known = ", ".join(sorted(self.by_name))
                raise SceneError(f"{self.section}.{name}: unknown parameter (known: {known})")
            out[name] = self.by_name[name].coerce(f"{self.section}.{name}", raw)
        return out

    def describe(self) -> list[dict]:
        """Rows (key, unit, default, range, doc) for documentation and ``--help``."""
        rows = []
        for p in self.params:
            rng = p.choices or (p.lo, p.hi)
            rows.append({"key": f"{self.section}.{p.name}", "unit": p.unit, "default": p.default,
                         "range": rng, "doc": p.doc})
        return rows


def output_dir(option: str, path: str | Path) -> Path:
    """Create folder ``path`` (and its parents) now, before a long computation writes into it;
    a path that cannot be a folder raises SceneError naming ``option`` and the path."""
    folder = Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SceneError(f"{option}: cannot use {str(path)!r} as an output folder: "
                         f"{exc.strerror or exc}") from None
    return folder
