"""The compiled batch kernel against the readable Python tiers (the reference), on randomised designs.

Every per-cycle figure of ``runner.run(scene, tier, ...)`` (L0, L1, L2) must be matched to 1e-9 relative by
the kernel, on every scene it supports; the run's status (stable, its reason, a gait fault)
and its validity warnings must be the same. The first run on a machine compiles the kernel
(about 25 s of CPU on this 2-core machine); numba caches it on disk, later runs load it in ~1 s.
"""

import json
import math

import numpy as np
import pytest

from worm_sim.batch import design_batch, run_batch
from worm_sim.batch.designs import cycle_reports, gait_fault, unstable_reason, validity_warnings
from worm_sim.batch.kernel import STATUS
from worm_sim.params import SceneError
from worm_sim.runner import run
from worm_sim.scene import build_plant, build_scene, load_scene

RTOL = 1e-9
CYCLES = 3
DESIGNS = 8
#: the kernel's scope: every shipped scene but the 3D one, and the barest scenes (no
#: pneumatics: an ideal instantaneous supply; no friction: ideal anchors; no cellular)
BARE = {"name": "bare", "effects": {"bellows": {}}}
BARE_PNEUMATIC = {"name": "bare_pneumatic", "effects": {"bellows": {}, "pneumatics": {},
                                                        "friction": {"model": "coulomb"}}}
SCENES = ["flat", "ideal", "incline", "low_grip", BARE, BARE_PNEUMATIC]


def _scene(spec):
    return load_scene(spec) if isinstance(spec, str) else build_scene(spec)


def _random_designs(rng: np.random.Generator, n: int) -> dict:
    """Designs spread over the keys a designer varies (SI, within the parameters' ranges)."""
    target = rng.uniform(2000.0, 7000.0, n)
    return {
        "incline.angle_deg": list(rng.uniform(-10.0, 15.0, n)),
        "payload.front_kg": list(rng.uniform(0.0, 0.06, n)),
        "robot.rear_mass_kg": list(rng.uniform(0.015, 0.06, n)),
        "bellows.count": [int(c) for c in rng.integers(4, 13, n)],
        "bellows.damping_n_s_per_m": list(rng.uniform(0.5, 4.0, n)),
        "gait.target_pressure_pa": list(target),
        "pneumatics.ideal_pressure_pa": list(target * rng.uniform(1.02, 1.2, n)),
        "pneumatics.chamber_volume_m3": list(rng.uniform(15e-6, 150e-6, n)),
        "pneumatics.orifice_diameter_m": list(rng.uniform(0.5e-3, 2e-3, n)),
        "friction.mu_kinetic_casing": list(rng.uniform(0.05, 0.15, n)),
    }


def _assert_same(ref: dict, batch, result, i: int, worst: list) -> None:
    status, records = result.status[i], result.records[i]
    got = cycle_reports(records, status)
    assert len(got) == len(ref["cycles"]), f"design {i}: cycles done"
    for a, b in zip(ref["cycles"], got):
        for key, value in a.items():
            err = abs(b[key] - value) / max(abs(value), 1e-300)
            if value == 0.0:
                err = abs(b[key])              # exact zeros (no back-slip) stay exact
            worst.append(err)
            assert err <= RTOL, f"design {i} cycle {a['cycle']} {key}: {b[key]!r} vs {value!r}"
    assert bool(status[STATUS.index("stable")]) == ref["stable"]
    assert unstable_reason(batch.rows[i], status) == ref["unstable_reason"]
    assert gait_fault(batch.rows[i], status) == ref["fault"]
    assert sorted(validity_warnings(batch, i, status)) == sorted(ref["warnings"])


@pytest.mark.parametrize("tier", ["L0", "L1", "L2"])
@pytest.mark.parametrize("spec", SCENES, ids=lambda s: s if isinstance(s, str) else s["name"])
def test_kernel_matches_the_python_tiers_on_random_designs(spec, tier):
    scene = _scene(spec)
    rng = np.random.default_rng(12)
    varied = _random_designs(rng, DESIGNS)
    batch = design_batch(scene, varied)
    result = run_batch(batch, CYCLES, tier=tier)
    worst = []
    for i in range(DESIGNS):
        _assert_same(run(batch.scene_of(i), tier, CYCLES), batch, result, i, worst)
    assert max(worst) <= RTOL


