"""Designs as rows of parameters for the batch kernel, validated once for the whole batch.

A batch is a base :class:`~worm_sim.scene.Scene` and, per varied key (``section.key``, the
keys of ``--set``), one raw value per design. Each distinct value is checked by the
parameter's own :class:`~worm_sim.params.Param` (the error names the key and the value, as a
scene's does). The checks that relate keys to one another (the gait's pressures against the
pump, the friction coefficients, the ideal supply) are the scene's own: every distinct
combination of the varied gait, pneumatics and friction values is built once as a scene and a
plant, so a bad design raises exactly the scene's error. No scene is built per design.
"""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from .. import gait, robot
from ..effects import REGISTRY, effect_params
from ..params import SceneError
from ..reduced_model import ReducedModel, interpolate, load_reduced_model
from ..scene import Scene, build_plant, build_scene
from ..tiers.base import BODY_LENGTH_FACTOR, VELOCITY_BOUND_M_S
from ..tiers.dynamic import MIN_STEP_S, PRESSURE_RTOL
from ..validity import parameter_warnings, state_ranges
from .kernel import COLUMNS, FAIL_REASONS, FRICTION_CODES, PNEUMATICS_CODES, RECORD, STATUS, TIERS

#: effects the kernel models (the others are refused, by name)
SUPPORTED_EFFECTS = ("bellows", "cellular", "pneumatics", "friction", "payload", "incline")
_CODES = {"pneumatics.model": PNEUMATICS_CODES, "friction.model": FRICTION_CODES}
_SECTIONS = {"robot": robot.PARAMS, "gait": gait.PARAMS}
_STATUS = {name: i for i, name in enumerate(STATUS)}
_PHASES = ("IDLE", "INFLATING", "ELONGATED", "DEFLATING", "CONTRACTED")
_TIMEOUTS = ("inflate", "elongated", "deflate", "contracted")     # gait.<name>_timeout_s


class DesignBatch:
    """``n`` designs: ``rows`` (n x :data:`~worm_sim.batch.kernel.COLUMNS`), the base scene
    and the varied keys with their checked values (``varied[key][i]`` for design ``i``)."""

    def __init__(self, scene: Scene, rows: np.ndarray, varied: dict[str, list],
                 models: list[ReducedModel | None] | None = None) -> None:
        self.scene, self.rows, self.varied = scene, rows, varied
        #: the reduced model of each design (``None``: the scene's own numbers)
        self.models = models if models is not None else [None] * rows.shape[0]
        index = {c: j for j, c in enumerate(COLUMNS)}
        present = dict.fromkeys(list(scene.effects) + [k.partition(".")[0] for k in varied
                                                       if k.partition(".")[0] in REGISTRY])
        # per effect: its base parameters, the numbers read from the rows (column, is a count)
        # and the varied values that are not numbers (model names)
        self._layout = []
        for name in present:
            base = dict(scene.effects.get(name) or effect_params(name).resolve({}))
            numeric = [(key, index[f"{name}.{key}"], isinstance(value, int) and not isinstance(value, bool))
                       for key, value in base.items() if f"{name}.{key}" in index
                       and f"{name}.{key}" not in _CODES]
            text = [(key, varied[f"{name}.{key}"]) for key in base
                    if f"{name}.{key}" in varied and (f"{name}.{key}" not in index or f"{name}.{key}" in _CODES)]
            self._layout.append((name, base, numeric, text))

    def __len__(self) -> int:
        return self.rows.shape[0]

    def overrides(self, i: int) -> dict:
        """The ``--set`` overrides of design ``i``."""
        return {key: values[i] for key, values in self.varied.items()}

    def scene_of(self, i: int) -> Scene:
        """Design ``i`` as a full scene (for the reference run; the kernel never needs it)."""
        return build_scene(_scene_data(self.scene), self.overrides(i), self.scene.base_dir,
                           self.scene.name)

    def effects_of(self, i: int) -> dict:
        """Resolved effect sections of design ``i`` (no scene or plant built)."""
        row = self.rows[i]
        effects = {}
        for name, base, numeric, text in self._layout:
            params = dict(base)
            for key, j, count in numeric:
                params[key] = int(row[j]) if count else float(row[j])
            for key, values in text:
                params[key] = values[i]
            effects[name] = params
        return effects


def _scene_data(scene: Scene) -> dict:
    data = scene.to_dict()
    data["description"] = scene.description
    return data


