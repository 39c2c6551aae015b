"""Design sweeps: many designs through the batch kernel (L0, L1, L2), locally or on a Dask cluster.

A grid file (``config/sweeps/<name>.yaml``)::

    scene: flat                      # the base scene (name or path)
    set: {payload.front_kg: 0.03}    # optional fixed overrides of the base scene
    tier: L2                         # optional: L0, L1 or L2 (default), as ``run --tier``
    cycles: 10                       # gait cycles per design
    control_dt_s: 0.01               # optional, as ``run --control-dt``
    max_step_s: 0.002                # optional, as ``run --max-step`` (default: the tier's)
    increments: 2                    # optional, L1's pressure steps per ramp
    parameters:                      # any section.key of a scene (the keys of --set)
      incline.angle_deg: [0, 5, 10]                      # a list of values
      gait.target_pressure_pa: {start: 2000, stop: 6000, num: 5}   # a linear range, ends included
    sample: {designs: 10000, seed: 1}  # optional: random designs instead of the full grid
    design: ../robot.yaml            # optional: the design file of ``design.*`` keys
                                     # (default: the project's config/robot.yaml)
    outputs: [critical_slope_deg]    # optional: outputs beyond the standard ones

Outputs: every design gets its cycles done, mean displacement per cycle, speed, peak pressure,
stability, fault and warnings. ``critical_slope_deg``, when asked, is each design's steepest
uphill slope it still climbs: bisection on ``incline.angle_deg`` in [0, 60] deg (the effect's
range) to :data:`CRITICAL_SLOPE_TOL_DEG`, every design of the batch at once in the kernel; a
design climbs a slope if its run is stable, without a gait fault, and its mean displacement
per cycle stays above :data:`CLIMB_FRACTION` of its own on level ground (the displacement
falls with the slope and drops to zero or below once a pad slips; the bisection assumes it
crosses that level once). 0 for a design that does not crawl on level ground, 60 for one that
still climbs at 60 deg. The slope is the one ``--set incline.angle_deg=...`` gives; the grid
cannot vary ``incline.angle_deg`` itself. The bisection runs on this machine's kernel, also
with ``--scheduler``.

Keys ``design.<section>.<key>`` (``design.cellular.cs2_angle_deg``, ``design.bellow.wall_m``,
``design.bellow.count``...) are inputs of the design file that ``fea reduce`` reads. When a
grid varies any (or names a ``design``), each distinct design is reduced by the FE once and
cached by its inputs (:mod:`worm_sim.fea.cache`, ``--fea-cache``, default ``OUT/reduced_models``):
a repeated design, in this sweep or a later one, is read back, not solved again. Each design
then runs with its reduced model (``robot.reduced_model``): the model sets the bellows'
count and compliance and the CS outputs, so a grid cannot also vary those scene keys.

Without ``sample`` the designs are the Cartesian product of the parameters' values. With it,
each design draws every parameter independently: uniformly in ``[start, stop]`` for a range
(``num`` is then not given), uniformly among the values of a list; ``seed`` makes it
repeatable. Designs are validated once, for the whole batch, with the scene's own errors.

Results (``--out DIR``): ``designs.csv``, one row per design (its varied parameters, cycles
done, mean displacement per cycle, speed, peak pressure, stable, the reason or the gait fault,
validity warnings); ``cycles.csv``, every cycle of every design; ``summary.json``, the settings,
counts and timing (also printed with ``--json``); ``displacement.png``, the displacement per
cycle against each varied parameter, and ``map.png``, against the first two. Local runs use every core through the
kernel's own threads (numba ``prange``); ``--scheduler ADDRESS`` sends chunks of designs to a
running Dask cluster instead (``dask scheduler``, ``dask worker ADDRESS``), each chunk retried
if its worker dies; the tables are identical either way. Finished chunks are written to
``DIR/chunks`` as they arrive: ``--resume`` after an interrupted sweep (a killed process, a
lost cluster) runs only the chunks still missing.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import numbers
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from . import progress
from .batch import BatchResult, design_batch, run_rows
from .batch.designs import DesignBatch, cycle_reports, gait_fault, unstable_reason, validity_warnings
from .batch.kernel import COLUMNS, RECORD, STATUS, TIERS
from .params import SceneError
from .scene import load_scene
from .tiers import tier_class

GRID_KEYS = ("scene", "set", "tier", "cycles", "control_dt_s", "max_step_s", "increments",
             "parameters", "sample", "design", "outputs")
#: outputs a grid may ask for beyond the standard ones
OUTPUTS = ("critical_slope_deg",)
#: the critical slope's bisection: its bracket [deg] (the incline effect's range), tolerance
#: [deg] and the fraction of a design's level-ground displacement per cycle it must keep
CRITICAL_SLOPE_RANGE_DEG = (0.0, 60.0)
CRITICAL_SLOPE_TOL_DEG = 0.05
CLIMB_FRACTION = 0.01
#: prefix of the grid keys that are inputs of the design file (``fea reduce``)
DESIGN_PREFIX = "design."
DEFAULT_DESIGN = Path(__file__).resolve().parent.parent / "config" / "robot.yaml"
#: designs per chunk: the unit of progress, of a Dask task and of a retry
DEFAULT_CHUNK = 64
_STATUS = {name: i for i, name in enumerate(STATUS)}


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: the designs and how to run them."""

    batch: DesignBatch
    tier: str
    cycles: int
    control_dt_s: float
    max_step_s: float
    increments: int
    source: str
    #: the grid's varied keys (scene and ``design.*`` keys) with one value per design
    inputs: dict
    #: the FE reductions (``designs``, ``solved``, ``cached``, ``folder``, ``wall_time_s``),
    #: ``None`` if the grid has no design inputs
    fea: dict | None = None
    #: the extra outputs asked for (names of :data:`OUTPUTS`)
    outputs: tuple = ()

    @property
    def keys(self) -> list[str]:
        return list(self.inputs)


