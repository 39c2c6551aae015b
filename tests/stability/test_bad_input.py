"""Bad input is refused cleanly: exit status 2, the key and the value named, no traceback.

Two corpora, run in-process through ``worm_sim.cli.main`` (the same code path as the
console, without an interpreter start per case): malformed scene files, and bad ``--set``
values and command-line arguments of ``run``, ``model``, ``poisson``, ``bench`` and ``fea``.
"""

import json

import pytest

from worm_sim import cli

pytestmark = pytest.mark.stability

SCENES = [   # (scene file text, the key the error must name, the value it must quote)
    ("effects: {bellows: 5}", "effects.bellows", "5"),
    ("robot: 5\neffects: {bellows: {}}", "robot", "5"),
    ("gait: [1]\neffects: {bellows: {}}", "gait", "[1]"),
    ("effects: 5", "effects", "5"),
    ("effects: [bellows, [1]]", "effects[1]", "[1]"),
    ("effects: {bellows: {count: 2.5}}", "bellows.count", "2.5"),
    ("effects: {bellows: {count: true}}", "bellows.count", "True"),
    ("effects: {bellows: {count: 0}}", "bellows.count", "0"),
    ("effects: {bellows: {count: 1.0e+400}}", "bellows.count", "inf"),
    ("effects: {bellows: {compliance_m_per_pa: .nan}}", "bellows.compliance_m_per_pa", "nan"),
    ("effects: {bellows: {compliance_m_per_pa: -4.0e-7}}", "bellows.compliance_m_per_pa", "-4e-07"),
    ("effects: {bellows: {compliance_m_per_pa: [1]}}", "bellows.compliance_m_per_pa", "[1]"),
    ("effects: {bellows: {damping_n_s_per_m: {a: 1}}}", "bellows.damping_n_s_per_m", "{'a': 1}"),
    ("effects: {bellows: {}, friction: {model: 5}}", "friction.model", "5"),
    ("effects: {bellows: {}, friction: {model: sticky}}", "friction.model", "sticky"),
    ("effects: {bellows: {}, friction: {mu_static_pad: 0.5, mu_kinetic_pad: 0.7}}",
     "friction.mu_kinetic_pad", "0.7"),
    ("effects: {bellows: {}, friction: {bogus: 1}}", "friction.bogus", "bogus"),
    ("effects: {bellows: {}, pneumatics: {chamber_volume_m3: 0}}", "pneumatics.chamber_volume_m3", "0"),
    ("effects: {bellows: {}, pneumatics: {orifice_cd: 1.5}}", "pneumatics.orifice_cd", "1.5"),
    ("effects: {bellows: {}, pneumatics: {model: [ideal]}}", "pneumatics.model", "['ideal']"),
    ("effects: {bellows: {}, cellular: {gap_m: -0.001}}", "cellular.gap_m", "-0.001"),
    ("effects: {bellows: {}, incline: {angle_deg: 90}}", "incline.angle_deg", "90"),
    ("effects: {bellows: {}, payload: {front_kg: '-1'}}", "payload.front_kg", "-1"),
    ("effects: {bellows: {}, payload: 0.02}", "effects.payload", "0.02"),
    ("effects: {magnets: {}}", "effects.magnets", "magnets"),
    ("robot: {front_mass_kg: -0.03}\neffects: {bellows: {}}", "robot.front_mass_kg", "-0.03"),
    ("robot: {front_mass_kg: null}\neffects: {bellows: {}}", "robot.front_mass_kg", "None"),
    ("robot: {gravity_m_s2: abc}\neffects: {bellows: {}}", "robot.gravity_m_s2", "abc"),
    ("robot: {reduced_model: 5}\neffects: {bellows: {}}", "robot.reduced_model", "5"),
    ("gait: {target_pressure_pa: 0}\neffects: {bellows: {}}", "gait.target_pressure_pa", "0"),
    ("gait: {target_pressure_pa: 200000}\neffects: {bellows: {}, pneumatics: {}}",
     "gait.target_pressure_pa", "200000"),
    ("gait: {vent_pressure_pa: 5000}\neffects: {bellows: {}}", "gait.vent_pressure_pa", "5000"),
    ("gait: {inflate_duty: 1.5}\neffects: {bellows: {}}", "gait.inflate_duty", "1.5"),
    ("gait: {settle_time_s: .inf}\neffects: {bellows: {}}", "gait.settle_time_s", "inf"),
    ("name: [1]\neffects: {bellows: {}}", "name", "[1]"),
    ("colour: red\neffects: {bellows: {}}", "colour", "colour"),
    ("[1, 2]", "top level", "[1, 2]"),
    ("effects: {bellows: [}", "not valid YAML", "bellows"),
    ("effects: {pneumatics: {}}", "effects.bellows", "bellows"),
]