def check_supported(scene: Scene) -> None:
    """Refuse a scene the kernel does not model, naming what is unsupported."""
    for name in scene.effects:
        if name not in SUPPORTED_EFFECTS:
            raise SceneError(f"effects.{name}: not supported by the batch kernel (it models "
                             f"{', '.join(SUPPORTED_EFFECTS)}; run this scene with "
                             "'python -m worm_sim run')")


def _group(key: str, section: str):
    if section in _SECTIONS:
        return _SECTIONS[section]
    if section in REGISTRY:
        return effect_params(section)
    raise SceneError(f"{key}: unknown section {section!r} (known: robot, gait, "
                     f"{', '.join(REGISTRY)})")


def design_batch(scene: Scene, varied: dict[str, list] | None = None) -> DesignBatch:
    """The batch of ``scene`` with ``varied`` = {``section.key``: [raw value per design]}
    (every list the same length; no key: one design, the scene itself)."""
    varied = dict(varied or {})
    lengths = {len(v) for v in varied.values()}
    if len(lengths) > 1:
        raise SceneError(f"designs: every varied key needs one value per design, got lengths "
                         f"{sorted(lengths)}")
    n = lengths.pop() if lengths else 1
    if n < 1:
        raise SceneError("designs: at least one design is needed")
    checked: dict[str, list] = {}
    for key, raws in varied.items():
        section, _, name = str(key).partition(".")
        if not name:
            raise SceneError(f"{key}: expected section.key")
        group = _group(key, section)
        if name not in group.by_name:
            group.resolve({name: None})                      # raises the scene's error
        if section in REGISTRY and section not in SUPPORTED_EFFECTS:
            raise SceneError(f"{key}: the {section} effect is not supported by the batch kernel")
        param = group.by_name[name]
        cache: dict = {}
        values = []
        for raw in raws:
            marker = (type(raw), raw)
            if marker not in cache:
                cache[marker] = param.coerce(key, raw)
            values.append(cache[marker])
        checked[key] = values
    check_supported(scene)
    rows = _rows(scene, checked, n)
    models = _apply_reduced_models(scene, rows, checked, n)
    _cross_check(scene, rows, checked)
    return DesignBatch(scene, rows, checked, models)


#: the columns a reduced model sets (it replaces these scene values, as the effects do)
REDUCED_COLUMNS = ("bellows.count", "bellows.compliance_m_per_pa", "cellular.cs2_output_at_max_m",
                   "cellular.cs1_lift_low_at_max_m", "cellular.cs1_lift_high_at_max_m")
_LINEAR_RTOL = 1e-12


def _load_model(scene: Scene, name: str) -> ReducedModel:
    """The reduced model at ``name`` (relative to the scene's folder, as the plant reads it),
    refused by name if the kernel cannot run it as the reference would."""
    path = Path(name)
    model = load_reduced_model(path if path.is_absolute() else scene.base_dir / path)
    curve = model.bellow_curve
    if curve is not None:
        scale = max(abs(y) for y in curve.y)
        if any(abs(y - model.compliance_m_per_pa * x) > _LINEAR_RTOL * scale
               for x, y in zip(curve.x, curve.y)):
            raise SceneError(f"robot.reduced_model {name}: bellow.curve is not compliance_m_per_pa "
                             "times the pressure; the batch kernel models the linear bellows "
                             "(run this design with 'python -m worm_sim run')")
    for label, table in (("cellular.cs2", model.cs2_curve), ("cellular.cs1", model.cs1_low_curve),
                         ("cellular.cs1", model.cs1_high_curve)):
        if table is not None and interpolate(table, 0.0) != 0.0:
            raise SceneError(f"robot.reduced_model {name}: {label} output at zero input is "
                             f"{interpolate(table, 0.0)!r} m, not 0; the batch kernel maps the "
                             "CS input linearly through the rest state")
    return model