def _grid_error(where: str, message: str) -> SceneError:
    return SceneError(f"{where}: {message}")


def _number(where: str, value, kind=float, positive=False):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise _grid_error(where, f"expected a finite number, got {value!r}")
    if kind is int and (not float(value).is_integer() or value < 1):
        raise _grid_error(where, f"expected a whole number >= 1, got {value!r}")
    if positive and value <= 0:
        raise _grid_error(where, f"must be > 0, got {value!r}")
    return kind(value)


def _values(where: str, spec, sample: bool):
    """A parameter's values: a list, or (start, stop) for a sampled range, or a linspace."""
    if isinstance(spec, list):
        if not spec:
            raise _grid_error(where, "the list of values is empty")
        return spec
    if not isinstance(spec, dict):
        raise _grid_error(where, f"expected a list of values or {{start, stop, num}}, got {spec!r}")
    allowed = ("start", "stop") if sample else ("start", "stop", "num")
    unknown = sorted(set(spec) - set(allowed))
    if unknown:
        raise _grid_error(f"{where}.{unknown[0]}", f"unknown range key (known: {', '.join(allowed)}"
                          + ("; a sampled range is drawn uniformly, it has no num)" if sample else ")"))
    missing = [k for k in allowed if k not in spec]
    if missing:
        raise _grid_error(f"{where}.{missing[0]}", "missing")
    start, stop = _number(f"{where}.start", spec["start"]), _number(f"{where}.stop", spec["stop"])
    if stop < start:
        raise _grid_error(where, f"stop {stop:g} is below start {start:g}")
    if sample:
        return (start, stop)
    num = _number(f"{where}.num", spec["num"], int)
    if num == 1 and stop != start:
        raise _grid_error(f"{where}.num", "1 value cannot span a range; give start = stop or num >= 2")
    return [float(v) for v in np.linspace(start, stop, num)]


