"""Generate the reduced-model JSON (schema ``worm_sim.reduced_model/1``) from a design file.

The design file (``config/robot.yaml``) holds the bellow and cellular-structure inputs in
SI units; this module runs the bellow shell model, the 2x2 cellular structures and the
13-angle unit-cell study, and writes what the twin loads (docs/contracts.md), with the
design inputs and the calibration it used recorded under ``design``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .bellow import BellowDesign, compliance_m_per_pa, effective_modulus_pa
from .cells import CellDesign, angle_study, solve_cells

SCHEMA = "worm_sim.reduced_model/1"
DESIGN_SCHEMA = "worm_sim.design/1"

_BELLOW_KEYS = {"count", "large_hoop_diameter_m", "small_hoop_diameter_m", "pitch_m", "wall_m",
                "youngs_modulus_pa", "poisson_ratio", "torus_radius_m", "mesh_element_m",
                "pressures_pa", "calibration"}
_CALIB_KEYS = {"mode", "effective_modulus_pa", "reference_elongation_m", "reference_pressure_pa",
               "measured_compliance_m_per_pa"}
_CELL_KEYS = {"cell_width_m", "cell_height_m", "strut_thickness_m", "depth_m", "youngs_modulus_pa",
              "poisson_ratio", "shear", "elements_per_strut", "cs1_angle_deg", "cs2_angle_deg",
              "input_max_m", "input_steps", "study_angles_deg", "study_strain", "calibration"}
_CELL_CALIB_KEYS = {"mode", "reference_input_m", "reference_cs2_angle_deg", "reference_cs2_output_m",
                    "reference_cs1_angle_deg", "reference_cs1_outputs_m"}
CALIBRATION_MODES = ("none", "effective_modulus", "measured_compliance")
CELL_CALIBRATION_MODES = ("none", "paper_output")


def _section(data: dict, name: str, keys: set[str]) -> dict:
    sec = data.get(name)
    if not isinstance(sec, dict):
        raise ValueError(f"{name}: missing or not a mapping")
    unknown, missing = set(sec) - keys, keys - set(sec)
    if unknown:
        raise ValueError(f"{name}.{sorted(unknown)[0]}: unknown key")
    if missing:
        raise ValueError(f"{name}.{sorted(missing)[0]}: missing")
    return sec


def load_design(path: str | Path) -> dict[str, Any]:
    """Read and validate a design file; ValueError names the offending key."""
    return check_design(yaml.safe_load(Path(path).read_text()), str(path))


def check_design(data: Any, source: str = "the design") -> dict[str, Any]:
    """Validate a design's sections (as read from a design file, ``source`` names it);
    returns it. ValueError names the offending key."""
    if not isinstance(data, dict) or data.get("schema") != DESIGN_SCHEMA:
        raise ValueError(f"schema: expected {DESIGN_SCHEMA!r} in {source}")
    b = _section(data, "bellow", _BELLOW_KEYS)
    _section(b, "calibration", _CALIB_KEYS)
    if b["calibration"]["mode"] not in CALIBRATION_MODES:
        raise ValueError(f"bellow.calibration.mode: one of {CALIBRATION_MODES}")
    c = _section(data, "cellular", _CELL_KEYS)
    _section(c, "calibration", _CELL_CALIB_KEYS)
    if c["calibration"]["mode"] not in CELL_CALIBRATION_MODES:
        raise ValueError(f"cellular.calibration.mode: one of {CELL_CALIBRATION_MODES}")
    return data


def bellow_design(b: dict) -> BellowDesign:
    """BellowDesign from the ``bellow`` section."""
    return BellowDesign(float(b["large_hoop_diameter_m"]), float(b["small_hoop_diameter_m"]),
                        float(b["pitch_m"]), float(b["wall_m"]), float(b["youngs_modulus_pa"]),
                        float(b["poisson_ratio"]),
                        None if b["torus_radius_m"] is None else float(b["torus_radius_m"]))


def cell_design(c: dict, angle_deg: float) -> CellDesign:
    """CellDesign at ``angle_deg`` from the ``cellular`` section."""
    return CellDesign(float(angle_deg), float(c["cell_width_m"]), float(c["cell_height_m"]),
                      float(c["strut_thickness_m"]), float(c["depth_m"]),
                      float(c["youngs_modulus_pa"]), float(c["poisson_ratio"]), bool(c["shear"]))


def bellow_reduced(b: dict) -> tuple[dict, dict]:
    """(reduced ``bellow`` entry, calibration record) for the ``bellow`` section."""
    d = bellow_design(b)
    h = float(b["mesh_element_m"])
    raw = compliance_m_per_pa(d, h)
    cal = b["calibration"]
    record: dict[str, Any] = {"mode": cal["mode"], "thin_shell_compliance_m_per_pa": raw}
    if cal["mode"] == "none":
        comp = raw
    elif cal["mode"] == "measured_compliance":
        if cal["measured_compliance_m_per_pa"] is None:
            raise ValueError("bellow.calibration.measured_compliance_m_per_pa: required by the mode")
        comp = float(cal["measured_compliance_m_per_pa"])
    else:
        e_eff = cal["effective_modulus_pa"]
        if e_eff is None:
            target = float(cal["reference_elongation_m"]) / float(cal["reference_pressure_pa"])
            reference = dataclasses.replace(BellowDesign(), poisson_ratio=d.poisson_ratio)
            e_eff = effective_modulus_pa(reference, target, h)
            record["fitted_to"] = {"geometry": "paper", "elongation_m": cal["reference_elongation_m"],
                                   "pressure_pa": cal["reference_pressure_pa"]}
        e_eff = float(e_eff)
        comp = compliance_m_per_pa(dataclasses.replace(d, youngs_modulus_pa=e_eff), h)
        record["effective_modulus_pa"] = e_eff
    record["softening_factor"] = comp / raw
    pressures = [float(p) for p in b["pressures_pa"]]
    entry = {"count": int(b["count"]), "compliance_m_per_pa": comp,
             "curve": {"pressure_pa": pressures, "elongation_m": [comp * p for p in pressures]}}
    return entry, record


def _pad_lifts(c: dict, angle: float, input_m: float, steps: int) -> tuple[np.ndarray, np.ndarray, dict]:
    """(inputs (k,), upward pad displacements (k, 2), record) of the 2x2 at ``angle``."""
    d = cell_design(c, angle)
    r = solve_cells(d, input_m, nx=2, ny=2, n_per_strut=int(c["elements_per_strut"]), steps=steps)
    if not r.converged:
        raise RuntimeError(f"cellular: 2x2 solve at {angle} deg did not converge: {r.reason}")
    record = {"stable": r.stable, "strut_lengths_m": dict(zip(("side", "inclined"), d.lengths_m()))}
    return r.input_m, r.outputs_m, record


def _outputs(name: str, lift: np.ndarray) -> dict[str, np.ndarray]:
    """Contract outputs from upward pad displacements: CS2 toward the ground, CS1 lifts."""
    if name == "cs2":
        return {"output_m": 0.0 - lift.mean(axis=1)}
    return {"output_low_m": lift.min(axis=1), "output_high_m": lift.max(axis=1)}


def cellular_reduced(c: dict) -> tuple[dict, dict, dict]:
    """(``cellular`` entry, ``poisson_fit`` entry, record) for the ``cellular`` section.

    With ``calibration.mode: paper_output`` every output curve is multiplied by a gain
    fitted once on the paper's cells (reference angles, this file's other inputs) so that
    they give the paper's outputs at the reference input; the design's own angles then
    move the outputs through the FE model.  The raw FE curves and the gains are recorded.
    """
    cal = c["calibration"]
    record: dict[str, Any] = {"calibration": {"mode": cal["mode"]}}
    out: dict[str, dict] = {}
    for name in ("cs1", "cs2"):
        angle = float(c[f"{name}_angle_deg"])
        inp, lift, rec = _pad_lifts(c, angle, float(c["input_max_m"]), int(c["input_steps"]))
        raw = _outputs(name, lift)
        gains = {k: 1.0 for k in raw}
        if cal["mode"] == "paper_output":
            ref_angle = float(cal[f"reference_{name}_angle_deg"])
            ref_in = float(cal["reference_input_m"])
            ref_out = _outputs(name, _pad_lifts(c, ref_angle, ref_in, 1)[1][-1:])
            target = ([float(cal["reference_cs2_output_m"])] if name == "cs2"
                      else sorted(float(v) for v in cal["reference_cs1_outputs_m"]))
            for (k, v), t in zip(ref_out.items(), target):
                if not v[0] > 0:
                    raise RuntimeError(f"cellular.calibration: FE {name} output {v[0]} m cannot be scaled")
                gains[k] = t / float(v[0])
        entry: dict[str, Any] = {"angle_deg": angle, "input_m": [float(v) for v in inp]}
        entry.update({k: [float(gains[k] * x) for x in v] for k, v in raw.items()})
        out[name] = entry
        rec["fe_output_at_max_m"] = {k: float(v[-1]) for k, v in raw.items()}
        rec["gain"] = gains
        record[name] = rec
    n = int(c["elements_per_strut"])
    study = angle_study(cell_design(c, 180.0), c["study_angles_deg"], float(c["study_strain"]), n)
    if not study.converged.all():
        bad = study.angles_deg[~study.converged].tolist()
        raise RuntimeError(f"cellular.study_angles_deg: no convergence at {bad}")
    record["study"] = {"angles_deg": study.angles_deg.tolist(), "poisson": study.poisson.tolist()}
    fit = {"slope_per_deg": study.slope_per_deg, "intercept": study.intercept}
    return out, fit, record


def reduce(design_path: str | Path) -> dict:
    """Build the reduced-model dictionary from the design file at ``design_path``."""
    return reduce_design(load_design(design_path))


def reduce_design(data: dict) -> dict:
    """Build the reduced-model dictionary from a validated design (:func:`check_design`)."""
    bellow, bellow_record = bellow_reduced(data["bellow"])
    cellular, fit, cell_record = cellular_reduced(data["cellular"])
    design = {"bellow": data["bellow"], "cellular": data["cellular"],
              "derived": {"bellow_calibration": bellow_record, "cellular": cell_record}}
    model = {"schema": SCHEMA, "source": "fea", "design": design, "bellow": bellow,
             "cellular": cellular, "poisson_fit": fit}
    _check_finite(model)
    return model


def _check_finite(obj: Any, where: str = "") -> None:
    """Refuse to write NaN or infinity anywhere in the model."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            _check_finite(v, f"{where}.{k}" if where else k)
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            _check_finite(v, f"{where}[{i}]")
    elif isinstance(obj, float) and not math.isfinite(obj):
        raise RuntimeError(f"{where}: non-finite value")


def write(model: dict, out: str | Path) -> Path:
    """Write ``model`` as JSON to ``out`` (parents created)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(model, indent=1, default=_np_default) + "\n")
    return out


def _np_default(o: Any) -> Any:
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