def _apply_reduced_models(scene: Scene, rows: np.ndarray, checked: dict, n: int) -> list:
    """Set each design's :data:`REDUCED_COLUMNS` from its reduced model (every distinct file
    read once); returns the model of each design (``None`` where it has none)."""
    names = checked.get("robot.reduced_model") or [scene.robot["reduced_model"]] * n
    loaded: dict[str, ReducedModel | None] = {}
    models = []
    index = {c: j for j, c in enumerate(COLUMNS)}
    input_max = rows[:, index["cellular.input_max_m"]]
    for i, name in enumerate(names):
        if name not in loaded:
            loaded[name] = _load_model(scene, name) if name else None
        model = loaded[name]
        models.append(model)
        if model is None:
            continue
        row = rows[i]
        row[index["bellows.count"]] = model.bellow_count
        row[index["bellows.compliance_m_per_pa"]] = model.compliance_m_per_pa
        # the cellular effect reads its tables at the input, the casing stop; the kernel
        # holds the outputs at the stop (tables start at zero output, checked on load)
        for column, table in (("cellular.cs2_output_at_max_m", model.cs2_curve),
                              ("cellular.cs1_lift_low_at_max_m", model.cs1_low_curve),
                              ("cellular.cs1_lift_high_at_max_m", model.cs1_high_curve)):
            if table is not None:
                row[index[column]] = interpolate(table, float(input_max[i]))
    return models


def _cross_check(scene: Scene, rows: np.ndarray, checked: dict) -> None:
    """The scene's checks between keys, on every design at once (no scene built per design):
    the first design that fails one is built as a scene, which raises the scene's own error.
    Design 0 is always built too, so a check the scene gains later is still applied to it."""
    def col(key):
        return rows[:, COLUMNS.index(key)]
    target, vent = col("gait.target_pressure_pa"), col("gait.vent_pressure_pa")
    model, stall = col("pneumatics.model"), col("pneumatics.pump_stall_pa")
    supply, lag = col("pneumatics.ideal_pressure_pa"), col("pneumatics.ideal_time_constant_s")
    pneumatic = model != PNEUMATICS_CODES["none"]
    ideal = model == PNEUMATICS_CODES["ideal"]
    friction = col("friction.model") != FRICTION_CODES["none"]
    bad = vent >= target
    bad |= pneumatic & ((target > stall) | (supply > stall))
    bad |= ideal & ((target > supply) | ((target == supply) & (lag > 0)))
    for surface in ("pad", "casing"):
        bad |= friction & (col(f"friction.mu_kinetic_{surface}") > col(f"friction.mu_static_{surface}"))
    data = _scene_data(scene)
    failing = np.flatnonzero(bad)
    for i in [0] + [int(j) for j in failing[:1]]:
        overrides = {key: values[i] for key, values in checked.items()}
        try:
            build_plant(build_scene(data, overrides, scene.base_dir, scene.name))
        except (SceneError, ValueError) as exc:
            raise SceneError(f"design {i} ({_describe(overrides)}): {exc}") from None
    if failing.size:                                     # the scene accepted what we refuse
        raise SceneError(f"design {failing[0]}: breaks a relation between its keys "
                         "(worm_sim.batch.designs._cross_check disagrees with the scene)")


def _describe(overrides: dict) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in overrides.items()) or "the base scene"


def _rows(scene: Scene, checked: dict, n: int) -> np.ndarray:
    base = np.empty(len(COLUMNS))
    present = set(scene.effects) | {k.partition(".")[0] for k in checked}
    for j, column in enumerate(COLUMNS):
        section, _, name = column.partition(".")
        if name == "present":
            base[j] = 1.0 if section in present else 0.0
            continue
        values = (getattr(scene, section) if section in _SECTIONS
                  else scene.effects.get(section) or effect_params(section).resolve({}))
        value = values[name]
        if column in _CODES:
            value = _CODES[column][value if section in present else "none"]
        elif section in ("payload", "incline") and section not in present:
            value = 0.0                                      # no added mass, level ground
        base[j] = value
    rows = np.tile(base, (n, 1))
    index = {c: j for j, c in enumerate(COLUMNS)}
    for key, values in checked.items():
        if key in index:
            codes = _CODES.get(key)
            rows[:, index[key]] = [codes[v] for v in values] if codes else values
    return rows


def cycle_reports(records: np.ndarray, status: np.ndarray) -> list[dict]:
    """The kernel's cycles of one design in the units of ``run``'s reports (mm, kPa, s)."""
    out = []
    for c in range(int(status[_STATUS["cycles_done"]])):
        r = dict(zip(RECORD, records[c]))
        out.append({"cycle": c + 1, "displacement_mm": r["displacement_m"] * 1e3,
                    "elongation_mm": r["elongation_m"] * 1e3,
                    "backslip_extension_mm": r["backslip_extension_m"] * 1e3,
                    "backslip_contraction_mm": r["backslip_contraction_m"] * 1e3,
                    "lost_elongation_mm": r["lost_elongation_m"] * 1e3,
                    "peak_pressure_kpa": r["peak_pressure_pa"] * 1e-3,
                    "duration_s": r["duration_s"]})
    return out


