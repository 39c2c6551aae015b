"""The fidelity ladder: one interface, consistent tiers, L3 on MuJoCo, the bench's orders."""

import pytest

import worm_sim
from worm_sim.bench import run_bench
from worm_sim.plant import build_plant
from worm_sim.runner import run


def test_ladder_orders_the_losses():
    scene = worm_sim.load_scene("flat")
    d = {t: run(scene, t, 3)["cycles"][-1]["displacement_mm"] for t in ("L0", "L1", "L2")}
    free_mm = build_plant(scene).actuator.free_elongation(scene.gait["target_pressure_pa"]) * 1e3
    assert d["L0"] == pytest.approx(free_mm, rel=1e-12)    # ideal anchors: the free elongation
    assert d["L1"] < d["L0"] and d["L2"] < d["L0"]
    assert d["L2"] == pytest.approx(d["L1"], rel=0.02)      # dynamics add little at 3 kPa


def test_l0_and_l1_quasi_static_path_equals_their_stepped_path():
    scene = worm_sim.load_scene("ideal")
    bellows = build_plant(scene).actuator
    for tier in ("L0", "L1"):
        fast = run(scene, tier, 2)["cycles"][-1]
        stepped = run(scene, tier, 2, closed_loop=True)["cycles"][-1]
        # stepped: the gait stops at the first sample above 3 kPa, so the peak is a bit higher,
        # and the lagged vent leaves a few um of the stroke when CONTRACTED settles
        free = bellows.free_elongation(stepped["peak_pressure_kpa"] * 1e3) * 1e3
        assert fast["displacement_mm"] == pytest.approx(
            bellows.free_elongation(scene.gait["target_pressure_pa"]) * 1e3, rel=1e-12)
        assert stepped["elongation_mm"] == pytest.approx(free, rel=1e-9)
        assert stepped["displacement_mm"] == pytest.approx(free, rel=2e-3)


def test_l3_crawls_like_l2():
    scene = worm_sim.load_scene("flat3d")
    l3 = run(scene, "L3", 2)
    assert l3["stable"] and l3["fault"] == ""
    l2 = run(scene, "L2", 2)
    assert l3["cycles"][-1]["displacement_mm"] == pytest.approx(l2["cycles"][-1]["displacement_mm"], rel=0.05)
    twin = worm_sim.Twin(scene, "L3")
    for _ in range(40):
        s = twin.step(0.01, 1.0, 0)
    data = twin.tier.data
    lowest = min(data.geom_xpos[i][2] - twin.tier.model.geom_size[i][2]
                 for i in range(1, twin.tier.model.ngeom))
    assert lowest > -5e-4                                    # soft contact, no pad through the ground
    assert s.rear_anchor and not s.front_anchor


def test_bench_reports_and_its_orders(tmp_path):
    res = run_bench(out_dir=tmp_path, quick=True)
    assert (tmp_path / "bench.csv").is_file()
    assert res["files"]["png"] is None or (tmp_path / "bench.png").is_file()
    tiers = res["tiers"]
    assert set(tiers) == {"L0", "L1", "L2", "L3"}
    assert 0.9 < res["pneumatics_closed_form"]["order"] < 1.1      # backward Euler: first order
    for name, tier in tiers.items():                              # fixed-step tiers converge in h
        if name != "L2":
            assert tier["order_pressure"] is not None and tier["order_pressure"] > 0.5, name
    # L2's step is only an upper bound: its accuracy guard keeps 1 % at any max step
    l2 = [r for r in res["rows"] if r["tier"] == "L2"]
    assert all(r["disp_err"] < 0.01 and r["p_err"] < 0.01 for r in l2)
    assert all(r["stable"] for r in res["rows"])


def test_l1_cycle_is_exact_at_any_number_of_pressure_increments():
    for name in ("flat", "incline"):
        scene = worm_sim.load_scene(name)
        ref = run(scene, "L1", 3, increments=64)["cycles"]
        for n in (1, 2, 8):
            got = run(scene, "L1", 3, increments=n)["cycles"]
            assert [c["displacement_mm"] for c in got] == pytest.approx(
                [c["displacement_mm"] for c in ref], rel=1e-12)


def test_l2_tends_to_l1_when_driven_slowly():
    # the dynamic excess of lost elongation (inertia) shrinks as the pump slows down
    excess = []
    for duty in ("1.0", "0.3", "0.1"):
        scene = worm_sim.load_scene("flat", {"gait.inflate_duty": duty, "gait.inflate_timeout_s": "30"})
        lost = {t: run(scene, t, 2, closed_loop=True)["cycles"][-1]["lost_elongation_mm"]
                for t in ("L1", "L2")}
        excess.append(lost["L2"] - lost["L1"])
    assert excess[0] > excess[1] > excess[2] > 0.0
    assert excess[2] < 0.03 * 0.276