RUN = ["run", "--scene", "flat", "--tier", "L0"]
ARGUMENTS = [   # (argv, the key the error must name, the value it must quote)
    (RUN + ["--cycles", "1", "--set", "bellows.count=2.5"], "bellows.count", "2.5"),
    (RUN + ["--cycles", "1", "--set", "bellows.count=eight"], "bellows.count", "eight"),
    (RUN + ["--cycles", "1", "--set", "bellows.count=inf"], "bellows.count", "inf"),
    (RUN + ["--cycles", "1", "--set", "robot.rear_mass_kg=-2"], "robot.rear_mass_kg", "-2"),
    (RUN + ["--cycles", "1", "--set", "robot.front_mass_kg=nan"], "robot.front_mass_kg", "nan"),
    (RUN + ["--cycles", "1", "--set", "pneumatics.chamber_volume_m3=0"],
     "pneumatics.chamber_volume_m3", "0"),
    (RUN + ["--cycles", "1", "--set", "friction.mu_static_pad=true"], "friction.mu_static_pad", "true"),
    (RUN + ["--cycles", "1", "--set", "friction.model=sticky"], "friction.model", "sticky"),
    (RUN + ["--cycles", "1", "--set", "gait.target_pressure_pa=1e6"], "gait.target_pressure_pa", "1e+06"),
    (RUN + ["--cycles", "1", "--set", "gait.settle_time_s=-1"], "gait.settle_time_s", "-1"),
    (RUN + ["--cycles", "1", "--set", "gait.inflate_timeout_s=0"], "gait.inflate_timeout_s", "0"),
    (RUN + ["--cycles", "1", "--set", "incline.angle_deg=1e400"], "incline.angle_deg", "1e400"),
    (RUN + ["--cycles", "1", "--set", "payload.front_kg="], "payload.front_kg", "''"),
    (RUN + ["--cycles", "1", "--set", "contact3d.timestep_s=1"], "contact3d.timestep_s", "1"),
    (RUN + ["--cycles", "1", "--set", "nonsense.key=1"], "nonsense.key", "nonsense"),
    (RUN + ["--cycles", "1", "--set", "friction.bogus=1"], "friction.bogus", "bogus"),
    (RUN + ["--cycles", "1", "--set", "friction"], "--set", "friction"),
    (RUN + ["--cycles", "0"], "--cycles", "0"),
    (RUN + ["--cycles", "2.5"], "--cycles", "2.5"),
    (RUN + ["--cycles", "-3"], "--cycles", "-3"),
    (RUN + ["--cycles", "many"], "--cycles", "many"),
    (RUN + ["--cycles", "1", "--increments", "0"], "--increments", "0"),
    (RUN + ["--cycles", "1", "--increments", "1.5"], "--increments", "1.5"),
    (RUN + ["--cycles", "1", "--control-dt", "0"], "--control-dt", "0"),
    (RUN + ["--cycles", "1", "--control-dt", "nan"], "--control-dt", "nan"),
    (RUN + ["--cycles", "1", "--control-dt", "-0.01"], "--control-dt", "-0.01"),
    (RUN + ["--cycles", "1", "--control-dt", "5"], "--control-dt", "5"),
    (RUN + ["--cycles", "1", "--max-step", "0"], "--max-step", "0"),
    (RUN + ["--cycles", "1", "--max-step", "inf"], "--max-step", "inf"),
    (["run", "--scene", "flat", "--cycles", "1", "--tier", "L9"], "--tier", "L9"),
    (["run", "--scene", "no/such/scene.yaml", "--cycles", "1"], "scene", "no/such/scene.yaml"),
    (["run", "--scene", "atlantis", "--cycles", "1"], "scene", "atlantis"),
    (["model", "--pressure-kpa", "inf"], "--pressure-kpa", "inf"),
    (["model", "--pressure-kpa", "nan"], "--pressure-kpa", "nan"),
    (["model", "--pressure-kpa", "-3"], "--pressure-kpa", "-3"),
    (["model", "--pressure-kpa", "abc"], "--pressure-kpa", "abc"),
    (["model", "--pressure-kpa", "3", "--set", "bellows.count=2.5"], "bellows.count", "2.5"),
    (["poisson", "--ratio", "nan"], "--ratio", "nan"),
    (["poisson", "--ratio", "inf"], "--ratio", "inf"),
    (["poisson", "--ratio", "7"], "--ratio", "7"),
    (["poisson", "--angle-deg", "nan"], "--angle-deg", "nan"),
    (["poisson", "--angle-deg", "-10"], "--angle-deg", "-10"),
    (["poisson", "--angle-deg", "400"], "--angle-deg", "400"),
]


