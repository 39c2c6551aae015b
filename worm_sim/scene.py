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
scene does not list adds that effect with defaults for its other keys.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from . import gait, robot
from .effects import REGISTRY, effect_class, effect_params
from .params import SceneError
from .reduced_model import ReducedModel, load_reduced_model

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


def parse_overrides(pairs) -> dict:
    """``["a.b=1", ...]`` -> ``{"a.b": "1"}``; a malformed pair raises SceneError."""
    out = {}
    for pair in pairs or ():
        key, sep, value = pair.partition("=")
        if not sep or "." not in key:
            raise SceneError(f"--set {pair!r}: expected section.key=value")
        out[key.strip()] = value.strip()
    return out


def load_scene(name_or_path: str, overrides: dict | None = None) -> Scene:
    """Load, override and validate a scene. Raises SceneError naming the bad key."""
    path = find_scene(name_or_path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise SceneError(f"scene {path}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise SceneError(f"scene {path}: expected a mapping at the top level")
    return build_scene(data, overrides, base_dir=path.parent, default_name=path.stem)


def build_scene(data: dict, overrides: dict | None = None, base_dir: Path = Path("."),
                default_name: str = "scene") -> Scene:
    """Validate a scene given as data (the YAML's content)."""
    unknown = set(data) - {"name", "description", "robot", "gait", "effects"}
    if unknown:
        raise SceneError(f"{sorted(unknown)[0]}: unknown top-level scene key "
                         "(known: name, description, robot, gait, effects)")
    raw_effects = data.get("effects") or {}
    if isinstance(raw_effects, list):
        raw_effects = {name: {} for name in raw_effects}
    if not isinstance(raw_effects, dict):
        raise SceneError("effects: expected a mapping of effect name -> parameters")
    sections = {"robot": dict(data.get("robot") or {}), "gait": dict(data.get("gait") or {})}
    effects_raw = {}
    for name, values in raw_effects.items():
        if name not in REGISTRY:
            raise SceneError(f"effects.{name}: unknown effect (known: {', '.join(REGISTRY)})")
        effects_raw[name] = dict(values or {})
    for key, value in (overrides or {}).items():
        section, _, param = key.partition(".")
        if not param:
            raise SceneError(f"{key}: expected section.key")
        if section in sections:
            sections[section][param] = value
        elif section in REGISTRY:
            effects_raw.setdefault(section, {})[param] = value
        else:
            raise SceneError(f"{key}: unknown section {section!r} "
                             f"(known: robot, gait, {', '.join(REGISTRY)})")
    effects = {name: effect_params(name).resolve(values) for name, values in effects_raw.items()}
    scene = Scene(str(data.get("name", default_name)), str(data.get("description", "")),
                  robot.PARAMS.resolve(sections["robot"]), gait.PARAMS.resolve(sections["gait"]),
                  effects, base_dir)
    _cross_check(scene)
    return scene


def _cross_check(scene: Scene) -> None:
    if "bellows" not in scene.effects:
        raise SceneError("effects.bellows: every scene needs the bellows effect")
    target = scene.gait["target_pressure_pa"]
    pneu = scene.effects.get("pneumatics")
    if pneu is not None:
        if target > pneu["pump_stall_pa"]:
            raise SceneError(f"gait.target_pressure_pa: {target} Pa is above the pump's stall "
                             f"pressure pneumatics.pump_stall_pa = {pneu['pump_stall_pa']} Pa")
        supply, lag = pneu["ideal_pressure_pa"], pneu["ideal_time_constant_s"]
        if pneu["model"] == "ideal" and (target > supply or (target == supply and lag > 0)):
            raise SceneError(f"gait.target_pressure_pa: {target} Pa cannot be reached by the ideal "
                             f"supply pneumatics.ideal_pressure_pa = {supply} Pa (a lag approaches "
                             "its supply pressure only asymptotically)")
    if "contact3d" in scene.effects and scene.effects.get("friction", {}).get("model") != "coulomb":
        raise SceneError("effects.contact3d: needs the friction effect with model coulomb")


@dataclass
class Plant:
    """The built effects of a scene (``None`` for an effect the scene does not list)."""

    scene: Scene
    bellows: object
    cellular: object | None
    pneumatics: object | None
    friction: object | None
    contact3d: object | None
    reduced_model: ReducedModel | None
    rest_length: float
    mass_front: float      # [kg] incl. payload
    mass_rear: float
    normal_front: float    # [N] normal load
    normal_rear: float
    along_front: float     # [N] gravity along the crawl direction (negative uphill)
    along_rear: float


@dataclass(frozen=True)
class BuildContext:
    """What every effect constructor may read besides its own parameters."""

    robot: dict
    reduced_model: ReducedModel | None
    bellows_area: float        # [m^2] pressure area of the bellows (the chamber grows with it)


def build_plant(scene: Scene) -> Plant:
    """Construct the effects the scene lists (and only those)."""
    model = None
    if scene.robot["reduced_model"]:
        rm_path = Path(scene.robot["reduced_model"])
        model = load_reduced_model(rm_path if rm_path.is_absolute() else scene.base_dir / rm_path)
    context = BuildContext(scene.robot, model, scene.effects["bellows"]["effective_area_m2"])
    built = {name: effect_class(name)(params, context) for name, params in scene.effects.items()}
    payload, incline = built.get("payload"), built.get("incline")
    angle = incline.angle_rad if incline else 0.0
    g = scene.robot["gravity_m_s2"]
    m_f = scene.robot["front_mass_kg"] + (payload.front_kg if payload else 0.0)
    m_r = scene.robot["rear_mass_kg"] + (payload.rear_kg if payload else 0.0)
    cos_a, sin_a = math.cos(angle), math.sin(angle)
    return Plant(scene, built["bellows"], built.get("cellular"), built.get("pneumatics"),
                 built.get("friction"), built.get("contact3d"), model,
                 scene.robot["rest_length_m"], m_f, m_r, m_f * g * cos_a, m_r * g * cos_a,
                 -m_f * g * sin_a, -m_r * g * sin_a)
