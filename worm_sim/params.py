"""Typed, validated scene parameters.

Every parameter is declared once with a unit, a default and a valid range. A scene section
(an effect, or one of the always-present groups ``robot`` and ``gait``) is a
:class:`ParamGroup`; :meth:`ParamGroup.resolve` turns user values (numbers or strings from
``--set key=value``) into a plain ``dict`` of checked values, or raises :class:`SceneError`
naming the offending key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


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
        """Convert ``raw`` to this parameter's type and check its range; ``key`` is for errors."""
        try:
            if self.kind is bool:
                value = _to_bool(raw)
            elif self.kind is str:
                value = str(raw)
            elif self.kind is int:
                if isinstance(raw, float) and not raw.is_integer():
                    raise ValueError(raw)
                value = int(float(raw)) if isinstance(raw, str) else int(raw)
            else:
                value = float(raw)
        except (TypeError, ValueError):
            raise SceneError(f"{key}: expected {self.kind.__name__} [{self.unit}], got {raw!r}") from None
        if self.kind in (float, int):
            if not math.isfinite(value):
                raise SceneError(f"{key}: must be finite, got {raw!r}")
            if self.lo is not None and (value < self.lo or (self.lo_open and value == self.lo)):
                relation = ">" if self.lo_open else ">="
                raise SceneError(f"{key}: must be {relation} {self.lo} {self.unit}, got {value}")
            if self.hi is not None and value > self.hi:
                raise SceneError(f"{key}: must be <= {self.hi} {self.unit}, got {value}")
        if self.choices and value not in self.choices:
            raise SceneError(f"{key}: must be one of {list(self.choices)}, got {value!r}")
        return value


def _to_bool(raw: object) -> bool:
    if isinstance(raw, bool):
        return raw
    text = str(raw).strip().lower()
    if text in ("1", "true", "yes", "on"):
        return True
    if text in ("0", "false", "no", "off"):
        return False
    raise ValueError(raw)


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