def refused(capsys, argv, key, value):
    code = cli.main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert key in err and value in err, err
    assert "Traceback" not in err


@pytest.mark.parametrize("text, key, value", SCENES, ids=[c[0] for c in SCENES])
def test_malformed_scene_file(tmp_path, capsys, text, key, value):
    path = tmp_path / "bad.yaml"
    path.write_text(text + "\n")
    refused(capsys, ["run", "--scene", str(path), "--tier", "L0", "--cycles", "1"], key, value)


@pytest.mark.parametrize("argv, key, value", ARGUMENTS, ids=[" ".join(c[0][-2:]) for c in ARGUMENTS])
def test_bad_argument(capsys, argv, key, value):
    refused(capsys, argv, key, value)


def test_output_folders_that_cannot_be_written_are_refused_before_any_work(tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    refused(capsys, ["bench", "--quick", "--out", str(a_file)], "--out", str(a_file))
    refused(capsys, ["fea", "bench", "--quick", "--out-dir", str(a_file)], "--out-dir", str(a_file))
    refused(capsys, ["fea", "reduce", "--design", "config/robot.yaml", "--out", str(a_file / "m.json")],
            "--out", str(a_file))


def test_a_whole_number_given_as_a_float_is_a_count():
    from worm_sim.scene import build_scene
    scene = build_scene({"effects": {"bellows": {"count": 8.0}}}, {"bellows.count": "16"})
    assert scene.effects["bellows"]["count"] == 16 and isinstance(scene.effects["bellows"]["count"], int)
    assert build_scene({"effects": {"bellows": {"count": 8.0}}}).effects["bellows"]["count"] == 8


MODEL = {"schema": "worm_sim.reduced_model/1", "source": "paper",
         "bellow": {"count": 8, "compliance_m_per_pa": 3.9793e-7}}
MODELS = [   # (reduced-model JSON, the key the error must name, the value it must quote)
    ({**MODEL, "bellow": {"count": 2.5, "compliance_m_per_pa": 3.9793e-7}}, "bellow.count", "2.5"),
    ({**MODEL, "bellow": {"count": 8, "compliance_m_per_pa": "abc"}}, "bellow.compliance_m_per_pa", "abc"),
    ({**MODEL, "bellow": {"count": 8, "compliance_m_per_pa": -1}}, "bellow.compliance_m_per_pa", "-1"),
    ([1, 2], "robot.reduced_model", "[1, 2]"),
]


@pytest.mark.parametrize("model, key, value", MODELS, ids=[c[1] + "=" + c[2] for c in MODELS])
def test_malformed_reduced_model_file(tmp_path, capsys, model, key, value):
    (tmp_path / "model.json").write_text(json.dumps(model))
    (tmp_path / "scene.yaml").write_text("robot: {reduced_model: model.json}\neffects: {bellows: {}}\n")
    refused(capsys, ["run", "--scene", str(tmp_path / "scene.yaml"), "--tier", "L0", "--cycles", "1"],
            key, value)