def load_grid(path: str | Path, overrides: dict | None = None, fea_cache: Path | None = None,
              quiet: bool = True) -> Sweep:
    """Read and validate a grid file; ``overrides`` (``--set``) change its base scene. Design
    inputs are reduced by the FE into ``fea_cache`` (default: the user's cache folder), with a
    progress bar unless ``quiet``."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SceneError(f"--grid: cannot read {str(path)!r}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise SceneError(f"--grid {path}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise SceneError(f"--grid {path}: expected a mapping at the top level, got {data!r}")
    unknown = sorted(str(k) for k in data if k not in GRID_KEYS)
    if unknown:
        raise _grid_error(unknown[0], f"unknown grid key (known: {', '.join(GRID_KEYS)})")
    if not isinstance(data.get("scene"), str):
        raise _grid_error("scene", f"expected a scene name or path, got {data.get('scene')!r}")
    fixed = data.get("set") or {}
    if not isinstance(fixed, dict):
        raise _grid_error("set", f"expected a mapping of section.key: value, got {fixed!r}")
    scene_path = Path(data["scene"])
    if scene_path.suffix in (".yaml", ".yml") and not scene_path.is_absolute():
        scene_path = path.parent / scene_path
    scene = load_scene(str(scene_path) if scene_path.suffix else data["scene"],
                       {**{str(k): v for k, v in fixed.items()}, **(overrides or {})})
    tier = data.get("tier", "L2")
    if tier not in TIERS:
        raise _grid_error("tier", f"the batch kernel runs {', '.join(TIERS)}, got {tier!r}")
    cycles = _number("cycles", data.get("cycles", 10), int)
    control_dt = _number("control_dt_s", data.get("control_dt_s", 0.01), positive=True)
    max_step = _number("max_step_s", data.get("max_step_s", tier_class(tier).default_step_s),
                       positive=True)
    increments = _number("increments", data.get("increments", 2), int)
    outputs = data.get("outputs") or []
    if not isinstance(outputs, list) or any(o not in OUTPUTS for o in outputs):
        raise _grid_error("outputs", f"expected a list of {', '.join(OUTPUTS)}, got {outputs!r}")
    params = data.get("parameters")
    if not isinstance(params, dict) or not params:
        raise _grid_error("parameters", f"expected a mapping of section.key: values, got {params!r}")
    sample = data.get("sample")
    if sample is not None:
        if not isinstance(sample, dict) or set(sample) - {"designs", "seed"} or "designs" not in sample:
            raise _grid_error("sample", f"expected {{designs: N, seed: S}}, got {sample!r}")
        n = _number("sample.designs", sample["designs"], int)
        seed = sample.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
            raise _grid_error("sample.seed", f"expected a whole number >= 0, got {seed!r}")
        rng = np.random.default_rng(seed)
    specs = {str(k): _values(f"parameters.{k}", v, sample is not None) for k, v in params.items()}
    base_design = _base_design(path, data)
    for key in specs:
        if key.startswith(DESIGN_PREFIX):
            _design_slot(base_design, key)
    if sample is None:
        product = list(itertools.product(*specs.values()))
        varied = {k: [combo[j] for combo in product] for j, k in enumerate(specs)}
    else:
        varied = {}
        for key, spec in specs.items():
            if isinstance(spec, tuple):
                varied[key] = [float(v) for v in rng.uniform(spec[0], spec[1], n)]
            else:
                varied[key] = [spec[j] for j in rng.integers(0, len(spec), n)]
    inputs = dict(varied)
    fea = None
    if base_design is not None:
        varied, fea = _reduce_designs(base_design, varied, fea_cache, quiet)
    if "critical_slope_deg" in outputs:
        if "incline.angle_deg" in specs:
            raise _grid_error("outputs", "critical_slope_deg finds the slope itself: the grid "
                              "cannot also vary incline.angle_deg")
    try:
        batch = design_batch(scene, varied)
    except SceneError as exc:
        raise SceneError(f"parameters: {exc}") from None
    return Sweep(batch, tier, cycles, control_dt, max_step, increments, str(path), inputs, fea,
                 tuple(dict.fromkeys(outputs)))


def _base_design(grid_path: Path, data: dict) -> dict | None:
    """The base design of a grid with design inputs (``None`` without any)."""
    named = "design" in data
    if not named and not any(str(k).startswith(DESIGN_PREFIX) for k in data["parameters"]):
        return None
    from .fea.reduce import check_design

    source = data.get("design")
    if named and not isinstance(source, str):
        raise _grid_error("design", f"expected the path of a design file, got {source!r}")
    design_path = Path(source) if named else DEFAULT_DESIGN
    if named and not design_path.is_absolute():
        design_path = grid_path.parent / design_path
    try:
        design = yaml.safe_load(design_path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise _grid_error("design", f"cannot read {str(design_path)!r}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise _grid_error("design", f"{design_path} is not valid YAML: {exc}") from None
    try:
        return check_design(design, str(design_path))
    except ValueError as exc:
        raise _grid_error("design", f"{design_path}: {exc}") from None


def _design_slot(design: dict, key: str) -> tuple[dict, str]:
    """(the mapping holding ``key``'s value, its name) in ``design``; a named error if the
    design file has no such key."""
    parts = key[len(DESIGN_PREFIX):].split(".")
    node, where = design, "design"
    for part in parts[:-1]:
        child = node.get(part) if isinstance(node, dict) else None
        if not isinstance(child, dict):
            raise _grid_error(f"parameters.{key}", f"the design has no section {where}.{part} "
                              f"(known: {', '.join(k for k, v in node.items() if isinstance(v, dict))})")
        node, where = child, f"{where}.{part}"
    if parts[-1] not in node or isinstance(node[parts[-1]], dict):
        known = ", ".join(k for k, v in node.items() if not isinstance(v, dict))
        raise _grid_error(f"parameters.{key}", f"unknown key of {where} (known: {known})")
    return node, parts[-1]


def _design_value(key: str, base, value):
    """``value`` checked against the kind of the design file's ``base`` value."""
    if isinstance(base, bool) or isinstance(base, str) or base is None:
        return value
    if isinstance(base, list):
        if not isinstance(value, list):
            raise _grid_error(f"parameters.{key}", f"expected a list, as in the design file, got {value!r}")
        return value
    number = _number(f"parameters.{key}", value)
    if isinstance(base, int):
        if not number.is_integer():
            raise _grid_error(f"parameters.{key}", f"expected a whole number, got {value!r}")
        return int(number)
    return number


#: scene keys a reduced model sets: a grid with design inputs cannot vary them as well
_SET_BY_REDUCED_MODEL = ("robot.reduced_model", "bellows.count", "bellows.compliance_m_per_pa",
                         "cellular.cs2_output_at_max_m", "cellular.cs1_lift_low_at_max_m",
                         "cellular.cs1_lift_high_at_max_m")


def _reduce_designs(base: dict, varied: dict, folder: Path | None, quiet: bool) -> tuple[dict, dict]:
    """Replace the ``design.*`` keys of ``varied`` by ``robot.reduced_model``: one FE reduction
    per distinct design, cached in ``folder``. Returns (the scene keys, the FE's record)."""
    import copy

    from .fea.cache import default_folder, reduced_model

    for key in _SET_BY_REDUCED_MODEL:
        if key in varied:
            raise _grid_error(f"parameters.{key}", "set by the reduced model of each design (vary "
                              "the design file's inputs instead, design.bellow.count...)")
    design_keys = [k for k in varied if k.startswith(DESIGN_PREFIX)]
    n = len(next(iter(varied.values())))
    combos = [tuple(varied[k][i] for k in design_keys) for i in range(n)]
    markers = [json.dumps(c) for c in combos]      # a design's identity (its values may be lists)
    designs = {}                                   # every distinct design, checked before any solve
    for marker, combo in zip(markers, combos):
        if marker in designs:
            continue
        design = copy.deepcopy(base)
        for key, value in zip(design_keys, combo):
            node, name = _design_slot(design, key)
            node[name] = _design_value(key, node[name], value)
        designs[marker] = (combo, design)
    folder = Path(folder) if folder is not None else default_folder()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SceneError(f"--fea-cache: cannot create {str(folder)!r}: {exc.strerror or exc}") from None
    paths, solved, start = {}, 0, time.perf_counter()
    with progress.bar(designs.items(), unit="design", desc="fea reduce", quiet=quiet) as todo:
        for marker, (combo, design) in todo:
            try:
                paths[marker], fresh = reduced_model(design, folder)
            except (ValueError, RuntimeError) as exc:
                text = ", ".join(f"{k}={v!r}" for k, v in zip(design_keys, combo))
                raise SceneError(f"parameters: design ({text}): fea reduce: {exc}") from None
            solved += fresh
    scene_keys = {k: v for k, v in varied.items() if k not in design_keys}
    scene_keys["robot.reduced_model"] = [str(paths[m]) for m in markers]
    record = {"designs": len(designs), "solved": solved, "cached": len(designs) - solved,
              "folder": str(folder), "wall_time_s": time.perf_counter() - start}
    return scene_keys, record


def _chunk_job(rows: np.ndarray, tier: str, cycles: int, control_dt_s: float, max_step_s: float,
               increments: int):
    """One chunk on a Dask worker: the serial kernel in the worker's thread."""
    result = run_rows(rows, cycles, control_dt_s, max_step_s, 1, tier, increments)
    return result.records, result.status


def _fingerprint(rows: np.ndarray, settings: tuple, chunk: int) -> str:
    """What identifies a sweep's chunks on disk: its designs, settings and chunking."""
    digest = hashlib.sha256(np.ascontiguousarray(rows).tobytes())
    digest.update(repr((settings, chunk)).encode())
    return digest.hexdigest()[:16]


class _ChunkStore:
    """Finished chunks as ``<fingerprint>-<first>-<end>.npz`` in a folder, written as they
    arrive (atomically: a killed sweep leaves whole chunks only) and read back on resume."""

    def __init__(self, folder: Path, fingerprint: str, resume: bool) -> None:
        self.folder, self.fingerprint = folder, fingerprint
        folder.mkdir(parents=True, exist_ok=True)
        if not resume:
            for old in folder.glob("*.npz"):
                old.unlink()

    def _path(self, lo: int, hi: int) -> Path:
        return self.folder / f"{self.fingerprint}-{lo}-{hi}.npz"

    def load(self, lo: int, hi: int):
        path = self._path(lo, hi)
        if not path.is_file():
            return None
        with np.load(path) as data:
            return data["records"], data["status"]

    def save(self, lo: int, hi: int, records: np.ndarray, status: np.ndarray) -> None:
        tmp = self.folder / f".{self.fingerprint}-{lo}-{hi}.tmp.npz"
        np.savez(tmp, records=records, status=status)
        tmp.replace(self._path(lo, hi))


def run_sweep(sweep: Sweep, scheduler: str | None = None, threads: int | None = None,
              chunk: int = DEFAULT_CHUNK, quiet: bool = False, store: Path | None = None,
              resume: bool = False) -> tuple[BatchResult, dict]:
    """Run every design; returns the kernel's arrays and timing (``wall_time_s``, ``backend``,
    ``resumed_designs``). With ``store`` (a folder) each finished chunk is written there as it
    arrives; ``resume`` then skips the chunks a previous run of the same sweep finished."""
    rows = sweep.batch.rows
    n = rows.shape[0]
    bounds = [(i, min(i + chunk, n)) for i in range(0, n, chunk)]
    records = np.zeros((n, sweep.cycles, len(RECORD)))
    status = np.zeros((n, len(STATUS)))
    settings = (sweep.tier, sweep.cycles, sweep.control_dt_s, sweep.max_step_s, sweep.increments)
    chunks = _ChunkStore(store, _fingerprint(rows, settings, chunk), resume) if store else None
    resumed = 0
    if chunks and resume:
        todo = []
        for lo, hi in bounds:
            done = chunks.load(lo, hi)
            if done is None:
                todo.append((lo, hi))
            else:
                records[lo:hi], status[lo:hi] = done
                resumed += hi - lo
        bounds = todo

    def finished(lo, hi, part_records, part_status):
        records[lo:hi], status[lo:hi] = part_records, part_status
        if chunks:
            chunks.save(lo, hi, part_records, part_status)
        bar.update(hi - lo)

    start = time.perf_counter()
    with progress.bar(total=n, unit="design", desc="sweep", quiet=quiet) as bar:
        bar.update(resumed)
        if scheduler is None:
            for lo, hi in bounds:
                part = run_rows(rows[lo:hi], sweep.cycles, sweep.control_dt_s, sweep.max_step_s,
                                threads, sweep.tier, sweep.increments)
                finished(lo, hi, part.records, part.status)
            backend = "local"
        else:
            _run_dask(scheduler, rows, bounds, settings, finished)
            backend = f"dask {scheduler}"
    wall = time.perf_counter() - start
    return BatchResult(records, status, wall), {"wall_time_s": wall, "backend": backend,
                                                "resumed_designs": resumed}


def critical_slopes(sweep: Sweep, threads: int | None = None) -> np.ndarray:
    """Each design's critical slope [deg] (see the module doc): bisection of every design at
    once, one kernel run of the whole batch per halving."""
    rows = sweep.batch.rows.copy()
    angle = COLUMNS.index("incline.angle_deg")

    def mean_displacement(angles: np.ndarray) -> np.ndarray:
        rows[:, angle] = angles
        result = run_rows(rows, sweep.cycles, sweep.control_dt_s, sweep.max_step_s, threads,
                          sweep.tier, sweep.increments)
        status = result.status
        done = status[:, _STATUS["cycles_done"]]
        total = result.records[:, :, RECORD.index("displacement_m")].sum(axis=1)
        ok = ((status[:, _STATUS["stable"]] == 1.0) & (status[:, _STATUS["fault_phase"]] == 0.0)
              & (done == sweep.cycles))
        return np.where(ok, total / np.maximum(done, 1.0), -np.inf)

    lo_deg, hi_deg = CRITICAL_SLOPE_RANGE_DEG
    n = rows.shape[0]
    level = mean_displacement(np.full(n, lo_deg))
    floor = CLIMB_FRACTION * level
    lo, hi = np.full(n, lo_deg), np.full(n, hi_deg)
    climbs_top = mean_displacement(hi) > floor
    lo[climbs_top] = hi_deg
    while np.any(hi - lo > CRITICAL_SLOPE_TOL_DEG):
        mid = 0.5 * (lo + hi)
        climbs = mean_displacement(mid) > floor
        lo, hi = np.where(climbs, mid, lo), np.where(climbs, hi, mid)
    return np.where(level > 0.0, lo, 0.0)


def _run_dask(scheduler, rows, bounds, settings, finished) -> None:
    try:
        from dask.distributed import Client, as_completed
    except ImportError as exc:
        raise SceneError(f"--scheduler: needs dask.distributed, which is not installed ({exc}); "
                         "install it with: python -m pip install 'dask[distributed]'") from None
    try:
        client = Client(scheduler, timeout=10, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SceneError(f"--scheduler {scheduler!r}: cannot reach a Dask scheduler ({exc})") from None
    try:
        futures = {client.submit(_chunk_job, rows[lo:hi], *settings, retries=3, pure=False): (lo, hi)
                   for lo, hi in bounds}
        for future in as_completed(futures, loop=client.loop):
            finished(*futures[future], *future.result())
    finally:
        client.close()


def design_rows(sweep: Sweep, result: BatchResult,
                outputs: dict | None = None) -> tuple[list[dict], list[dict]]:
    """(one row per design, one row per cycle of every design) for the tables; ``outputs``
    (name: one value per design) adds the extra outputs asked for."""
    batch, designs, cycles = sweep.batch, [], []
    for i in range(len(batch)):
        status = result.status[i]
        reports = cycle_reports(result.records[i], status)
        total = sum(r["displacement_mm"] for r in reports)
        sim_time = status[_STATUS["sim_time_s"]]
        row = {"design": i, **{k: v[i] for k, v in sweep.inputs.items()}, "cycles": len(reports),
               "mean_displacement_mm": total / len(reports) if reports else 0.0,
               "displacement_mm": total,
               "speed_mm_s": total / sim_time if sim_time > 0 else 0.0,
               "peak_pressure_kpa": max(status[_STATUS["max_pressure_pa"]], 0.0) * 1e-3,
               "stable": bool(status[_STATUS["stable"]]),
               "unstable_reason": unstable_reason(batch.rows[i], status),
               "fault": gait_fault(batch.rows[i], status),
               "warnings": "; ".join(validity_warnings(batch, i, status))}
        row.update({name: float(values[i]) for name, values in (outputs or {}).items()})
        designs.append(row)
        cycles += [{"design": i, **r} for r in reports]
    return designs, cycles


def _write_csv(path: Path, rows: list[dict]) -> None:
    with path.open("w", newline="", encoding="utf-8") as fh:
        if not rows:
            return
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def write_results(sweep: Sweep, result: BatchResult, timing: dict, out_dir: Path,
                  outputs: dict | None = None) -> dict:
    """Write designs.csv, cycles.csv and summary.json into ``out_dir`` (with the extra
    ``outputs``, as for :func:`design_rows`); returns the summary."""
    designs, cycles = design_rows(sweep, result, outputs)
    _write_csv(out_dir / "designs.csv", designs)
    _write_csv(out_dir / "cycles.csv", cycles)
    n = len(designs)
    sim = float(np.sum(result.status[:, _STATUS["sim_time_s"]]))
    moving = [d for d in designs if d["cycles"]]
    best = max(moving, key=lambda d: d["mean_displacement_mm"]) if moving else None
    summary = {
        "grid": sweep.source, "scene": sweep.batch.scene.name, "tier": sweep.tier, "designs": n,
        "parameters": sweep.keys, "cycles": sweep.cycles, "control_dt_s": sweep.control_dt_s,
        "max_step_s": sweep.max_step_s, "increments": sweep.increments, "backend": timing["backend"],
        "wall_time_s": timing["wall_time_s"], "resumed_designs": timing["resumed_designs"],
        "simulated_design_s": sim,
        "design_s_per_wall_s": sim / timing["wall_time_s"] if timing["wall_time_s"] > 0 else math.inf,
        "fea": sweep.fea,
        "unstable": sum(not d["stable"] for d in designs),
        "faulted": sum(bool(d["fault"]) for d in designs),
        "with_warnings": sum(bool(d["warnings"]) for d in designs),
        "best": best,
        "outputs": list(sweep.outputs),
        **{f"{name}_range": [float(np.min(values)), float(np.max(values))]
           for name, values in (outputs or {}).items() if len(values)},
        "files": {name: str(out_dir / name) for name in ("designs.csv", "cycles.csv", "summary.json")},
    }
    summary["files"].update(write_plots(designs, sweep.keys, out_dir))
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return summary


def write_plots(designs: list[dict], keys: list[str], out_dir: Path) -> dict:
    """``displacement.png``: mean displacement per cycle against each varied numeric key
    (every design a point, unstable or faulted ones in grey); ``map.png``: the first two
    numeric keys against each other, coloured by that displacement. Returns {name: path}."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    numeric = [k for k in keys if all(isinstance(d[k], (int, float)) for d in designs)]
    if not numeric:
        return {}
    disp = np.array([d["mean_displacement_mm"] for d in designs])
    ok = np.array([d["stable"] and not d["fault"] for d in designs])
    files = {}
    fig, axes = plt.subplots(1, len(numeric), figsize=(3.6 * len(numeric), 3.2), squeeze=False)
    for ax, key in zip(axes[0], numeric):
        x = np.array([d[key] for d in designs], dtype=float)
        ax.scatter(x[ok], disp[ok], s=6, alpha=0.6)
        ax.scatter(x[~ok], disp[~ok], s=6, color="0.6", label="unstable or faulted")
        ax.set_xlabel(key)
        ax.set_ylabel("mean displacement per cycle [mm]")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    files["displacement.png"] = str(out_dir / "displacement.png")
    fig.savefig(files["displacement.png"], dpi=110)
    plt.close(fig)
    if len(numeric) >= 2:
        kx, ky = numeric[:2]
        fig, ax = plt.subplots(figsize=(5.2, 4.2))
        x = np.array([d[kx] for d in designs], dtype=float)
        y = np.array([d[ky] for d in designs], dtype=float)
        art = ax.scatter(x, y, c=disp, s=18 if len(designs) < 2000 else 4, cmap="viridis")
        fig.colorbar(art, label="mean displacement per cycle [mm]")
        ax.set_xlabel(kx)
        ax.set_ylabel(ky)
        fig.tight_layout()
        files["map.png"] = str(out_dir / "map.png")
        fig.savefig(files["map.png"], dpi=110)
        plt.close(fig)
    return files


def format_summary(summary: dict) -> str:
    lines = [f"sweep {summary['grid']}: {summary['designs']} designs of scene {summary['scene']} "
             f"on {summary['tier']} "
             f"over {', '.join(summary['parameters'])}, {summary['cycles']} cycles each",
             f"{summary['backend']}: {summary['wall_time_s']:.2f} s wall, "
             f"{summary['design_s_per_wall_s']:.0f} simulated design-seconds per wall second",
             f"unstable {summary['unstable']}, gait faults {summary['faulted']}, "
             f"outside validity {summary['with_warnings']}"]
    fea = summary.get("fea")
    if fea:
        lines.append(f"fea reduce: {fea['designs']} distinct designs, {fea['solved']} solved, "
                     f"{fea['cached']} from the cache {fea['folder']} ({fea['wall_time_s']:.1f} s)")
    best = summary["best"]
    if best:
        params = ", ".join(f"{k}={best[k]!r}" for k in summary["parameters"])
        lines.append(f"best: design {best['design']} ({params}): "
                     f"{best['mean_displacement_mm']:.3f} mm per cycle")
    for name in summary.get("outputs", []):
        lo, hi = summary[f"{name}_range"]
        lines.append(f"{name}: {lo:.2f} to {hi:.2f} over the designs (designs.csv)")
    lines.append("tables: " + ", ".join(summary["files"].values()))
    return "\n".join(lines)