@pytest.mark.parametrize("spec", SCENES, ids=lambda s: s if isinstance(s, str) else s["name"])
def test_the_python_l2_equals_the_kernel_bit_for_bit(spec):
    # the Python L2 is tuned for speed (roles bound once, pad tables) without changing its
    # arithmetic; the kernel, a separate code path of the same operations in the same order,
    # holds every per-cycle figure to the last bit, so a refactoring that moves one fails here
    batch = design_batch(_scene(spec), _random_designs(np.random.default_rng(5), 3))
    result = run_batch(batch, CYCLES, tier="L2")
    for i in range(len(batch)):
        ref = run(batch.scene_of(i), "L2", CYCLES)
        got = cycle_reports(result.records[i], result.status[i])
        assert [c["cycle"] for c in got] == [c["cycle"] for c in ref["cycles"]]
        for a, b in zip(ref["cycles"], got):
            assert {k: v.hex() for k, v in a.items() if k != "cycle"} == \
                {k: float(b[k]).hex() for k in a if k != "cycle"}, f"design {i} cycle {a['cycle']}"


def test_l1_matches_with_more_pressure_increments_and_steep_slopes():
    # steep slopes leave L1 without a quasi-static equilibrium: unstable, with the reason
    batch = design_batch(load_scene("flat"), {"incline.angle_deg": [0.0, 8.0, 20.0, 40.0]})
    for increments in (1, 5):
        result = run_batch(batch, 3, tier="L1", increments=increments)
        worst = []
        for i in range(len(batch)):
            _assert_same(run(batch.scene_of(i), "L1", 3, increments=increments), batch, result, i, worst)
    assert not result.status[3, STATUS.index("stable")]


def test_kernel_matches_at_other_control_periods_and_steps():
    scene = load_scene("flat")
    batch = design_batch(scene, {"gait.settle_time_s": [0.05, 0.2], "pneumatics.model": ["dynamic", "ideal"],
                                 "pneumatics.ideal_pressure_pa": [3100.0, 3500.0]})
    for control_dt, max_step in ((0.02, 5e-4), (0.005, 5e-3)):
        result = run_batch(batch, 2, control_dt, max_step)
        worst = []
        for i in range(len(batch)):
            ref = run(batch.scene_of(i), "L2", 2, control_dt, max_step)
            _assert_same(ref, batch, result, i, worst)


def test_faulted_designs_and_the_accuracy_guard_report_as_the_reference():
    # a pump too weak for the target times INFLATING out; a tiny chamber makes the accuracy
    # guard reject steps
    scene = load_scene("flat")
    batch = design_batch(scene, {"pneumatics.pump_free_flow_m3_s": [1e-8, 1.0e-3 / 60.0],
                                 "gait.inflate_timeout_s": [0.5, 10.0],
                                 "pneumatics.chamber_volume_m3": [60e-6, 1e-7]})
    result = run_batch(batch, 2)
    assert gait_fault(batch.rows[0], result.status[0]).startswith("timeout in phase INFLATING")
    assert result.status[1, STATUS.index("rejected_steps")] > 0
    worst = []
    for i in range(len(batch)):
        _assert_same(run(batch.scene_of(i), "L2", 2), batch, result, i, worst)


def test_one_design_is_the_scene_itself():
    scene = load_scene("incline")
    result = run_batch(design_batch(scene), 2)
    ref = run(scene, "L2", 2)
    assert [c["displacement_mm"] for c in cycle_reports(result.records[0], result.status[0])] == \
        pytest.approx([c["displacement_mm"] for c in ref["cycles"]], rel=RTOL)


def test_unsupported_scenes_and_keys_are_refused_by_name():
    with pytest.raises(SceneError, match=r"effects\.contact3d: not supported by the batch kernel"):
        design_batch(load_scene("flat3d"))
    with pytest.raises(SceneError, match=r"contact3d\.timestep_s: the contact3d effect is not supported"):
        design_batch(load_scene("flat"), {"contact3d.timestep_s": [1e-3]})
    with pytest.raises(SceneError, match=r"robot\.reduced_model: cannot read"):
        design_batch(load_scene("flat"), {"robot.reduced_model": ["no-such-model.json"]})


def _reduced_model(path, rng, count, cs2_at_stop_m, cs1_low_at_stop_m, bellow_curve=None):
    """A reduced-model JSON (the schema ``fea reduce`` writes) with curved CS tables: the
    outputs grow as ``a u + b u^2`` to the given values at the 3 mm stop (the last tabulated
    input a hair below it, as the FE writes it, so the stop is an extrapolation)."""
    compliance = float(rng.uniform(2.5e-7, 6e-7))
    pressures = [1500.0 * k for k in range(9)]
    inputs = [0.0005 * k for k in range(6)] + [0.0029999999999999996]

    def table(at_stop):
        bend = float(rng.uniform(-0.3, 0.3))
        return [at_stop * (u / 3e-3) * (1.0 + bend * (u / 3e-3 - 1.0)) for u in inputs]
    data = {"schema": "worm_sim.reduced_model/1", "source": "test",
            "bellow": {"count": count, "compliance_m_per_pa": compliance,
                       "curve": bellow_curve or {"pressure_pa": pressures,
                                                 "elongation_m": [compliance * p for p in pressures]}},
            "cellular": {"cs2": {"input_m": inputs, "output_m": table(cs2_at_stop_m)},
                         "cs1": {"input_m": inputs, "output_low_m": table(cs1_low_at_stop_m),
                                 "output_high_m": table(1.7 * cs1_low_at_stop_m)}}}
    path.write_text(json.dumps(data))
    return str(path)


