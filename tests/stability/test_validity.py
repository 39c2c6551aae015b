"""Validity ranges: a run that leaves one says so; a gait fault is a failure; distance is free.

References are computed here: the bellows' free elongation is count * compliance * p, its
validated stroke count * compliance * 12 kPa; a displacement far from the origin must equal
the one at the origin.
"""

import json
from pathlib import Path

import pytest

import worm_sim
from worm_sim import cli
from worm_sim.runner import run
from worm_sim.scene import build_plant
from worm_sim.validity import PARAMETER_RANGES, Monitor, state_ranges

pytestmark = pytest.mark.stability
SCENES = sorted(p.stem for p in (Path(__file__).resolve().parents[2] / "config" / "scenes").glob("*.yaml"))
PAPER_STROKE_M = 8 * 9.5504e-3 / (8 * 3000.0) * 12e3     # 8 bellows at 12 kPa, linear


def run_json(capsys, *argv):
    code = cli.main(list(argv) + ["--json"])
    return code, json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("tier", ["L1", "L2"])
def test_the_100_kpa_goal_fails_and_names_the_ranges_it_left(capsys, tier):
    code, res = run_json(capsys, "run", "--scene", "flat", "--tier", tier, "--cycles", "2",
                         "--set", "gait.target_pressure_pa=100000")
    assert code != 0
    assert "timeout" in res["fault"]
    assert res["cycles"] == []                        # no cycle completed: none reported
    text = " ".join(res["warnings"])
    assert "gait.target_pressure_pa = 100000 Pa" in text and "3000 to 12000 Pa" in text
    assert "bellows: pressure_pa reached" in text and "bellows: elongation_m reached" in text


def test_a_gait_fault_alone_exits_nonzero(capsys):
    code, res = run_json(capsys, "run", "--scene", "flat", "--tier", "L2", "--cycles", "1",
                         "--set", "gait.inflate_timeout_s=0.05")
    assert res["stable"] is True and "INFLATING" in res["fault"]
    assert code == 1


@pytest.mark.parametrize("name", SCENES)
def test_the_shipped_scenes_are_inside_every_range(name):
    tier = "L3" if "contact3d" in worm_sim.load_scene(name).effects else "L2"
    for t in ("L1", tier):
        res = run(worm_sim.load_scene(name), t, 1)
        assert res["warnings"] == [] and res["fault"] == "", (t, res["warnings"])


def _outside(rng):
    """A value just outside ``rng`` that the parameter itself accepts."""
    return rng.hi * 1.2 + 1e-3 if rng.hi is not None else rng.lo - 0.1 * abs(rng.lo) - 1e-3


RANGES = [r for effect in PARAMETER_RANGES.values() for r in effect]


def _scene_with(rng, value):
    """The flat scene (flat3d for contact3d) with ``rng.key`` at ``value``; a friction
    coefficient moves with its partner, so that mu_kinetic <= mu_static holds."""
    section, _, name = rng.key.partition(".")
    overrides = {rng.key: str(value)}
    if section == "friction":
        overrides["friction.model"] = "coulomb"
        surface = name.rsplit("_", 1)[1]
        overrides[f"friction.mu_static_{surface}"] = overrides[f"friction.mu_kinetic_{surface}"] = str(value)
    return build_plant(worm_sim.load_scene("flat3d" if section == "contact3d" else "flat", overrides))


@pytest.mark.parametrize("rng", RANGES, ids=[r.key for r in RANGES])
def test_every_declared_parameter_range_warns_outside_and_not_on_its_bounds(rng):
    for bound in (b for b in (rng.lo, rng.hi) if b is not None):
        assert Monitor(_scene_with(rng, bound)).warnings == ()
    value = _outside(rng)
    warnings = Monitor(_scene_with(rng, value)).warnings
    assert any(rng.key in w and f"{value:g}" in w for w in warnings), warnings


def test_a_twin_warns_when_its_state_leaves_a_range_and_only_then():
    scene = worm_sim.load_scene("ideal", {"pneumatics.ideal_pressure_pa": "15000",
                                          "pneumatics.ideal_time_constant_s": "0.2"})
    twin = worm_sim.Twin(scene, "L2")
    compliance = scene.effects["bellows"]["compliance_m_per_pa"]
    stroke = 8 * compliance * 12e3
    max_p = max_e = 0.0
    for _ in range(200):
        s = twin.step(0.01, 1.0, 0)
        max_p, max_e = max(max_p, s.pressure_pa), max(max_e, s.elongation_m)
        assert any("bellows: pressure_pa reached" in w for w in s.warnings) == (max_p > 12e3)
        assert any("bellows: elongation_m reached" in w for w in s.warnings) == (max_e > stroke)
    assert max_p > 12e3 and max_e > stroke
    reached = [w for w in s.warnings if "pressure_pa reached" in w][0]
    assert f"{max_p:g} Pa" in reached                 # the extreme so far, not the last value
    assert stroke == pytest.approx(PAPER_STROKE_M)


