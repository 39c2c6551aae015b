"""Effects behind one interface: every effect fills a role, the tiers ask roles only, and a new
effect is one module plus its registration."""

import ast
import math
import textwrap
from pathlib import Path

import pytest

import worm_sim
from worm_sim import effects
from worm_sim.effects.roles import (ROLES, FlowChamber, IdealGround, InstantSupply,
                                   PhaseAnchoring, missing_members)
from worm_sim.params import SceneError
from worm_sim.plant import build_plant
from worm_sim.runner import run
from worm_sim.scene import build_scene

TIERS_DIR = Path(worm_sim.__file__).resolve().parent / "tiers"

#: a new effect, as a user would write it: one module (a front ballast) ...
BALLAST_MODULE = '''
"""Ballast: a mass added on the front extreme."""
from worm_sim.params import Param, ParamGroup

PARAMS = ParamGroup("ballast", (Param("front_kg", "kg", 0.01, "added mass", lo=0.0),),
                    doc="front ballast")


class Ballast:
    ROLE = "loads"

    def __init__(self, params, context):
        self.front_kg = params["front_kg"]

    def apply_loads(self, loads):
        loads.mass_front_kg += self.front_kg


class Claws:
    """A second anchoring effect (conflicts with cellular)."""
    ROLE = "anchoring"
    gap_m = 0.002

    def __init__(self, params, context):
        pass

    def engaged(self, direction):
        return True, True

    def clearances(self, direction):
        return 0.0, 0.0

    def pad_targets(self, direction):
        return 0.0, 0.0


class NoRole:
    def __init__(self, params, context):
        pass


class HalfChamber:
    ROLE = "chamber"

    def __init__(self, params, context):
        pass


class FlowlessChamber:
    """Says it resolves its flows, but offers none of FlowChamber's methods."""
    ROLE = "chamber"
    resolves_flows = True
    atmosphere_pa = 101325.0
    pressure_limit_pa = 3000.0

    def __init__(self, params, context):
        pass

    def volume(self, elongation):
        return 60e-6, 0.0

    def step(self, p, h, duty, valve, volume, dvolume_dp=0.0, volume_rate=0.0):
        return p

    def predict(self, p, h, duty, valve, volume, dvolume_de, elongation_rate):
        return p, 0.0
'''


@pytest.fixture
def new_effects(tmp_path, monkeypatch):
    """... plus its registration: one line per effect in ``effects.REGISTRY``."""
    (tmp_path / "user_effects.py").write_text(textwrap.dedent(BALLAST_MODULE))
    monkeypatch.syspath_prepend(str(tmp_path))
    for name, cls in (("ballast", "Ballast"), ("claws", "Claws"), ("norole", "NoRole"),
                      ("halfchamber", "HalfChamber"), ("flowless", "FlowlessChamber")):
        monkeypatch.setitem(effects.REGISTRY, name, f"user_effects:{cls}")


def test_every_registered_effect_fills_its_role_through_the_protocol():
    scene = worm_sim.load_scene("flat3d", {"incline.angle_deg": "3"})
    assert set(scene.effects) == set(effects.REGISTRY)
    plant = build_plant(scene)
    for name, effect in plant.effects.items():
        assert isinstance(effect, ROLES[effect.ROLE]), name
    assert plant.actuator is plant.bellows
    assert plant.chamber is plant.pneumatics and plant.anchoring is plant.cellular
    assert isinstance(plant.chamber, FlowChamber)      # the dynamic model resolves its flows
    assert plant.ground is plant.friction and plant.contact_model is plant.contact3d


def test_a_role_no_effect_fills_gets_its_stand_in():
    plant = build_plant(build_scene({"effects": {"bellows": {}}}))
    assert plant.pneumatics is None and plant.cellular is None and plant.friction is None
    assert isinstance(plant.chamber, InstantSupply)
    assert isinstance(plant.anchoring, PhaseAnchoring)
    assert isinstance(plant.ground, IdealGround)
    assert plant.contact_model is None
    with pytest.raises(ValueError, match="contact3d"):
        worm_sim.Twin(build_scene({"effects": {"bellows": {}}}), "L3")


