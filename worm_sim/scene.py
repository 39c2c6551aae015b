"""Scenes: which effects a simulation uses, and their parameters.

A scene file (``config/scenes/<name>.yaml``) looks like::

    name: flat
    description: the paper's test
    robot: {front_mass_kg: 0.03}        # always present, all keys optional
    gait: {target_pressure_pa: 3000}    # the four-phase sequencer's settings
    effects:                            # only these are built, stepped and imported
      bellows: {}
      pneumatics: {model: dynamic}

Overrides (``--set key=value``) are ``section.key`` strings. Setting a key of an effect the
scene does not list adds that effect with defaults for its other keys. An overlay file (YAML of
``section.key: value``, as ``python -m worm_sim calibrate`` writes) is a set of overrides:
``--set @FILE.yaml``, ``scene_overrides: ['@FILE.yaml']``, or :func:`load_overlay`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from . import gait, robot
from .effects import REGISTRY, effect_params
from .params import SceneError
from .plant import BuildContext, Plant, build_plant  # noqa: F401  (re-exported: scene.build_plant)

#: where scene names are looked up, first match wins; WORM_SIM_SCENES may add a folder
SCENE_DIRS = (Path(__file__).resolve().parent.parent / "config" / "scenes", Path("config") / "scenes")


@dataclass(frozen=True)
class Scene:
    """A validated scene: resolved parameter dicts per section (SI units)."""

    name: str
    description: str
    robot: dict
    gait: dict
    effects: dict          # effect name -> resolved params, in the file's order
    base_dir: Path = field(default=Path("."))

    def to_dict(self) -> dict:
        """Plain-data copy (for JSON reports)."""
        return {"name": self.name, "robot": dict(self.robot), "gait": dict(self.gait),
                "effects": {k: dict(v) for k, v in self.effects.items()}}


def find_scene(name_or_path: str) -> Path:
    """Path of a scene given a file path or a name under the scene folders."""
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or candidate.is_file():
        if not candidate.is_file():
            raise SceneError(f"scene: no such file {name_or_path!r}")
        return candidate
    dirs = ([Path(os.environ["WORM_SIM_SCENES"])] if os.environ.get("WORM_SIM_SCENES") else [])
    for folder in dirs + list(SCENE_DIRS):
        path = folder / f"{name_or_path}.yaml"
        if path.is_file():
            return path
    raise SceneError(f"scene: no scene named {name_or_path!r} (looked in "
                     f"{', '.join(str(d) for d in dirs + list(SCENE_DIRS))})")


def load_overlay(path: str | Path) -> dict:
    """The overrides of an overlay file: a YAML mapping of ``section.key: value``. SceneError
    naming the file and the entry if it is not one (the values are checked by the scene)."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"overlay {path}: cannot read: {exc}") from None
    except yaml.YAMLError as exc:
        raise SceneError(f"overlay {path}: not valid YAML: {exc}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise SceneError(f"overlay {path}: expected a mapping of section.key: value, got {data!r}")
    for key, value in data.items():
        if not isinstance(key, str) or "." not in key:
            raise SceneError(f"overlay {path}: {key!r}: expected section.key")
        if isinstance(value, (dict, list)) or value is None:
            raise SceneError(f"overlay {path}: {key}: expected a value, got {value!r}")
    return dict(data)


def parse_overrides(pairs) -> dict:
    """``["a.b=1", "@overlay.yaml", ...]`` -> ``{"a.b": "1", ...}``, in order (a later entry
    wins); a malformed pair or overlay raises SceneError."""
    out = {}
    for pair in pairs or ():
        if pair.startswith("@"):
            out.update(load_overlay(pair[1:]))
            continue
        key, sep, value = pair.partition("=")
        if not sep or "." not in key:
            raise SceneError(f"--set {pair!r}: expected section.key=value or @overlay.yaml")
        out[key.strip()] = value.strip()
    return out


def load_scene(name_or_path: str, overrides: dict | None = None) -> Scene:
    """Load, override and validate a scene. Raises SceneError naming the bad key."""
    path = find_scene(name_or_path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"scene {path}: cannot read: {exc}") from None
    except yaml.YAMLError as exc:
        raise SceneError(f"scene {path}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise SceneError(f"scene {path}: expected a mapping at the top level, got {data!r}")
    return build_scene(data, overrides, base_dir=path.parent, default_name=path.stem)


TOP_LEVEL_KEYS = ("name", "description", "robot", "gait", "effects")


def build_scene(data: dict, overrides: dict | None = None, base_dir: Path = Path("."),
                default_name: str = "scene") -> Scene:
    """Validate a scene given as data (the YAML's content)."""
    if not isinstance(data, dict):
        raise SceneError(f"scene: expected a mapping at the top level, got {data!r}")
    unknown = sorted(str(key) for key in data if key not in TOP_LEVEL_KEYS)
    if unknown:
        raise SceneError(f"{unknown[0]}: unknown top-level scene key (known: {', '.join(TOP_LEVEL_KEYS)})")
    name = _text(data, "name", default_name)
    description = _text(data, "description", "")
    sections = {section: _mapping(section, data.get(section)) for section in ("robot", "gait")}
    effects_raw = {effect: _mapping(f"effects.{effect}", values)
                   for effect, values in _effect_entries(data.get("effects")).items()}
    for key, value in (overrides or {}).items():
        section, _, param = str(key).partition(".")
        if not param:
            raise SceneError(f"{key}: expected section.key")
        if section in sections:
            sections[section][param] = value
        elif section in REGISTRY:
            effects_raw.setdefault(section, {})[param] = value
        else:
            raise SceneError(f"{key}: unknown section {section!r} "
                             f"(known: robot, gait, {', '.join(REGISTRY)})")
    effects = {effect: effect_params(effect).resolve(values) for effect, values in effects_raw.items()}
    scene = Scene(name, description, robot.PARAMS.resolve(sections["robot"]),
                  gait.PARAMS.resolve(sections["gait"]), effects, base_dir)
    _cross_check(scene)
    return scene


def _text(data: dict, key: str, default: str) -> str:
    value = data.get(key)
    if value is None:
        return default
    if not isinstance(value, str):
        raise SceneError(f"{key}: expected text, got {value!r}")
    return value


def _mapping(where: str, values) -> dict:
    """A section's parameters as a fresh dict; ``None`` (an empty YAML section) is ``{}``."""
    if values is None:
        return {}
    if not isinstance(values, dict):
        raise SceneError(f"{where}: expected a mapping of parameters, got {values!r}")
    return dict(values)


def _effect_entries(raw) -> dict:
    """The ``effects`` section as {name: parameters}; a list names effects with defaults."""
    if raw is None:
        return {}
    if isinstance(raw, list):
        for i, name in enumerate(raw):
            if not isinstance(name, str):
                raise SceneError(f"effects[{i}]: expected an effect name, got {name!r}")
        raw = {name: {} for name in raw}
    if not isinstance(raw, dict):
        raise SceneError(f"effects: expected a mapping of effect name -> parameters, got {raw!r}")
    for name in raw:
        if name not in REGISTRY:
            raise SceneError(f"effects.{name}: unknown effect (known: {', '.join(REGISTRY)})")
    return raw


def _cross_check(scene: Scene) -> None:
    if "bellows" not in scene.effects:
        raise SceneError("effects.bellows: every scene needs the bellows effect")
    target, vent = scene.gait["target_pressure_pa"], scene.gait["vent_pressure_pa"]
    if vent >= target:
        raise SceneError(f"gait.vent_pressure_pa: {vent:g} Pa must be below "
                         f"gait.target_pressure_pa = {target:g} Pa")
    pneu = scene.effects.get("pneumatics")
    if pneu is not None:
        if target > pneu["pump_stall_pa"]:
            raise SceneError(f"gait.target_pressure_pa: {target:g} Pa is above the pump's stall "
                             f"pressure pneumatics.pump_stall_pa = {pneu['pump_stall_pa']:g} Pa")
        supply, lag = pneu["ideal_pressure_pa"], pneu["ideal_time_constant_s"]
        if pneu["model"] == "ideal" and (target > supply or (target == supply and lag > 0)):
            raise SceneError(f"gait.target_pressure_pa: {target:g} Pa cannot be reached by the ideal "
                             f"supply pneumatics.ideal_pressure_pa = {supply:g} Pa (a lag approaches "
                             "its supply pressure only asymptotically)")
    friction = scene.effects.get("friction")
    if friction is not None:
        for surface in ("pad", "casing"):
            mu_s, mu_k = friction[f"mu_static_{surface}"], friction[f"mu_kinetic_{surface}"]
            if mu_k > mu_s:
                raise SceneError(f"friction.mu_kinetic_{surface}: {mu_k:g} must not exceed "
                                 f"friction.mu_static_{surface} = {mu_s:g}")
    if "contact3d" in scene.effects and scene.effects.get("friction", {}).get("model") != "coulomb":
        raise SceneError("effects.contact3d: needs the friction effect with model coulomb")