def test_state_ranges_follow_the_scene():
    plant = build_plant(worm_sim.load_scene("flat", {"bellows.count": "4"}))
    by_key = {(r.effect, r.key): r for r in state_ranges(plant)}
    assert by_key[("bellows", "elongation_m")].hi == pytest.approx(PAPER_STROKE_M / 2)
    assert ("pneumatics", "pressure_pa") in by_key
    ideal = build_plant(worm_sim.load_scene("ideal"))
    assert ("pneumatics", "pressure_pa") not in {(r.effect, r.key) for r in state_ranges(ideal)}


def test_warnings_in_the_json_of_run_model_and_poisson(capsys):
    code, res = run_json(capsys, "run", "--scene", "flat", "--tier", "L1", "--cycles", "1",
                         "--set", "payload.rear_kg=0.5")
    assert code == 0 and any("payload.rear_kg = 0.5 kg" in w for w in res["warnings"])
    code, res = run_json(capsys, "model", "--pressure-kpa", "20")
    free = 8 * 9.5504e-3 / (8 * 3000.0) * 20e3
    assert code == 0 and any(f"elongation_m reached {free:g} m" in w for w in res["warnings"])
    code, res = run_json(capsys, "model", "--pressure-kpa", "6")
    assert res["warnings"] == []
    code, res = run_json(capsys, "poisson", "--angle-deg", "100")
    assert any("angle_deg = 100 deg" in w and "120 to 240 deg" in w for w in res["warnings"])
    code, res = run_json(capsys, "poisson", "--ratio", str(-0.028 * 149 + 5.16538))
    assert res["warnings"] == []


def test_an_elongation_beyond_the_stroke_is_never_reported_without_a_warning(capsys):
    for kpa in (3, 11, 14, 40):
        code, res = run_json(capsys, "run", "--scene", "ideal", "--tier", "L1", "--cycles", "1",
                             "--set", f"gait.target_pressure_pa={kpa * 1e3}",
                             "--set", f"pneumatics.ideal_pressure_pa={kpa * 1.05e3}")
        beyond = any(c["elongation_mm"] * 1e-3 > PAPER_STROKE_M for c in res["cycles"])
        assert beyond == (kpa > 12)
        assert beyond == any("elongation_m reached" in w for w in res["warnings"])


@pytest.mark.parametrize("tier", ["L1", "L2"])
def test_a_crawl_far_from_the_origin_is_the_same_crawl(tier):
    """The old guard failed every run beyond 1 km (cycle 111,117 at L1); a crawl 2 km out
    must give the displacement it gives at the origin."""
    displacements = []
    for offset_m in (0.0, 2000.0, -5000.0):
        twin = worm_sim.Twin("flat", tier)
        twin.tier.xf += offset_m
        twin.tier.xr += offset_m
        start = twin.state.front_position_m
        for _ in range(2):
            for duration, duty, valve in ((0.5, 1.0, 0), (0.15, 0.0, 0), (0.55, 0.0, 1), (0.2, 0.0, 0)):
                for _ in range(round(duration / 0.01)):
                    s = twin.step(0.01, duty, valve)
        assert s.stable, s.unstable_reason
        displacements.append(s.front_position_m - start)
    assert displacements[0] > 5e-3
    assert displacements[1] == pytest.approx(displacements[0], abs=1e-9)
    assert displacements[2] == pytest.approx(displacements[0], abs=1e-9)


def test_quasi_static_cycles_far_from_the_origin():
    cycles = []
    for offset_m in (0.0, 1500.0):
        twin = worm_sim.Twin("flat", "L1")
        twin.tier.xf += offset_m
        twin.tier.xr += offset_m
        cycles.append([twin.tier.cycle(3000.0, 2)[0] for _ in range(3)])
        assert twin.tier.stable, twin.tier.unstable_reason
    assert cycles[0][-1] > 5e-3
    assert cycles[1] == pytest.approx(cycles[0], abs=1e-9)
