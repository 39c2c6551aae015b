"""``python -m worm_sim sweep``: grid files, the tables, the Dask path (a LocalCluster in-process)."""

import csv
import io
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from worm_sim import cli
from worm_sim.batch import design_batch, run_batch
from worm_sim.params import SceneError
from worm_sim.scene import load_scene
from worm_sim.sweep import load_grid, run_sweep

GRID = """\
scene: flat
cycles: 2
parameters:
  incline.angle_deg: {start: 0, stop: 10, num: 3}
  payload.front_kg: [0.01, 0.04]
"""


def _grid(tmp_path, text, name="grid.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_sweep_cli_writes_one_row_per_design_and_matches_the_kernel(tmp_path, capsys):
    grid = _grid(tmp_path, GRID)
    out = tmp_path / "out"
    assert cli.main(["sweep", "--grid", str(grid), "--out", str(out), "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)                    # stdout is the JSON and nothing else
    assert captured.err == ""                             # no bar when stderr is not a TTY
    assert summary["designs"] == 6 and summary["parameters"] == ["incline.angle_deg", "payload.front_kg"]
    with open(out / "designs.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(float(r["incline.angle_deg"]), float(r["payload.front_kg"])) for r in rows] == [
        (a, m) for a in (0.0, 5.0, 10.0) for m in (0.01, 0.04)]
    # the same designs run directly through the kernel give the same table
    batch = design_batch(load_scene("flat"), {
        "incline.angle_deg": [a for a in (0, 5, 10) for _ in range(2)],
        "payload.front_kg": [0.01, 0.04] * 3})
    direct = run_batch(batch, 2)
    for row, status, records in zip(rows, direct.status, direct.records):
        assert int(row["cycles"]) == int(status[0]) == 2
        assert float(row["mean_displacement_mm"]) == pytest.approx(records[:2, 0].mean() * 1e3, rel=1e-12)
        assert row["stable"] == "True"
    with open(out / "cycles.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == 12
    assert json.loads((out / "summary.json").read_text())["designs"] == 6
    # the slope costs displacement: steeper is shorter, at either payload
    disp = {(float(r["incline.angle_deg"]), float(r["payload.front_kg"])): float(r["mean_displacement_mm"])
            for r in rows}
    assert disp[(0.0, 0.01)] > disp[(5.0, 0.01)] > disp[(10.0, 0.01)]


def test_random_sample_is_seeded_and_within_its_ranges(tmp_path):
    text = """\
scene: flat
cycles: 1
sample: {designs: 50, seed: 3}
parameters:
  gait.target_pressure_pa: {start: 2500, stop: 5000}
  bellows.count: [6, 8, 10]
"""
    a = load_grid(_grid(tmp_path, text))
    b = load_grid(_grid(tmp_path, text, "again.yaml"))
    assert a.batch.varied == b.batch.varied and len(a.batch) == 50
    pressures = np.array(a.batch.varied["gait.target_pressure_pa"])
    assert pressures.min() >= 2500 and pressures.max() <= 5000 and np.ptp(pressures) > 1000
    assert set(a.batch.varied["bellows.count"]) == {6, 8, 10}
    other = load_grid(_grid(tmp_path, text.replace("seed: 3", "seed: 4"), "other.yaml"))
    assert other.batch.varied != a.batch.varied


@pytest.mark.parametrize("text, message", [
    ("scene: flat\nparamters: {incline.angle_deg: [1]}\n", r"paramters: unknown grid key"),
    ("scene: flat\nparameters: {incline.slope: [1]}\n", r"incline\.slope: unknown parameter"),
    ("scene: flat\nparameters: {nosuch.key: [1]}\n", r"nosuch\.key: unknown section"),
    ("scene: flat\nparameters: {incline.angle_deg: {start: 5, stop: 0, num: 3}}\n",
     r"parameters\.incline\.angle_deg: stop 0 is below start 5"),
    ("scene: flat\nparameters: {incline.angle_deg: {start: 0, stop: 5, num: 2.5}}\n",
     r"parameters\.incline\.angle_deg\.num: expected a whole number"),
    ("scene: flat\nparameters: {incline.angle_deg: {start: 0, stop: 5}}\n",
     r"parameters\.incline\.angle_deg\.num: missing"),
    ("scene: flat\nparameters: {incline.angle_deg: []}\n", r"parameters\.incline\.angle_deg: the list of values is empty"),
    ("scene: flat\nparameters: {incline.angle_deg: [0, 75]}\n", r"incline\.angle_deg: must be <= 60"),
    ("scene: flat\nsample: {designs: 5}\nparameters: {incline.angle_deg: {start: 0, stop: 5, num: 3}}\n",
     r"parameters\.incline\.angle_deg\.num: unknown range key"),
    ("scene: flat\ncycles: 0\nparameters: {incline.angle_deg: [1]}\n", r"cycles: expected a whole number"),
    ("scene: flat\ntier: L3\nparameters: {incline.angle_deg: [1]}\n", r"tier: the batch kernel runs L0, L1, L2"),
    ("scene: flat3d\nparameters: {incline.angle_deg: [1]}\n", r"effects\.contact3d: not supported"),
    ("scene: nosuchscene\nparameters: {incline.angle_deg: [1]}\n", r"no scene named 'nosuchscene'"),
    ("scene: flat\nparameters: {design.cellular.cs2_angle: [150]}\n",
     r"parameters\.design\.cellular\.cs2_angle: unknown key of design\.cellular \(known: .*cs2_angle_deg"),
    ("scene: flat\nparameters: {design.cells.cs2_angle_deg: [150]}\n",
     r"parameters\.design\.cells\.cs2_angle_deg: the design has no section design\.cells \(known: bellow, cellular"),
    ("scene: flat\nparameters: {design.bellow.count: [6.5]}\n",
     r"parameters\.design\.bellow\.count: expected a whole number"),
    ("scene: flat\nparameters: {design.cellular.cs2_angle_deg: [150], bellows.count: [6]}\n",
     r"parameters\.bellows\.count: set by the reduced model of each design"),
    ("scene: flat\ndesign: nosuch.yaml\nparameters: {incline.angle_deg: [1]}\n", r"design: cannot read"),
])
def test_bad_grid_files_give_named_errors(tmp_path, capsys, text, message):
    grid = _grid(tmp_path, text)
    with pytest.raises(SceneError, match=message):
        load_grid(grid)
    assert cli.main(["sweep", "--grid", str(grid), "--out", str(tmp_path / "o")]) == 2
    assert "error:" in capsys.readouterr().err


def test_dask_local_cluster_gives_the_local_tables(tmp_path, capsys):
    from dask.distributed import LocalCluster

    grid = _grid(tmp_path, GRID)
    sweep = load_grid(grid)
    local, _ = run_sweep(sweep, quiet=True, chunk=2)
    assert cli.main(["sweep", "--grid", str(grid), "--out", str(tmp_path / "local"), "--chunk", "2",
                     "--json"]) == 0
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        remote, timing = run_sweep(sweep, scheduler=cluster.scheduler_address, quiet=True, chunk=2)
        assert cli.main(["sweep", "--grid", str(grid), "--out", str(tmp_path / "dask"), "--chunk", "2",
                         "--scheduler", cluster.scheduler_address, "--json"]) == 0
    assert timing["backend"].startswith("dask ")
    assert np.array_equal(local.records, remote.records)
    assert np.array_equal(local.status, remote.status)
    for table in ("designs.csv", "cycles.csv"):
        assert (tmp_path / "local" / table).read_text() == (tmp_path / "dask" / table).read_text()
    capsys.readouterr()


def test_without_dask_the_scheduler_option_says_what_to_install(tmp_path, monkeypatch):
    sweep = load_grid(_grid(tmp_path, GRID))
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(SceneError, match=r"--scheduler: needs dask\.distributed.*pip install"):
        run_sweep(sweep, scheduler="tcp://127.0.0.1:8786", quiet=True)


def test_batch_bench_reports_both_paths_and_their_ratio(capsys):
    # not a timed test: the numbers are reported, only their consistency is checked
    assert cli.main(["bench", "--batch", "--quick", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["compile_or_cache_load_s"] > 0 and res["cores"] >= 1
    assert [r["designs"] for r in res["rows"]] == [1, 20]
    for row in res["rows"]:
        for name in ("kernel_1", "kernel_all"):
            k = row[name]
            assert k["ratio"] == pytest.approx(k["design_s_per_s"] / row["python"]["design_s_per_s"])
            assert k["design_cycles_per_s"] == pytest.approx(row["designs"] * row["cycles"] / k["wall_s"])
        assert row["kernel_all"]["ratio_same_cores"] == pytest.approx(
            row["kernel_all"]["design_s_per_s"] / row["python_all"]["design_s_per_s"])
        assert row["python_all"]["designs_timed"] == row["python"]["designs_timed"]
        k = row["kernel_1"]
        assert k["ratio_cpu"] == pytest.approx(
            (k["design_s_per_s"] * k["wall_s"] / k["cpu_s"]) / row["python"]["design_s_per_cpu_s"])
    local = res["local_sweep"]
    assert local["designs"] == 20
    timed = {k: v["wall_s"] + v["start_s"] for k, v in local.items() if isinstance(v, dict)}
    assert set(timed) == {"kernel_threads", "local_cluster_threads"}
    assert local["choice"] == min(timed, key=timed.get)


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_shows_designs_rate_and_time_left_on_a_terminal_only(tmp_path, monkeypatch):
    sweep = load_grid(_grid(tmp_path, GRID))
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    run_sweep(sweep, chunk=2)
    shown = terminal.getvalue()
    assert "6/6" in shown and "design/s" in shown and "<" in shown      # done, rate, time left
    quiet = _Terminal()
    monkeypatch.setattr(sys, "stderr", quiet)
    run_sweep(sweep, chunk=2, quiet=True)
    assert quiet.getvalue() == ""


def test_plots_are_written_for_the_varied_parameters(tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["sweep", "--grid", str(_grid(tmp_path, GRID)), "--out", str(out), "--json"]) == 0
    files = json.loads(capsys.readouterr().out)["files"]
    for name in ("displacement.png", "map.png"):
        assert (out / name).read_bytes().startswith(b"\x89PNG") and files[name] == str(out / name)


def test_an_interrupted_sweep_resumes_with_identical_results(tmp_path, monkeypatch):
    import worm_sim.sweep as sweep_module

    sweep = load_grid(_grid(tmp_path, GRID))
    clean, _ = run_sweep(sweep, quiet=True, chunk=2)
    store = tmp_path / "chunks"
    real, calls = sweep_module.run_rows, []

    def dies_on_the_third_chunk(rows, *args, **kwargs):
        calls.append(len(rows))
        if len(calls) == 3:
            raise KeyboardInterrupt("killed mid-sweep")
        return real(rows, *args, **kwargs)
    monkeypatch.setattr(sweep_module, "run_rows", dies_on_the_third_chunk)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(sweep, quiet=True, chunk=2, store=store)
    assert len(list(store.glob("*.npz"))) == 2                 # the finished chunks were kept
    calls.clear()
    monkeypatch.setattr(sweep_module, "run_rows", real)
    resumed, timing = run_sweep(sweep, quiet=True, chunk=2, store=store, resume=True)
    assert timing["resumed_designs"] == 4
    assert np.array_equal(resumed.records, clean.records) and np.array_equal(resumed.status, clean.status)
    # another sweep (other designs) never reuses those chunks, and a run without --resume
    # starts afresh
    other = load_grid(_grid(tmp_path, GRID.replace("num: 3", "num: 4"), "other.yaml"))
    assert run_sweep(other, quiet=True, chunk=2, store=store, resume=True)[1]["resumed_designs"] == 0
    assert run_sweep(sweep, quiet=True, chunk=2, store=store)[1]["resumed_designs"] == 0


def test_resume_from_the_cli(tmp_path, capsys):
    grid, out = _grid(tmp_path, GRID), tmp_path / "out"
    assert cli.main(["sweep", "--grid", str(grid), "--out", str(out), "--chunk", "4", "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert cli.main(["sweep", "--grid", str(grid), "--out", str(out), "--chunk", "4", "--resume", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["resumed_designs"] == 6 and first["resumed_designs"] == 0
    assert first["best"] == again["best"]


@pytest.fixture
def dask_cluster(tmp_path):
    """A Dask cluster started as users start one: ``dask scheduler`` and two ``dask worker``
    processes (no nanny: a killed worker stays dead) from this environment; yields
    (scheduler file, the worker processes) and stops them all."""
    import os
    import subprocess

    dask = str(Path(sys.executable).parent / "dask")
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    file = str(tmp_path / "scheduler.json")
    scheduler = subprocess.Popen([dask, "scheduler", "--scheduler-file", file, "--port", "0",
                                  "--no-dashboard"], env=env, stderr=subprocess.DEVNULL)
    workers = [subprocess.Popen([dask, "worker", "--scheduler-file", file, "--nthreads", "1",
                                 "--no-nanny", "--no-dashboard"], env=env, stderr=subprocess.DEVNULL)
               for _ in range(2)]
    try:
        yield file, workers
    finally:
        for proc in workers + [scheduler]:
            proc.terminate()
        for proc in workers + [scheduler]:
            try:
                proc.wait(3)                  # a graceful close; a stuck one is killed
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def test_a_worker_killed_mid_sweep_loses_no_results(tmp_path, monkeypatch, dask_cluster):
    import os
    import signal
    import threading

    from dask.distributed import Client

    import worm_sim.sweep as sweep_module

    scheduler_file, workers = dask_cluster
    grid = GRID.replace("cycles: 2", "cycles: 10").replace("num: 3", "num: 40")   # 80 designs, ~1 s
    sweep = load_grid(_grid(tmp_path, grid))
    local, _ = run_sweep(sweep, quiet=True, chunk=8)
    first_chunk, save = threading.Event(), sweep_module._ChunkStore.save

    def saved(self, *args):
        save(self, *args)
        first_chunk.set()
    monkeypatch.setattr(sweep_module._ChunkStore, "save", saved)
    with Client(scheduler_file=scheduler_file, timeout=60) as client:
        client.wait_for_workers(2, timeout=60)
        pids = client.run(os.getpid)
        address = client.scheduler.address
        outcome = {}

        def sweep_in_background():
            outcome["result"] = run_sweep(sweep, scheduler=address, quiet=True, chunk=8,
                                          store=tmp_path / "chunks")
        runner = threading.Thread(target=sweep_in_background)
        runner.start()
        assert first_chunk.wait(120)
        busy = [w for w, keys in client.processing().items() if keys]
        assert busy, "no worker was busy after the first chunk: nothing to kill mid-sweep"
        victim = next(p for p in workers if p.pid == pids[busy[0]])
        os.kill(victim.pid, signal.SIGKILL)
        runner.join(300)
    assert victim.wait(10) == -signal.SIGKILL
    remote, _ = outcome["result"]
    assert np.array_equal(local.records, remote.records) and np.array_equal(local.status, remote.status)


def test_a_grid_names_its_tier(tmp_path, capsys):
    grid = _grid(tmp_path, GRID.replace("cycles: 2", "tier: L1\ncycles: 2\nincrements: 3"))
    assert cli.main(["sweep", "--grid", str(grid), "--out", str(tmp_path / "out"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["tier"] == "L1" and summary["increments"] == 3 and summary["max_step_s"] == 5e-3
    sweep = load_grid(grid)
    direct = run_batch(sweep.batch, 2, tier="L1", increments=3)
    swept, _ = run_sweep(sweep, quiet=True)
    assert np.array_equal(direct.records, swept.records)


def test_design_inputs_are_reduced_once_per_distinct_design_and_cached(tmp_path, capsys,
                                                                       monkeypatch):
    # two CS2 angles (one repeated) of config/robot.yaml at one pressure: 2 FE solves; the
    # second sweep, into another folder with the same cache, solves none and gives the same table
    # (both given as relative paths, as a user types them: a scene resolves a relative
    # reduced_model against the scene's folder, so the cache's paths must be absolute)
    monkeypatch.chdir(tmp_path)
    grid = _grid(tmp_path, """\
scene: flat
cycles: 2
parameters:
  design.cellular.cs2_angle_deg: [150, 180, 150]
  gait.target_pressure_pa: [3000]
""")
    cache = tmp_path / "cache"
    runs = []
    for out in ("first", "second"):
        assert cli.main(["sweep", "--grid", str(grid), "--out", out, "--fea-cache", "cache",
                         "--json"]) == 0
        runs.append(json.loads(capsys.readouterr().out))
    assert [r["fea"]["solved"] for r in runs] == [2, 0]
    assert [r["fea"]["cached"] for r in runs] == [0, 2] and runs[0]["fea"]["designs"] == 2
    assert len(list(cache.glob("*.json"))) == 2
    table = (tmp_path / "first" / "designs.csv").read_text()
    assert table == (tmp_path / "second" / "designs.csv").read_text()
    with open(tmp_path / "first" / "designs.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["design.cellular.cs2_angle_deg"]) for r in rows] == [150.0, 180.0, 150.0]
    # each design ran with its own reduced model, the one the FE wrote for its angle
    sweep = load_grid(grid, fea_cache=cache)
    assert sweep.fea["solved"] == 0
    models = [json.loads(Path(p).read_text()) for p in sweep.batch.varied["robot.reduced_model"]]
    assert [m["cellular"]["cs2"]["angle_deg"] for m in models] == [150.0, 180.0, 150.0]
    gap = load_scene("flat").effects["cellular"]["gap_m"]
    reach = [m["cellular"]["cs2"]["output_m"][-1] for m in models]
    assert reach[0] > gap > reach[1]          # at 180 deg the rear pad no longer reaches the ground
    disp = [float(r["mean_displacement_mm"]) for r in rows]
    assert disp[0] == disp[2] and disp[0] > 1.5 * disp[1]
    # and the kernel ran them as the Python twin does
    from worm_sim.runner import run

    for i in range(2):
        ref = run(sweep.batch.scene_of(i), "L2", 2)
        assert disp[i] == pytest.approx(np.mean([c["displacement_mm"] for c in ref["cycles"]]), rel=1e-9)


CRITICAL_GRID = """\
scene: flat
cycles: 2
set: {friction.mu_kinetic_pad: 0.45}
outputs: [critical_slope_deg]
parameters:
  friction.mu_static_pad: [0.5, 0.9]
  payload.front_kg: [0.0, 0.04]
"""


def test_the_critical_slope_brackets_where_the_python_twin_stops_climbing(tmp_path, capsys):
    from worm_sim.runner import run
    from worm_sim.sweep import CLIMB_FRACTION, CRITICAL_SLOPE_TOL_DEG

    grid = _grid(tmp_path, CRITICAL_GRID)
    out = tmp_path / "out"
    assert cli.main(["sweep", "--grid", str(grid), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["outputs"] == ["critical_slope_deg"]
    with open(out / "designs.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    slopes = {}
    for row in rows:
        mu, payload = float(row["friction.mu_static_pad"]), float(row["payload.front_kg"])
        critical = float(row["critical_slope_deg"])
        slopes[(mu, payload)] = critical
        # no pad holds its own end beyond the angle of friction
        assert 0.0 < critical < np.degrees(np.arctan(mu))
        # the readable Python L2 climbs just below it and stops just above it
        base = {"friction.mu_kinetic_pad": "0.45", "friction.mu_static_pad": str(mu),
                "payload.front_kg": str(payload)}

        def mean_mm(angle):
            res = run(load_scene("flat", {**base, "incline.angle_deg": str(angle)}), "L2", 2)
            ok = res["stable"] and not res["fault"] and len(res["cycles"]) == 2
            return sum(c["displacement_mm"] for c in res["cycles"]) / 2 if ok else -np.inf

        floor = CLIMB_FRACTION * mean_mm(0.0)
        assert mean_mm(critical - 0.5) > floor
        assert mean_mm(critical + CRITICAL_SLOPE_TOL_DEG + 0.5) <= floor
    assert slopes[(0.5, 0.0)] < slopes[(0.9, 0.0)]        # more grip, steeper
    assert summary["critical_slope_deg_range"] == [min(slopes.values()), max(slopes.values())]


def test_the_critical_slope_cannot_be_asked_with_a_varied_slope(tmp_path):
    with pytest.raises(SceneError, match=r"outputs: critical_slope_deg finds the slope itself"):
        load_grid(_grid(tmp_path, GRID + "outputs: [critical_slope_deg]\n"))
    with pytest.raises(SceneError, match=r"outputs: expected a list of critical_slope_deg"):
        load_grid(_grid(tmp_path, GRID + "outputs: [lift]\n"))


def test_the_l1_critical_slope_is_the_static_force_balance(tmp_path):
    # equal ends: pushing, the rear pad holds the bellows force that drags the front casing
    # uphill plus its own end's weight along the slope, mu_pad N >= mu_casing N + 2 m g sin a,
    # with N = m g cos a: tan a = (mu_pad - mu_casing) / 2
    from worm_sim.sweep import CRITICAL_SLOPE_TOL_DEG, critical_slopes

    sweep = load_grid(_grid(tmp_path, """\
scene: flat
tier: L1
cycles: 3
set: {friction.mu_kinetic_pad: 0.5, friction.mu_static_casing: 0.2}
outputs: [critical_slope_deg]
parameters:
  friction.mu_static_pad: [0.6, 0.75, 0.9]
"""))
    slopes = critical_slopes(sweep)
    for mu, slope in zip((0.6, 0.75, 0.9), slopes):
        assert slope == pytest.approx(np.degrees(np.arctan((mu - 0.2) / 2)), abs=2 * CRITICAL_SLOPE_TOL_DEG)