@pytest.mark.parametrize("tier", ["L0", "L1", "L2"])
def test_kernel_matches_the_python_tiers_with_reduced_models(tmp_path, tier):
    # each design its own reduced model: counts, compliances and CS tables at random, some
    # CS2s short of the 2 mm gap (no rear anchor) and some CS1s pressing down (negative lift)
    rng = np.random.default_rng(7)
    n = 6
    models = [_reduced_model(tmp_path / f"m{i}.json", rng, int(rng.integers(4, 13)),
                             float(rng.uniform(1e-3, 7e-3)), float(rng.uniform(-2e-3, 6e-3)))
              for i in range(n)]
    varied = {"robot.reduced_model": models + models[:2],        # a repeated model: read once
              "gait.target_pressure_pa": list(rng.uniform(2500.0, 11000.0, n + 2)),
              "incline.angle_deg": list(rng.uniform(-5.0, 10.0, n + 2))}
    batch = design_batch(load_scene("flat"), varied)
    assert batch.models[n] is batch.models[0]
    result = run_batch(batch, CYCLES, tier=tier)
    worst = []
    for i in range(n + 2):
        ref = run(batch.scene_of(i), tier, CYCLES)
        assert build_plant(batch.scene_of(i)).reduced_model is not None
        _assert_same(ref, batch, result, i, worst)
    assert max(worst) <= RTOL
    # the reduced models reach the kernel: the designs do not all crawl alike
    displacement = result.records[:, 0, 0]
    assert np.ptp(displacement) > 1e-3


def test_a_nonlinear_bellow_curve_is_refused_by_name(tmp_path):
    rng = np.random.default_rng(1)
    curve = {"pressure_pa": [0.0, 6000.0, 12000.0], "elongation_m": [0.0, 2.4e-3, 4.0e-3]}
    path = _reduced_model(tmp_path / "bent.json", rng, 8, 5e-3, 3.5e-3, bellow_curve=curve)
    with pytest.raises(SceneError, match=r"robot\.reduced_model .*bent\.json: bellow\.curve is not"):
        design_batch(load_scene("flat"), {"robot.reduced_model": [path]})


def test_bad_values_raise_the_scenes_own_errors():
    scene = load_scene("flat")
    for key, value in (("incline.angle_deg", 75.0), ("bellows.count", 2.5),
                       ("friction.nonsense", 1.0), ("nosection.key", 1.0)):
        with pytest.raises(SceneError) as from_scene:
            load_scene("flat", {key: value})
        with pytest.raises(SceneError) as from_batch:
            design_batch(scene, {key: [0.0, value]} if key.startswith("incline") else {key: [value]})
        assert str(from_scene.value) in str(from_batch.value)
    # the checks between keys: the design that breaks one is named, with the scene's message
    for name, key, good, bad in (("flat", "gait.vent_pressure_pa", 50, 4000),
                                 ("flat", "gait.target_pressure_pa", 3000, 160e3),
                                 ("flat", "pneumatics.ideal_pressure_pa", 3000, 200e3),
                                 ("flat", "friction.mu_kinetic_casing", 0.1, 0.2),
                                 ("flat", "friction.mu_kinetic_pad", 0.5, 0.95),
                                 ("ideal", "gait.target_pressure_pa", 3000, 3200),
                                 ("ideal", "pneumatics.ideal_pressure_pa", 3100, 3000)):
        with pytest.raises(SceneError) as from_scene:
            build_plant(load_scene(name, {key: bad}))        # some are the effects' own checks
        with pytest.raises(SceneError, match=rf"design 2 \({key}={bad!r}") as from_batch:
            design_batch(load_scene(name), {key: [good, good, bad, bad]})
        assert str(from_scene.value) in str(from_batch.value)
    with pytest.raises(SceneError, match="one value per design"):
        design_batch(scene, {"incline.angle_deg": [1.0, 2.0], "payload.front_kg": [0.01]})


def test_settings_are_checked():
    batch = design_batch(load_scene("flat"))
    for kwargs, name in (({"cycles": 0}, "cycles"), ({"cycles": 1, "control_dt_s": 0.0}, "control_dt_s"),
                         ({"cycles": 1, "max_step_s": math.nan}, "max_step_s"),
                         ({"cycles": 1, "tier": "L3"}, "tier"), ({"cycles": 1, "increments": 0}, "increments")):
        with pytest.raises(ValueError, match=name):
            run_batch(batch, **kwargs)
