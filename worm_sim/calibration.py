"""Calibration: fit scene parameters so the twin, fed a bag's recorded commands, reproduces
the bag's measurements (``python -m worm_sim calibrate``).

The bag's ``/worm/actuator`` commands are replayed from rest through the twin (:mod:`worm_sim.
batch.replay`) and the predicted traces are compared with what the bag measured (see
:mod:`worm_sim.recording`). Residual groups, each divided by its noise level so the cost is a
chi-square:

* ``pressure``: the chamber pressure at every ``/worm/pump_status`` [Pa], the twin's read as the
  bag's sensor reads it: a serial-backend bag's through the pump board's filter, 3 ms late on a
  ramp (:mod:`worm_sim.sensor`; ``reading_lag_s``), whose counts are the noise;
* ``elongation`` and ``front_displacement`` (the front's travel since the first state) at every
  ``/worm/state``, and ``cycle_displacement`` per ``/worm/cycle`` [m], when the bag's states
  are measurements.

Parameters are fitted as ``theta = x / x_scale`` (``x_scale`` the starting value; the
command delay in units of :data:`DELAY_SCALE_S`) with
``scipy.optimize.least_squares`` (trust-region reflective, within each parameter's valid
range). The Jacobian is central differences of relative step :data:`FD_STEP`, its columns one
batch of perturbed designs in the compiled kernel (the Python tiers for a scene it does not
model). The twin's residuals have small kinks (an end that sticks a step earlier) that can stop
a trust region short of the minimum, so each run is followed by a batch of points along every
singular direction of the Jacobian and restarted from the best (:data:`RESTARTS`).

Identifiability is decided before the fit from the Fisher information ``J^T J`` at the start:
the standard error a parameter would have with the declared noise levels (the start's misfit is
the parameters' error, not noise). The parameter with the largest relative standard error above
``max_relative_error`` is set aside, reported with the parameter it is most correlated with,
and the rest is tested again, so a null-space direction of ``J`` loses exactly one of its
parameters; set-aside parameters keep their scene values and are not written to the overlay.
After the fit: standard errors from ``(J^T J)^-1`` with each group's noise taken as the larger
of its declared level and its residual RMS, or, when larger, from the sandwich estimate that
counts runs of correlated residuals as such (the ADC's counts in a slow leak-down are one error
held for a second, not fifty independent ones), and for a serial bag never below its ADC's resolution: the
widest error of one measurement over the parameter's largest effect on it (:func:`_resolution`);
and the correlations. A parameter whose relative
standard error there still exceeds ``max_relative_error``, or the worse-determined of a pair
correlated at :data:`MAX_CORRELATION` or more (a valley the fit slides along, where both values
are arbitrary but their combination), is set aside the same way and the rest refitted.

The replay's internal step is the tier's unless ``max_step_s`` bounds it: the L2 tier's
stick-slip of bellows held by friction (a leak-down hold, the overshoot after a cut) depends on
it, and a plant integrated at a finer step (the emulated board's 0.1 ms) is matched only at its
step (README, "From the emulated board").

Assumptions: the bag starts with the robot at rest (gauge 0, rest length) at its first
command; measurement errors are stationary (not independent: see the sandwich above); a command
holds until the next.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .params import SceneError
from .recording import Recording
from .scene import Scene, build_scene
from .sensor import COUNT_NOISE_PA, READING_LAG_S
from .vocabulary import Valve

#: what a pressure-only bag identifies, and what positions add
PRESSURE_KEYS = ("pneumatics.pump_free_flow_m3_s", "pneumatics.orifice_diameter_m",
                 "pneumatics.chamber_volume_m3", "pneumatics.leak_m3_per_s_pa")
POSITION_KEYS = ("bellows.compliance_m_per_pa", "friction.mu_static_casing",
                 "friction.mu_kinetic_casing")
#: default pressure noise [Pa]: one count of the board's 10-bit ADC (an MPX5050-class sensor),
#: as a uniform quantisation error
PRESSURE_NOISE_PA = COUNT_NOISE_PA
#: default position noise [m]: a camera tracker's 0.1 mm (assumption)
POSITION_NOISE_M = 1e-4
#: relative standard error above which a parameter is not identifiable from the bag
MAX_RELATIVE_ERROR = 0.1
#: |correlation| at the fit from which two parameters are determined only as a combination:
#: the one with the larger relative standard error is set aside. A pressure-only bag of a
#: chamber whose capacity follows the pressure quasi-statically gives the flows and the rest
#: volume at 0.9999 (the pressure sees only flow / capacity); the twin's bellows dynamics
#: separate them (0.984 for the README's example).
MAX_CORRELATION = 0.995
#: least-squares runs, each from the last one's solution while it lowers the cost by 0.1 %: the
#: twin's residuals have kinks (an end that sticks or slips a step earlier), where a trust
#: region shrinks to nothing before the minimum
RESTARTS = 4
#: the bag's delay from a command's stamp to its effect on the plant (the command's transport,
#: the twin's or the board's tick, the valve's response): fitted unless given, not a scene key
DELAY_KEY = "command_delay_s"
#: the delay's scale [s] in the fit (about a control period) and its largest value [s]
DELAY_SCALE_S, MAX_DELAY_S = 0.01, 0.5
#: relative step of the central-difference Jacobian: well above the twin's small-scale kinks
#: (a stick-slip transition or an accuracy-guard step moves with the parameters, which changes
#: the pressure by a few Pa), well below the curvature of its response
FD_STEP = 0.03
#: after each least-squares run: points tried along each singular direction of the Jacobian,
#: and their span in theta (relative to the starting values) on either side
VALLEY_POINTS, VALLEY_SPAN = 25, 0.5


@dataclass
class CalibrationResult:
    """What :func:`calibrate` found. Values SI, keyed by scene key (``section.key``)."""

    keys: list[str]                       # asked for
    fitted: dict[str, float]
    start: dict[str, float]
    standard_errors: dict[str, float]
    correlations: dict[str, dict[str, float]]
    unidentifiable: dict[str, str]        # key -> why
    rms_before: dict[str, float]          # per residual group, in its unit
    rms_after: dict[str, float]
    units: dict[str, str]
    engine: str                           # "kernel" or "python"
    evaluations: int
    success: bool
    message: str
    notes: list[str] = field(default_factory=list)
    traces: dict = field(default_factory=dict)   # time and pressure traces for the plot

    def overlay(self) -> dict[str, float]:
        """The scene overlay: the fitted scene parameters (not the bag's command delay)."""
        return {k: v for k, v in self.fitted.items() if k != DELAY_KEY}

    def to_dict(self) -> dict:
        return {"keys": self.keys, "fitted": self.fitted, "start": self.start,
                "standard_errors": self.standard_errors,
                "relative_standard_errors": {k: se / abs(self.fitted[k]) if self.fitted[k] else math.inf
                                             for k, se in self.standard_errors.items()},
                "correlations": self.correlations, "unidentifiable": self.unidentifiable,
                "rms_before": self.rms_before, "rms_after": self.rms_after, "units": self.units,
                "engine": self.engine, "evaluations": self.evaluations, "success": self.success,
                "message": self.message, "notes": self.notes}


def default_keys(recording: Recording) -> tuple[str, ...]:
    """The parameters a bag can identify by default: the pneumatics from pressure, and the
    compliance and the casing friction when it has positions."""
    return PRESSURE_KEYS + (POSITION_KEYS if recording.has_positions else ())


def reading_lag_of(recording: Recording) -> float:
    """How late the bag's pressure reads a ramp [s]: the pump board's filter
    (:data:`worm_sim.sensor.READING_LAG_S`) on the serial backend, none from the twin."""
    return READING_LAG_S if recording.backend == "serial" else 0.0


# -- the replay timeline -----------------------------------------------------------------------
@dataclass(frozen=True)
class Timeline:
    """The bag's commands and sample times merged into one replay trace."""

    trace: object                 # worm_sim.batch.replay.Trace
    index: dict                   # sample name -> indices into the trace's samples


def cut_times(recording: Recording) -> np.ndarray:
    """When the plant cut its own pump [s]: in each run of INFLATE commands carrying the same
    cut-off pressure (``pump_cutoff_pa``, its latch), the first sample at or above it, or
    reporting ``target_reached``, ends the rise; the cut is where the rise of the two samples
    before it reaches that sample's pressure (a plant cuts at its first reading at or above the
    cut-off, so above it), or the cut-off if higher, within the last interval.

    The plant cuts on its own pressure, so these are inputs read from the bag, as the commands
    are; replaying the model's own latch instead would make the pump's run, and the residuals,
    jump by an internal step as the parameters change."""
    r = recording
    armed = (r.pump_duty > 0.0) & (r.pump_cutoff_pa > 0.0)
    t, p = r.pressure_time_s, r.pressure_pa
    cuts = []
    i = 0
    while i < armed.size:
        if not armed[i]:
            i += 1
            continue
        j = i
        while j + 1 < armed.size and armed[j + 1] and r.pump_cutoff_pa[j + 1] == r.pump_cutoff_pa[i]:
            j += 1
        end = r.command_time_s[j + 1] if j + 1 < armed.size else math.inf
        target = r.pump_cutoff_pa[i]
        ended = np.flatnonzero((t > r.command_time_s[i]) & (t <= end)
                               & ((p >= target) | r.target_reached))
        if ended.size:
            k = ended[0]
            cut = t[k]
            # the two samples before it, at distinct times (a reading published twice shares
            # its sample's stamp)
            k1 = int(np.searchsorted(t, t[k], side="left")) - 1
            k2 = int(np.searchsorted(t, t[k1], side="left")) - 1 if k1 >= 0 else -1
            if k2 >= 0 and t[k2] >= r.command_time_s[i] and p[k1] > p[k2]:
                rate = (p[k1] - p[k2]) / (t[k1] - t[k2])
                peak = max(target, p[k])        # a plant cuts at a reading above the target
                cut = min(max(t[k1] + (peak - p[k1]) / rate, t[k1]), t[k])
            cuts.append(cut)
        i = j + 1
    return np.array(cuts)


def timeline(recording: Recording, delay_s: float = 0.0) -> Timeline:
    """The replay trace of ``recording`` with every command taking effect ``delay_s`` [s] after
    its stamp: segments between consecutive command, pump-cut (:func:`cut_times`) and sample
    times, each under the command in force at its start (before the first: pump off, venting,
    the state every backend starts in), the pump off from a cut to the next command that is not
    the same INFLATE; samples at every measurement time."""
    from .batch.replay import Trace

    sample_sets = {"pressure": recording.pressure_time_s}
    if recording.has_positions:
        sample_sets["state"] = recording.state_time_s
        if recording.cycle_end_time_s.size:
            sample_sets["cycle_start"] = recording.cycle_end_time_s - recording.cycle_duration_s
            sample_sets["cycle_end"] = recording.cycle_end_time_s
    sampled = np.unique(np.concatenate(list(sample_sets.values())))
    effective = recording.command_time_s + delay_s
    cuts = cut_times(recording)
    times = np.unique(np.concatenate([[0.0], effective, cuts, sampled]))
    held = np.searchsorted(effective, times, side="right") - 1
    previous = np.concatenate([[-1], held[:-1]])
    held_ix = np.maximum(previous, 0)
    duty = np.where(previous >= 0, recording.pump_duty[held_ix], 0.0)
    valve = np.where(previous >= 0, recording.valve[held_ix], int(Valve.VENT))
    # a segment after a cut, still under the INFLATE run that was cut, has the pump off
    starts = np.concatenate([[0.0], times[:-1]])
    last_cut = np.searchsorted(cuts, starts, side="right") - 1
    cut_at = (np.where(last_cut >= 0, cuts[np.maximum(last_cut, 0)], -math.inf) if cuts.size
              else np.full(times.size, -math.inf))
    run_start = _run_start(recording, delay_s)[held_ix]
    duty = np.where((previous >= 0) & (cut_at >= run_start), 0.0, duty)
    trace = Trace(dt_s=np.diff(times, prepend=0.0), pump_duty=duty, valve=valve,
                  sample=np.isin(times, sampled))
    return Timeline(trace, {name: np.searchsorted(sampled, t) for name, t in sample_sets.items()})


def _run_start(recording: Recording, delay_s: float) -> np.ndarray:
    """Per command: the (delayed) time its run of identical cut-off INFLATEs began; inf for a
    command without a cut-off (no cut applies to it)."""
    r = recording
    armed = (r.pump_duty > 0.0) & (r.pump_cutoff_pa > 0.0)
    start = np.full(armed.size, math.inf)
    for i in np.flatnonzero(armed):
        same = i > 0 and armed[i - 1] and r.pump_cutoff_pa[i - 1] == r.pump_cutoff_pa[i]
        start[i] = start[i - 1] if same else r.command_time_s[i] + delay_s
    return start


# -- the model's predictions -------------------------------------------------------------------
class _Model:
    """Residuals of parameter vectors, through the kernel or the Python twin."""

    def __init__(self, scene: Scene, recording: Recording, keys: list[str], tier: str,
                 noise: dict, engine: str, delay_s: float, reading_lag_s: float,
                 max_step_s: float | None) -> None:
        from .batch.replay import replay_rows, replay_twin

        self.scene, self.recording, self.keys, self.tier = scene, recording, keys, tier
        self.scene_keys = [k for k in keys if k != DELAY_KEY]
        self.fixed_delay_s = delay_s
        self.reading_lag_s, self.max_step_s = reading_lag_s, max_step_s
        self._lines: dict[float, Timeline] = {}
        self.start = np.array([delay_s if k == DELAY_KEY else _scene_value(scene, k) for k in keys])
        self.scale = np.array([DELAY_SCALE_S if k == DELAY_KEY else
                               (abs(v) if v else _param(k).default or 1.0)
                               for k, v in zip(keys, self.start)], dtype=float)
        self.engine = _choose_engine(scene, self.scene_keys, tier, engine)
        self._replay_rows, self._replay_twin = replay_rows, replay_twin
        if self.engine == "kernel":
            from .batch.designs import design_batch
            from .batch.kernel import COLUMNS

            self.base_row = design_batch(scene).rows[0].copy()
            self.columns = [COLUMNS.index(k) for k in self.scene_keys]
        self.rest = scene.robot["rest_length_m"]
        self.groups = self._groups(noise)
        self.evaluations = 0

    def _groups(self, noise: dict) -> dict:
        """name -> (measured array, noise level, unit)."""
        r = self.recording
        groups = {"pressure": (r.pressure_pa, noise["pressure"], "Pa")}
        if r.has_positions:
            groups["elongation"] = (r.elongation_m, noise["position"], "m")
            groups["front_displacement"] = (r.front_position_m - r.front_position_m[0],
                                            noise["position"], "m")
            if r.cycle_end_time_s.size:
                groups["cycle_displacement"] = (r.cycle_displacement_m, noise["position"], "m")
        return groups

    def values(self, theta: np.ndarray) -> np.ndarray:
        return self.scale * theta

    def line(self, delay_s: float) -> Timeline:
        if delay_s not in self._lines:
            self._lines[delay_s] = timeline(self.recording, delay_s)
        return self._lines[delay_s]

    def split(self, theta: np.ndarray) -> tuple[dict, float]:
        """({scene key: value}, command delay [s]) of one parameter vector."""
        values = dict(zip(self.keys, self.values(theta)))
        delay = values.pop(DELAY_KEY, self.fixed_delay_s)
        return values, float(delay)

    def predict(self, thetas: np.ndarray) -> list[dict]:
        """Predicted traces of each parameter vector (row of ``thetas``); the designs of one
        delay replay in one batch."""
        self.evaluations += len(thetas)
        split = [self.split(theta) for theta in thetas]
        out: list = [None] * len(thetas)
        for delay in dict.fromkeys(d for _, d in split):
            members = [i for i, (_, d) in enumerate(split) if d == delay]
            line = self.line(delay)
            if self.engine == "kernel":
                rows = np.repeat(self.base_row[None, :], len(members), axis=0)
                rows[:, self.columns] = [[split[i][0][k] for k in self.scene_keys] for i in members]
                samples, stable = self._replay_rows(rows, line.trace, self.tier, self.max_step_s,
                                                    self.reading_lag_s)
            else:
                runs = [self._replay_twin(with_values(self.scene, split[i][0]), line.trace,
                                          self.tier, self.max_step_s, self.reading_lag_s)
                        for i in members]
                samples = [s for s, _ in runs]
                stable = [ok for _, ok in runs]
            for i, sample, ok in zip(members, samples, stable):
                out[i] = self._traces(sample, line) if ok else None
        return out

    def _traces(self, samples: np.ndarray, line: Timeline) -> dict:
        ix = line.index
        p, xf, xr = samples[:, 0], samples[:, 1], samples[:, 2]
        out = {"pressure": p[ix["pressure"]]}
        if "state" in ix:
            state = ix["state"]
            out["elongation"] = xf[state] - xr[state] - self.rest
            out["front_displacement"] = xf[state] - xf[state[0]]
            if "cycle_end" in ix:
                out["cycle_displacement"] = xf[ix["cycle_end"]] - xf[ix["cycle_start"]]
        return out

    def residual(self, traces: dict | None) -> np.ndarray:
        """Stacked residuals, each group over its declared noise."""
        if traces is None:
            raise SceneError("calibrate: the twin went unstable replaying the bag at parameters "
                             "the fit tried; narrow --params or start from a closer --scene")
        parts = []
        for name, (measured, sigma, _) in self.groups.items():
            parts.append((traces[name] - measured) / sigma)
        return np.concatenate(parts)

    def blocks(self) -> list[slice]:
        """Where each residual group lies in :meth:`residual`'s stack (its samples in time
        order)."""
        ends = np.cumsum([measured.size for measured, _, _ in self.groups.values()])
        return [slice(int(a), int(b)) for a, b in zip(np.concatenate([[0], ends[:-1]]), ends)]

    def rms(self, traces: dict) -> dict:
        return {name: float(np.sqrt(np.mean((traces[name] - measured) ** 2)))
                for name, (measured, _, _) in self.groups.items()}


def _param(key: str):
    from . import gait, robot
    from .effects import effect_params

    section, _, name = key.partition(".")
    group = {"robot": robot.PARAMS, "gait": gait.PARAMS}.get(section) or effect_params(section)
    return group.by_name[name]


def _scene_value(scene: Scene, key: str):
    section, _, name = key.partition(".")
    if section in ("robot", "gait"):
        return getattr(scene, section)[name]
    return scene.effects[section][name]


def check_keys(scene: Scene, keys) -> list[str]:
    """The fit's keys, each a numeric parameter of an effect the scene lists; SceneError naming
    a bad one."""
    from .effects import REGISTRY

    out = []
    for key in keys:
        section, _, name = key.partition(".")
        if not name:
            raise SceneError(f"--params {key!r}: expected section.key")
        if section not in ("robot", "gait") and section not in REGISTRY:
            raise SceneError(f"--params {key}: unknown section {section!r}")
        if section not in ("robot", "gait") and section not in scene.effects:
            raise SceneError(f"--params {key}: the scene {scene.name!r} has no {section} effect "
                             f"(it has {', '.join(scene.effects)})")
        group_values = getattr(scene, section) if section in ("robot", "gait") else scene.effects[section]
        if name not in group_values:
            raise SceneError(f"--params {key}: unknown parameter (known: {', '.join(sorted(group_values))})")
        if _param(key).kind is not float:
            raise SceneError(f"--params {key}: only real-valued parameters can be fitted "
                             f"({_param(key).kind.__name__})")
        if key in out:
            raise SceneError(f"--params {key}: given twice")
        out.append(key)
    if not out:
        raise SceneError("--params: no parameter to fit")
    if scene.robot["reduced_model"]:
        from .batch.designs import REDUCED_COLUMNS

        clash = [k for k in out if k in REDUCED_COLUMNS]
        if clash:
            raise SceneError(f"--params {clash[0]}: the scene's reduced model "
                             f"({scene.robot['reduced_model']}) sets it")
    return out


def _choose_engine(scene: Scene, keys, tier: str, engine: str) -> str:
    if engine not in ("auto", "kernel", "python"):
        raise ValueError(f"engine: expected auto, kernel or python, got {engine!r}")
    if engine == "python":
        return "python"
    from .batch.designs import check_supported
    from .batch.kernel import COLUMNS, TIERS

    try:
        check_supported(scene)
        supported = tier in TIERS and all(k in COLUMNS for k in keys)
        if supported and scene.robot["reduced_model"]:
            from .batch.designs import design_batch
            design_batch(scene)                     # refuses a nonlinear bellow curve by name
    except SceneError:
        supported = False
    if engine == "kernel" and not supported:
        raise SceneError(f"engine kernel: the batch kernel cannot replay scene {scene.name!r} "
                         f"on tier {tier} with {', '.join(keys)}")
    return "kernel" if supported else "python"


def with_values(scene: Scene, values: dict) -> Scene:
    """``scene`` with parameters ``values`` ({section.key: value}) set and validated."""
    data = scene.to_dict()
    data["description"] = scene.description
    return build_scene(data, {k: float(v) for k, v in values.items()}, scene.base_dir, scene.name)


# -- the fit -----------------------------------------------------------------------------------
def _jacobian(model: _Model, theta: np.ndarray, lo: np.ndarray, hi: np.ndarray
              ) -> tuple[np.ndarray, dict]:
    """(J, traces at theta): central differences of step :data:`FD_STEP` (one-sided at a
    bound), the base and every column's two designs in one batch."""
    n = theta.size
    size = FD_STEP * np.maximum(np.abs(theta), 1.0)       # the delay starts at 0
    up = np.minimum(theta + size, hi) - theta
    down = theta - np.maximum(theta - size, lo)
    thetas = np.repeat(theta[None, :], 2 * n + 1, axis=0)
    thetas[1:n + 1][np.arange(n), np.arange(n)] += up
    thetas[n + 1:][np.arange(n), np.arange(n)] -= down
    traces = model.predict(thetas)
    plus = [model.residual(traces[1 + j]) for j in range(n)]
    minus = [model.residual(traces[1 + n + j]) for j in range(n)]
    jac = np.column_stack([(plus[j] - minus[j]) / (up[j] + down[j]) for j in range(n)])
    return jac, traces[0]


def _standard_errors(jac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(relative standard errors in theta, correlation matrix) from a weighted Jacobian."""
    u, sv, vt = np.linalg.svd(jac, full_matrices=False)
    tiny = sv <= sv.max() * 1e-10 if sv.size and sv.max() > 0 else np.ones_like(sv, dtype=bool)
    inv = np.where(tiny, 0.0, 1.0 / np.where(tiny, 1.0, sv) ** 2)
    cov = (vt.T * inv) @ vt
    se = np.sqrt(np.diag(cov))
    null = np.abs(vt[tiny]).max(axis=0) > 1e-6 if tiny.any() else np.zeros(sv.size, dtype=bool)
    se = np.where(null | (np.linalg.norm(jac, axis=0) == 0.0), np.inf, se)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.sqrt(np.outer(np.diag(cov), np.diag(cov)))
    return se, np.nan_to_num(corr, nan=0.0)


def _correlated_standard_errors(jac: np.ndarray, residual: np.ndarray, blocks: list[slice]
                                ) -> np.ndarray:
    """Relative standard errors in theta from the sandwich ``B^-1 M B^-1`` (``B = J^T J``)
    whose middle ``M`` sums the scores ``J_i r_i`` with their neighbours' in each block of
    consecutive samples (one residual group, in time order), Bartlett-weighted out to the
    residuals' correlation length (:func:`_correlation_length`): errors that persist over many
    samples (the reading's counts in a slow leak-down, a misfit of the twin) count for what they
    are, not as independent noise. ``jac`` and ``residual`` weighted alike."""
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    tiny = sv <= sv.max() * 1e-10 if sv.size and sv.max() > 0 else np.ones_like(sv, dtype=bool)
    bread = (vt.T * np.where(tiny, 0.0, 1.0 / np.where(tiny, 1.0, sv) ** 2)) @ vt
    middle = np.zeros((jac.shape[1], jac.shape[1]))
    for block in blocks:
        scores = jac[block] * residual[block, None]
        middle += scores.T @ scores
        lags = _correlation_length(residual[block])
        for lag in range(1, lags + 1):
            cross = scores[:-lag].T @ scores[lag:]
            middle += (1.0 - lag / (lags + 1.0)) * (cross + cross.T)
    return np.sqrt(np.maximum(np.diag(bread @ middle @ bread), 0.0))


def _resolution(jac: np.ndarray) -> np.ndarray:
    """The standard error in theta no bag of a quantised pressure reading (the board's ADC
    counts: a serial-backend bag) can beat: the widest error of one reading (the declared noise
    as a uniform one, sqrt(3) of it: half a count) over the largest change of any one reading
    per unit of theta. ``jac``: the pressure rows, weighted by the declared noise. A leak that
    moves the readings of a short hold by two counts in all is determined to no better than a
    quarter of itself, however many samples repeat those counts."""
    with np.errstate(divide="ignore"):
        return math.sqrt(3.0) / np.abs(jac).max(axis=0)


def _correlation_length(residual: np.ndarray) -> int:
    """Samples over which ``residual`` stays correlated: twice the first lag at which its
    autocorrelation falls to zero (the Bartlett window's half-weight point at the crossing),
    at most a quarter of the samples."""
    r = residual - residual.mean()
    n = r.size
    if n < 8 or not np.any(r):
        return 0
    spectrum = np.fft.rfft(r, 2 * n)
    auto = np.fft.irfft(spectrum * np.conj(spectrum))[:n]
    below = np.flatnonzero(auto <= 0.0)
    first = int(below[0]) if below.size else n
    return min(2 * first, n // 4)


def calibrate(scene: Scene, recording: Recording, keys=None, tier: str = "L2",
              command_delay_s: float | None = None,
              pressure_noise_pa: float = PRESSURE_NOISE_PA,
              position_noise_m: float = POSITION_NOISE_M,
              max_relative_error: float = MAX_RELATIVE_ERROR, engine: str = "auto",
              max_evaluations: int = 60, reading_lag_s: float | None = None,
              max_step_s: float | None = None) -> CalibrationResult:
    """Fit ``keys`` (default :func:`default_keys`) of ``scene`` to ``recording``; see the module
    doc. ``reading_lag_s`` [s]: how late the bag's pressure reads (default
    :func:`reading_lag_of`); ``max_step_s`` [s]: the replay's internal step bound (default the
    tier's)."""

    for name, value in (("pressure_noise_pa", pressure_noise_pa), ("position_noise_m", position_noise_m),
                        ("max_relative_error", max_relative_error)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise SceneError(f"{name}: must be a positive number, got {value!r}")
    if command_delay_s is not None and not (isinstance(command_delay_s, (int, float))
                                            and 0.0 <= command_delay_s <= MAX_DELAY_S):
        raise SceneError(f"command_delay_s: must be in [0, {MAX_DELAY_S:g}] s, got {command_delay_s!r}")
    if reading_lag_s is None:
        reading_lag_s = reading_lag_of(recording)
    for name, value in (("reading_lag_s", reading_lag_s), ("max_step_s", max_step_s)):
        if value is not None and not (isinstance(value, (int, float)) and 0.0 <= value < 1.0
                                      and (name != "max_step_s" or value > 0)):
            raise SceneError(f"{name}: must be a number of seconds in [0, 1), got {value!r}")
    keys = check_keys(scene, list(keys) if keys else list(default_keys(recording)))
    if command_delay_s is None:
        keys.append(DELAY_KEY)
    notes = [recording.positions_note] if recording.positions_note else []
    ask_positions = [k for k in keys if k in POSITION_KEYS]
    model = _Model(scene, recording, keys, tier,
                   {"pressure": pressure_noise_pa, "position": position_noise_m}, engine,
                   command_delay_s or 0.0, reading_lag_s, max_step_s)
    param = {k: _param(k) for k in model.scene_keys}
    bounds = [(0.0, MAX_DELAY_S) if k == DELAY_KEY else
              (param[k].lo if param[k].lo is not None else -np.inf,
               param[k].hi if param[k].hi is not None else np.inf) for k in keys]
    lo = np.array([b[0] for b in bounds]) / model.scale
    lo = np.where([k != DELAY_KEY and param[k].lo_open for k in keys], np.maximum(lo, 1e-6), lo)
    hi = np.array([b[1] for b in bounds]) / model.scale
    theta0 = model.start / model.scale
    units = ({k: param[k].unit for k in model.scene_keys} | {DELAY_KEY: "s"}
             | {g: u for g, (_, _, u) in model.groups.items()})

    # identifiability at the start: set aside the worst-determined parameter until all are good
    # (with the declared noise: the start's misfit is the parameters' error, not noise)
    jac0, traces0 = _jacobian(model, theta0, lo, hi)
    noise0 = {name: sigma for name, (_, sigma, _) in model.groups.items()}
    active = list(range(len(keys)))
    unidentifiable: dict[str, str] = {}
    while active:
        se, corr = _standard_errors(jac0[:, active])
        worst = int(np.argmax(se))
        if se[worst] <= max_relative_error:
            break
        key = keys[active[worst]]
        others = [j for j in range(len(active)) if j != worst]
        mate = max(others, key=lambda j: abs(corr[worst, j])) if others else None
        partner = keys[active[mate]] if others else None
        if np.linalg.norm(jac0[:, active[worst]]) == 0.0:
            why = "the bag's traces do not depend on it"
        elif not np.isfinite(se[worst]):
            why = "in the null space of the Jacobian" + (f" (with {partner})" if partner else "")
        else:
            why = (f"relative standard error {se[worst]:.3g} > {max_relative_error:g} with the "
                   f"noise of {_noise_text(noise0, units)}")
            if partner:
                why += f"; correlation {corr[worst, mate]:+.3f} with {partner}"
        if key in ask_positions and not recording.has_positions:
            why += " (the bag has no positions)"
        unidentifiable[key] = why
        active.pop(worst)

    rms_before = model.rms(traces0)
    fitted_theta = theta0.copy()
    result_msg, success = "no identifiable parameter: nothing fitted", False
    jac_final = np.zeros((jac0.shape[0], 0))
    traces_after = traces0
    while active:
        fitted_theta = theta0.copy()
        sub = _SubModel(model, theta0, active, lo, hi)
        x, sol = _fit_from(sub, theta0[active], lo[active], hi[active], max_evaluations)
        fitted_theta[active] = x
        success, result_msg = bool(sol.success), str(sol.message)
        jac_full, traces_after = _jacobian(model, fitted_theta, lo, hi)
        noise1 = _noise(model, traces_after)
        weights = _reweight(model, noise1)
        jac_final = jac_full[:, active] * weights[:, None]
        se, corr = _standard_errors(jac_final)
        # the noise's, the correlated residuals', the board's counts (a serial bag's pressure,
        # the first group; not the delay's: it is no scene parameter, its bound absolute)
        counted = [recording.backend == "serial" and keys[j] != DELAY_KEY for j in active]
        bounds = np.array([se, _correlated_standard_errors(
            jac_final, model.residual(traces_after) * weights, model.blocks()),
            np.where(counted, _resolution(jac_full[model.blocks()[0], active]), 0.0)])
        se, bound = bounds.max(axis=0), bounds.argmax(axis=0)
        se_theta = se.copy()
        # relative to the fitted value (the delay: in units of DELAY_SCALE_S, it may be 0)
        se = se / np.array([1.0 if keys[j] == DELAY_KEY else max(abs(fitted_theta[j]), 1e-12)
                            for j in active])
        worst = int(np.argmax(se))
        tied = np.abs(corr - np.eye(len(active))) >= MAX_CORRELATION
        if se[worst] <= max_relative_error and not tied.any():
            break
        if tied.any():
            first, mate = np.unravel_index(np.argmax(np.abs(corr - np.eye(len(active)))),
                                           corr.shape)
            worst, mate = (first, mate) if se[first] >= se[mate] else (mate, first)
            why = (f"determined only in combination with {keys[active[mate]]}: correlation "
                   f"{corr[worst, mate]:+.4f} at the fit (>= {MAX_CORRELATION:g})")
        else:
            # at the fit, a parameter is no better determined than this: set aside, refit the rest
            others = [j for j in range(len(active)) if j != worst]
            mate = max(others, key=lambda j: abs(corr[worst, j])) if others else None
            reason = (f"with the noise of {_noise_text(noise1, units)}",
                      f"from runs of correlated residuals (noise {_noise_text(noise1, units)})",
                      "below the sensor's resolution: a change that large moves no measurement "
                      "by more than half a count (sqrt(3) noise levels)")[bound[worst]]
            why = (f"relative standard error {se[worst]:.3g} > {max_relative_error:g} at the fit, "
                   + reason)
            if mate is not None:
                why += f"; correlation {corr[worst, mate]:+.3f} with {keys[active[mate]]}"
        unidentifiable[keys[active[worst]]] = why
        active.pop(worst)
        fitted_theta, traces_after = theta0.copy(), traces0
        jac_final = np.zeros((jac0.shape[0], 0))
    rms_after = model.rms(traces_after)
    se, corr = (se_theta, corr) if active else (np.zeros(0), np.zeros((0, 0)))
    values = model.values(fitted_theta)
    fitted = {keys[j]: float(values[j]) for j in active}
    for surface in ("pad", "casing"):            # mu_kinetic <= mu_static: the other follows
        kinetic, static = f"friction.mu_kinetic_{surface}", f"friction.mu_static_{surface}"
        if "friction" not in scene.effects or (kinetic in fitted) == (static in fitted):
            continue
        mu_k = fitted.get(kinetic, scene.effects["friction"][f"mu_kinetic_{surface}"])
        mu_s = fitted.get(static, scene.effects["friction"][f"mu_static_{surface}"])
        if mu_k > mu_s:
            other, value = (static, mu_k) if kinetic in fitted else (kinetic, mu_s)
            fitted[other] = value
            notes.append(f"{other} set to {value:.6g} (not fitted) so that mu_kinetic <= mu_static")
    with_values(scene, {k: v for k, v in fitted.items() if k != DELAY_KEY})   # a valid scene
    return CalibrationResult(
        keys=keys, fitted=fitted, start={k: float(v) for k, v in zip(keys, model.start)},
        standard_errors={keys[j]: float(se[i] * model.scale[j]) for i, j in enumerate(active)},
        correlations={keys[j]: {keys[m]: float(corr[i, n]) for n, m in enumerate(active)}
                      for i, j in enumerate(active)},
        unidentifiable=unidentifiable, rms_before=rms_before, rms_after=rms_after, units=units,
        engine=model.engine, evaluations=model.evaluations, success=success, message=result_msg,
        notes=notes,
        traces={"time_s": recording.pressure_time_s, "measured_pa": recording.pressure_pa,
                "before_pa": traces0["pressure"], "after_pa": traces_after["pressure"]})


def _noise(model: _Model, traces: dict) -> dict:
    """Each group's noise: its declared level, or its residual RMS when larger."""
    rms = model.rms(traces)
    return {name: max(sigma, rms[name]) for name, (_, sigma, _) in model.groups.items()}


def _reweight(model: _Model, noise: dict) -> np.ndarray:
    """Per-residual factor turning the declared-noise weights into ``noise`` weights."""
    return np.concatenate([np.full(measured.size, sigma / noise[name])
                           for name, (measured, sigma, _) in model.groups.items()])


def _noise_text(noise: dict, units: dict) -> str:
    return ", ".join(f"{name} {value:.3g} {units[name]}" for name, value in noise.items())


def _fit_from(sub: "_SubModel", x: np.ndarray, lo: np.ndarray, hi: np.ndarray,
              max_evaluations: int):
    """(x, last least-squares result): trust-region runs from ``x``, each followed by a
    :func:`_valley_search`, while they lower the cost by 0.1 % (at most :data:`RESTARTS`)."""
    from scipy.optimize import least_squares

    cost = math.inf
    for _ in range(RESTARTS):         # a fresh trust region past the kinks of stick-slip
        sol = least_squares(sub.fun, x, jac=sub.jac, bounds=(lo, hi), method="trf",
                            x_scale=1.0, xtol=1e-10, ftol=1e-12, gtol=1e-12,
                            max_nfev=max_evaluations)
        if not sol.cost < cost * (1.0 - 1e-3):
            break
        x, cost = sol.x, sol.cost
        x, cost = _valley_search(sub, x, cost, lo, hi)
    return x, sol


def _valley_search(sub: "_SubModel", x: np.ndarray, cost: float, lo: np.ndarray,
                   hi: np.ndarray) -> tuple[np.ndarray, float]:
    """The best of :data:`VALLEY_POINTS` points along each of the Jacobian's singular
    directions at ``x`` (within ``VALLEY_SPAN`` in theta, inside the bounds), all in one batch,
    if it beats ``cost``: where the residuals' kinks stopped the trust region short of the
    minimum, the next run starts from there."""
    _, _, vt = np.linalg.svd(sub.jac(x), full_matrices=False)
    steps = np.linspace(-VALLEY_SPAN, VALLEY_SPAN, VALLEY_POINTS)
    points = np.clip(np.concatenate([x[None, :] + steps[:, None] * v[None, :] for v in vt]),
                     lo, hi)
    costs = [0.5 * float(np.sum(sub.residual_of(t) ** 2)) if t is not None else math.inf
             for t in sub.predict(points)]
    best = int(np.argmin(costs))
    return (points[best], costs[best]) if costs[best] < cost else (x, cost)


class _SubModel:
    """The fit's view: only the active parameters vary; one batch gives fun and jac."""

    def __init__(self, model: _Model, theta0, active, lo, hi) -> None:
        self.model, self.theta0, self.active, self.lo, self.hi = model, theta0, active, lo, hi
        self._cache: dict[bytes, tuple] = {}

    def _full(self, x):
        theta = self.theta0.copy()
        theta[self.active] = x
        return theta

    def predict(self, xs: np.ndarray) -> list:
        """Traces of many active-parameter vectors, one batch (None: went unstable)."""
        return self.model.predict(np.array([self._full(x) for x in xs]))

    def residual_of(self, traces: dict) -> np.ndarray:
        return self.model.residual(traces)

    def fun(self, x):
        key = np.asarray(x, dtype=float).tobytes()
        if key not in self._cache:
            self._cache[key] = self.model.residual(self.model.predict(self._full(x)[None, :])[0])
        return self._cache[key]

    def jac(self, x):
        """The active columns of the full batch (which also gives the residual at ``x``)."""
        jac, traces = _jacobian(self.model, self._full(x), self.lo, self.hi)
        self._cache = {np.asarray(x, dtype=float).tobytes(): self.model.residual(traces)}
        return jac[:, self.active]


# -- outputs -----------------------------------------------------------------------------------
def write_outputs(result: CalibrationResult, out: Path, recording: Recording, scene: Scene) -> dict:
    """Write the overlay ``out`` (YAML of ``section.key: value``), ``out``.json (the report)
    and ``out``.png (measured against predicted pressure, before and after); returns the paths."""
    import json

    import yaml

    from .params import output_dir

    output_dir("--out", out.parent)
    files = {"overlay": out, "report": out.with_suffix(".json"), "plot": out.with_suffix(".png")}
    header = (f"# scene overlay from python -m worm_sim calibrate --bag {recording.path} --scene "
              f"{scene.name}\n# load with --set @{out.name}, scene_overrides ['@{out.name}'] or "
              "worm_sim.scene.load_overlay\n")
    body = yaml.safe_dump(result.overlay(), default_flow_style=False, sort_keys=False) if result.fitted else "{}\n"
    files["overlay"].write_text(header + body, encoding="utf-8")
    report = result.to_dict() | {"bag": str(recording.path), "scene": scene.name,
                                 "backend": recording.backend}
    files["report"].write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    plot_pressure(result, files["plot"])
    return files


def plot_pressure(result: CalibrationResult, path: Path) -> None:
    """Measured against predicted pressure with the starting and the fitted parameters, and the
    two residuals, as a PNG at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = result.traces
    t = tr["time_s"]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True,
                                      gridspec_kw={"height_ratios": (2, 1)})
    top.plot(t, tr["measured_pa"] * 1e-3, "k.", ms=2.5, label="measured")
    top.plot(t, tr["before_pa"] * 1e-3, "-", color="tab:red", lw=1.2,
             label=f"twin before (RMS {result.rms_before['pressure']:.3g} Pa)")
    top.plot(t, tr["after_pa"] * 1e-3, "-", color="tab:blue", lw=1.2,
             label=f"twin calibrated (RMS {result.rms_after['pressure']:.3g} Pa)")
    top.set_ylabel("gauge pressure [kPa]")
    top.legend(loc="upper right", fontsize=8)
    top.set_title("calibration: the bag's commands replayed through the twin")
    bottom.plot(t, tr["before_pa"] - tr["measured_pa"], "-", color="tab:red", lw=1.0, label="before")
    bottom.plot(t, tr["after_pa"] - tr["measured_pa"], "-", color="tab:blue", lw=1.0, label="after")
    bottom.set_ylabel("predicted - measured [Pa]")
    bottom.set_xlabel("time from the first command [s]")
    bottom.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def format_result(result: CalibrationResult, files: dict) -> str:
    """The human-readable summary of ``calibrate``."""
    lines = [f"{'parameter':34s} {'start':>11s} {'fitted':>11s} {'std err':>9s}  unit"]
    for key in result.keys:
        if key in result.fitted:
            value, se = result.fitted[key], result.standard_errors.get(key, math.nan)
            rel = f"{100 * se / abs(value):8.2f}%" if key != DELAY_KEY and value else f"{se:9.3g}"
            lines.append(f"{key:34s} {result.start[key]:11.4g} {value:11.4g} {rel}  {result.units[key]}")
        else:
            lines.append(f"{key:34s} {result.start[key]:11.4g} {'-':>11s} {'-':>9s}  "
                         f"{result.units[key]}  not identifiable: {result.unidentifiable[key]}")
    for name in result.rms_before:
        lines.append(f"RMS {name:30s} {result.rms_before[name]:11.4g} -> {result.rms_after[name]:.4g} "
                     f"{result.units[name]}")
    strong = sorted({tuple(sorted((a, b))): c for a, row in result.correlations.items()
                     for b, c in row.items() if a != b and abs(c) > 0.9}.items())
    lines += [f"correlation {a} ~ {b}: {c:+.3f}" for (a, b), c in strong]
    lines += [f"note: {n}" for n in result.notes]
    lines.append(f"fit: {result.message} ({result.evaluations} twin runs, {result.engine}); "
                 f"wrote {', '.join(str(p) for p in files.values())}")
    return "\n".join(lines)
