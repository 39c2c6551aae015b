"""Scenes: composition, validation, overrides, and effects that are not listed."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

import worm_sim
from worm_sim import SceneError
from worm_sim.scene import build_scene, build_plant, parse_overrides

ROOT = Path(__file__).resolve().parents[2]
SCENES = sorted(p.stem for p in (ROOT / "config" / "scenes").glob("*.yaml"))
BASE = {"effects": {"bellows": {}, "pneumatics": {}, "friction": {}}}


@pytest.mark.parametrize("data, overrides, key", [
    ({"effects": {"bellows": {}, "magnets": {}}}, None, "effects.magnets"),
    ({"effects": {"bellows": {}, "friction": {"bogus": 1}}}, None, "friction.bogus"),
    (BASE, {"robot.front_mass_kg": "-0.1"}, "robot.front_mass_kg"),
    (BASE, {"payload.rear_kg": "-1"}, "payload.rear_kg"),
    (BASE, {"gait.target_pressure_pa": "151000"}, "gait.target_pressure_pa"),
    (BASE, {"pneumatics.ideal_pressure_pa": "2e5"}, "pneumatics.ideal_pressure_pa"),
    (BASE, {"friction.mu_kinetic_pad": "2.0"}, "friction.mu_kinetic_pad"),
    (BASE, {"friction.model": "sticky"}, "friction.model"),
    (BASE, {"bellows.count": "eight"}, "bellows.count"),
    (BASE, {"nonsense.key": "1"}, "nonsense.key"),
    ({"effects": {"pneumatics": {}}}, None, "effects.bellows"),
    ({"effects": {"bellows": {}}, "colour": "red"}, None, "colour"),
])
def test_errors_name_the_key(data, overrides, key):
    with pytest.raises(SceneError, match=key.replace(".", r"\.")):
        scene = build_scene(data, overrides)
        build_plant(scene)


def test_malformed_set_is_refused():
    with pytest.raises(SceneError, match="section.key=value"):
        parse_overrides(["friction"])


def test_unknown_scene_name():
    with pytest.raises(SceneError, match="no scene named"):
        worm_sim.load_scene("atlantis")


def test_flat_is_the_papers_test():
    scene = worm_sim.load_scene("flat")
    assert scene.gait["target_pressure_pa"] == 3000.0
    assert "incline" not in scene.effects and "contact3d" not in scene.effects
    assert scene.effects["payload"]["front_kg"] > 0 and scene.effects["payload"]["rear_kg"] > 0


def test_set_adds_an_unlisted_effect_and_only_listed_effects_are_built():
    plain = build_plant(worm_sim.load_scene("flat"))
    assert plain.contact3d is None and plain.along_front == 0.0
    sloped = build_plant(worm_sim.load_scene("flat", {"incline.angle_deg": "10"}))
    assert sloped.along_front < 0.0
    bare = build_plant(build_scene({"effects": {"bellows": {}}}))
    assert bare.cellular is None and bare.pneumatics is None and bare.friction is None


def test_scene_without_pneumatics_uses_an_instant_supply():
    twin = worm_sim.Twin(build_scene({"effects": {"bellows": {}}}), tier="L1")
    assert twin.step(0.01, 1.0, 0).pressure_pa == 3000.0
    assert twin.step(0.01, 0.0, 1).pressure_pa == 0.0


def _modules_after(code: str) -> set:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys, json; print(json.dumps(sorted(sys.modules)))"],
                         capture_output=True, text=True, check=True, cwd=ROOT)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def test_mujoco_is_imported_only_for_3d_contact():
    without = _modules_after("import worm_sim\nt = worm_sim.Twin('flat', 'L2')\nt.step(0.1, 1.0, 0)")
    assert "mujoco" not in without
    with_3d = _modules_after("import worm_sim\nt = worm_sim.Twin('flat3d', 'L3')\nt.step(0.01, 1.0, 0)")
    assert "mujoco" in with_3d


def test_l3_needs_the_contact3d_effect():
    with pytest.raises(ValueError, match="contact3d"):
        worm_sim.Twin("flat", tier="L3")


@pytest.mark.parametrize("name", SCENES)
def test_every_scene_file_loads_and_crawls(name):
    from worm_sim.runner import run

    res = run(worm_sim.load_scene(name), "L1", 2)
    assert res["stable"] and res["fault"] == "" and len(res["cycles"]) == 2


def test_reduced_model_file(tmp_path):
    curve_p = [0.0, 3000.0, 6000.0, 12000.0]
    curve_e = [0.0, 1.0e-3, 1.8e-3, 3.0e-3]           # softening: 1.0 mm per bellow at 3 kPa
    model = {"schema": "worm_sim.reduced_model/1", "source": "fea", "design": {},
             "bellow": {"count": 8, "compliance_m_per_pa": 1.0e-3 / 3000.0,
                        "curve": {"pressure_pa": curve_p, "elongation_m": curve_e}},
             "cellular": {"cs2": {"angle_deg": 149, "input_m": [0.0, 3e-3], "output_m": [0.0, 4e-3]}},
             "poisson_fit": {"slope_per_deg": -0.028, "intercept": 5.16538}}
    path = tmp_path / "rm.json"
    path.write_text(json.dumps(model))
    from worm_sim.static import static_model

    res = static_model(worm_sim.load_scene("flat", {"robot.reduced_model": str(path)}), 4500.0)
    assert res["elongation_mm"] == pytest.approx(8 * 1.4)          # interpolated on the curve
    assert res["rear_cs_output_mm"] == pytest.approx(4.0)           # the file's CS2 table
    model["bellow"]["curve"]["pressure_pa"] = [0.0, 3000.0, 2000.0, 12000.0]
    path.write_text(json.dumps(model))
    with pytest.raises(SceneError, match="bellow.curve.pressure_pa"):
        build_plant(worm_sim.load_scene("flat", {"robot.reduced_model": str(path)}))
    path.write_text(json.dumps({"schema": "other/9"}))
    with pytest.raises(SceneError, match="schema"):
        build_plant(worm_sim.load_scene("flat", {"robot.reduced_model": str(path)}))