def unstable_reason(row: np.ndarray, status: np.ndarray) -> str:
    """The reference tier's reason text for a design the kernel marked unstable ('' if stable)."""
    code = int(status[_STATUS["fail_code"]])
    if not code:
        return ""
    value = status[_STATUS["fail_value"]]
    col = dict(zip(COLUMNS, row))
    model = col["pneumatics.model"]
    limit = (col["gait.target_pressure_pa"] if model == 0.0
             else col["pneumatics.ideal_pressure_pa"] if model == 1.0 else col["pneumatics.pump_stall_pa"])
    text = {
        "accuracy guard": f"accuracy guard: the pressure error stays above {PRESSURE_RTOL:g} of "
                          f"its scale at the smallest step {MIN_STEP_S:g} s",
        "not finite": "state is not finite (NaN or inf)",
        "below vacuum": f"pressure {value:.0f} Pa below vacuum",
        "beyond the pump's reach": f"pressure {value:.0f} Pa beyond the pump's reach ({limit:.0f} Pa)",
        "velocity": f"velocity beyond {VELOCITY_BOUND_M_S} m/s",
        "collapsed": "body length collapsed to zero",
        "too long": f"body length {value:.3f} m beyond {BODY_LENGTH_FACTOR:g} rest lengths",
        "no equilibrium": "no quasi-static equilibrium: gravity along the slope exceeds the friction",
        "no equilibrium sliding": "no quasi-static equilibrium while sliding: the slope exceeds "
                                  "the kinetic friction",
    }[FAIL_REASONS[code]]
    tier = TIERS[int(status[_STATUS["tier"]])]
    return f"{tier} t={status[_STATUS['fail_time_s']]:.4f} s: {text}"


def gait_fault(row: np.ndarray, status: np.ndarray) -> str:
    """The gait's fault text for a design whose phase timed out ('' if none)."""
    phase = int(status[_STATUS["fault_phase"]])
    if not phase:
        return ""
    name = _PHASES[phase]
    timeout = row[COLUMNS.index(f"gait.{_TIMEOUTS[phase - 1]}_timeout_s")]
    return (f"timeout in phase {name} after {timeout:g} s (pressure "
            f"{status[_STATUS['fault_pressure_pa']]:.0f} Pa, elongation "
            f"{status[_STATUS['fault_elongation_m']] * 1e3:.2f} mm)")


def validity_warnings(batch: DesignBatch, i: int, status: np.ndarray) -> list[str]:
    """The validity warnings of design ``i`` (:mod:`worm_sim.validity`): its parameters, and
    the state ranges its run left, with the extreme value reached."""
    row = batch.rows[i]
    col = dict(zip(COLUMNS, row))
    effects = batch.effects_of(i)
    robot_ = dict(batch.scene.robot, **{k.partition(".")[2]: v for k, v in batch.overrides(i).items()
                                       if k.startswith("robot.")})
    gait_ = dict(batch.scene.gait, **{k.partition(".")[2]: v for k, v in batch.overrides(i).items()
                                     if k.startswith("gait.")})
    model = batch.models[i]
    plant = SimpleNamespace(scene=SimpleNamespace(robot=robot_, gait=gait_, effects=effects),
                            bellows=SimpleNamespace(curve=model.bellow_curve if model else None,
                                                    count=int(col["bellows.count"])))
    static = parameter_warnings(plant)
    out = list(static)
    # one monitor per twin, as the runner: L0/L1 have a clock (the closed-loop cycle) and the
    # twin of the per-cycle evaluation; their warnings are joined, duplicates dropped
    for prefix in ("", "cycle_"):
        observed = {("pressure_pa", "hi"): status[_STATUS[f"{prefix}max_pressure_pa"]],
                    ("pressure_pa", "lo"): status[_STATUS[f"{prefix}min_pressure_pa"]],
                    ("elongation_m", "hi"): status[_STATUS[f"{prefix}max_elongation_m"]]}
        for rng in state_ranges(plant):
            hi, lo = observed[(rng.key, "hi")], observed.get((rng.key, "lo"), math.inf)
            if rng.hi is not None and hi > rng.hi:
                out.append(rng.warning(hi, "reached"))
            if rng.lo is not None and lo < rng.lo:
                out.append(rng.warning(lo, "reached"))
    return list(dict.fromkeys(out))