def _effect_names_read_off_the_plant(path: Path) -> set[str]:
    """Attributes named after a registered effect that ``path`` reads from ``plant``/``self.plant``."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Attribute) and node.attr in effects.REGISTRY:
            owner = node.value
            if (isinstance(owner, ast.Name) and owner.id == "plant") or (
                    isinstance(owner, ast.Attribute) and owner.attr == "plant"):
                found.add(node.attr)
    return found


def test_tiers_ask_the_plant_for_roles_never_for_an_effect_by_name():
    modules = sorted(TIERS_DIR.glob("*.py"))
    assert len(modules) >= 4
    for path in modules:
        assert _effect_names_read_off_the_plant(path) == set(), path.name


def test_a_new_effect_is_one_module_plus_its_registration(new_effects):
    # the ballast adds to the front's normal load, so L1's extension loses mu_k m_f g / k more
    base = worm_sim.load_scene("flat")
    heavy = worm_sim.load_scene("flat", {"ballast.front_kg": "0.03"})
    plant = build_plant(heavy)
    assert plant.mass_front == pytest.approx(build_plant(base).mass_front + 0.03, rel=1e-12)
    k, g, mu_k = plant.actuator.stiffness, heavy.robot["gravity_m_s2"], 0.125
    steady = run(heavy, "L1", 3)["cycles"][-1]["displacement_mm"] * 1e-3
    free = plant.actuator.free_elongation(heavy.gait["target_pressure_pa"])
    assert steady == pytest.approx(free - mu_k * g * (plant.mass_front + plant.mass_rear) / k, rel=1e-9)
    for tier in ("L2", "L3"):      # every tier picks it up, none was changed
        scene = worm_sim.load_scene("flat3d" if tier == "L3" else "flat", {"ballast.front_kg": "0.03"})
        twin = worm_sim.Twin(scene, tier)
        assert twin.plant.mass_front == pytest.approx(plant.mass_front, rel=1e-12)
        assert twin.step(0.05, 1.0, 0).stable


def test_an_effect_that_fills_no_role_or_a_taken_one_is_refused(new_effects):
    with pytest.raises(SceneError, match=r"effects\.norole: .*no known role"):
        build_plant(build_scene({"effects": {"bellows": {}, "norole": {}}}))
    with pytest.raises(SceneError, match=r"effects\.claws: the 'anchoring' role is already filled"):
        build_plant(build_scene({"effects": {"bellows": {}, "cellular": {}, "claws": {}}}))
    with pytest.raises(SceneError, match=r"effects\.halfchamber: does not implement the 'chamber' "
                       r"role's protocol \(missing: atmosphere_pa, predict, pressure_limit_pa, "
                       r"resolves_flows, step, volume\)"):
        build_plant(build_scene({"effects": {"bellows": {}, "halfchamber": {}}}))
    with pytest.raises(SceneError, match=r"effects\.flowless: resolves its air flows but does not"):
        build_plant(build_scene({"effects": {"bellows": {}, "flowless": {}}}))


def test_the_protocol_check_names_what_isinstance_finds_missing(new_effects):
    # the plant checks roles without isinstance (which would read the effects' __dict__ and
    # slow every later attribute read in a step): the same verdict, member by member
    import user_effects
    half, flowless = user_effects.HalfChamber(None, None), user_effects.FlowlessChamber(None, None)
    plant = build_plant(worm_sim.load_scene("flat3d"))
    for role, protocol in ROLES.items():
        for effect in [*plant.effects.values(), half, flowless]:
            missing = missing_members(effect, protocol)
            assert (not missing) == isinstance(effect, protocol), (role, type(effect).__name__)
            for name in missing:
                assert not hasattr(effect, name)
    assert missing_members(flowless, FlowChamber) == ["flows", "rate", "step_doubled", "time_constant"]


def test_the_stand_in_ground_is_the_ideal_friction_model():
    ideal = build_plant(worm_sim.load_scene("ideal")).ground
    for engaged in (True, False):
        for normal in (0.0, 0.49, 10.0):
            assert IdealGround().limits(engaged, normal) == ideal.limits(engaged, normal)
    assert math.isfinite(IdealGround().limits(True, 1.0)[0])
