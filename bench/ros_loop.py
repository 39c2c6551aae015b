"""Benchmark of the closed loop through ROS: what speed costs in accuracy and reproducibility.

    .venv/bin/python bench/ros_loop.py [--cycles N] [--repeats R] [--factors 1,5,20]
                                       [--step-periods 0.005,0.01,0.02,0.05]
                                       [--first-domain 180] [--json]

For each mode it runs ``worm_bringup`` ``R`` times, each on a ROS domain of its own (from
``--first-domain`` on, one after another), and prints:
  - free-running at each requested real-time factor, and lockstep as fast as the messages go
    (``--lockstep --real-time-factor 0``) at each twin step period;
  - the requested and the reached real-time factor (``achieved_real_time_factor``: /clock
    against the wall clock, from the goal to its result);
  - the overshoot: the highest peak of any cycle against the 3 kPa target, in %;
  - the run-to-run spread: the largest difference between two runs of the same cycle's
    displacement, in mm (lockstep: 0 to the last digit);
  - the loop's rate: twin steps per wall second, and messages per wall second over the bag;
  - what the control step costs in accuracy: each cycle's displacement against the offline
    runner's with the same control step and the pump's own cut-off (``worm_sim.runner.run``,
    ``plant_cutoff``: the lockstep system computes exactly that), in %, and against the
    offline runner at the finest control step (``FINEST_STEP_S``), in mm, with the mean
    cycle's duration in sim time.
It prints numbers; it asserts nothing. A run takes 10-30 s.
"""
from __future__ import annotations

import argparse
import functools
import json
import os
import pathlib
import subprocess
import sys
import tempfile

from rosbags.highlevel import AnyReader

from worm_sim import load_scene, runner

ROOT = pathlib.Path(__file__).resolve().parents[1]

TARGET_KPA = 3.0
#: the first ROS domain of the runs, away from the test suite's (tests/conftest.py: from 100)
FIRST_DOMAIN = 180
#: the highest ROS domain Fast DDS's port mapping allows
LAST_DOMAIN = 232
#: s, the control step of the offline run every control step is compared with
FINEST_STEP_S = 0.001


def run_once(mode: dict, cycles: int, domain: int, folder: pathlib.Path) -> dict:
    """One bringup run; its summary, with the bag's message count."""
    args = [sys.executable, '-m', 'worm_ros.bringup', '--cycles', str(cycles),
            '--runs-dir', str(folder), '--run-name', 'run',
            '--real-time-factor', str(mode['factor']),
            '--node-arg', f'worm_sim_node:step_period_s:={mode["step_s"]}']
    if mode['lockstep']:
        args.append('--lockstep')
    done = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=600,
                          env={**os.environ, 'ROS_DOMAIN_ID': str(domain)})
    if done.returncode != 0:
        raise SystemExit(f'ros_loop: {mode["name"]} failed:\n{done.stderr[-2000:]}')
    summary = json.loads((folder / 'run' / 'summary.json').read_text())
    with AnyReader([folder / 'run' / 'bag']) as reader:
        summary['messages'] = reader.message_count
    return summary


@functools.cache
def offline_displacements_mm(cycles: int, step_s: float) -> list[float]:
    """Each cycle's displacement (mm) of the offline runner at control step ``step_s``."""
    done = runner.run(load_scene('flat'), 'L2', cycles, control_dt_s=step_s, plant_cutoff=True)
    return [c['displacement_mm'] for c in done['cycles']]


def measure(mode: dict, cycles: int, repeats: int, domain: int) -> dict:
    runs = []
    for repeat in range(repeats):
        with tempfile.TemporaryDirectory() as folder:
            runs.append(run_once(mode, cycles, domain + repeat, pathlib.Path(folder)))
    displacements = [[c['displacement_mm'] for c in run['cycles']] for run in runs]
    spread = max((max(column) - min(column) for column in zip(*displacements)), default=0.0)
    peaks = [c['peak_pressure_kpa'] for run in runs for c in run['cycles']]
    sim_s = [sum(c['duration_s'] for c in run['cycles']) for run in runs]
    crawl_wall_s = [s / run['achieved_real_time_factor'] for s, run in zip(sim_s, runs)]
    offline = offline_displacements_mm(cycles, mode['step_s'])
    finest = offline_displacements_mm(cycles, FINEST_STEP_S)
    return {
        'mode': mode['name'], 'requested_rtf': mode['factor'], 'step_period_s': mode['step_s'],
        'reached_rtf': [run['achieved_real_time_factor'] for run in runs],
        'overshoot_pct': 100.0 * (max(peaks) / TARGET_KPA - 1.0),
        'undershoot_pct': 100.0 * (1.0 - min(peaks) / TARGET_KPA),
        'spread_mm': spread,
        'identical_runs': all(run['cycles'] == runs[0]['cycles'] for run in runs),
        'steps_per_wall_s': [s / mode['step_s'] / w for s, w in zip(sim_s, crawl_wall_s)],
        'messages_per_wall_s': [run['messages'] / w for run, w in zip(runs, crawl_wall_s)],
        'vs_offline_pct': max(100.0 * abs(d / o - 1.0) for run_d in displacements
                              for d, o in zip(run_d, offline, strict=True)),
        'vs_finest_mm': max(abs(d - f) for run_d in displacements
                            for d, f in zip(run_d, finest, strict=True)),
        'cycle_s': sum(sim_s) / len(sim_s) / cycles,
    }


def floats(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(',')]
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a comma-separated list of numbers')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--cycles', type=int, default=3)
    parser.add_argument('--repeats', type=int, default=2)
    parser.add_argument('--factors', type=floats, default=[1.0, 5.0, 20.0],
                        help='free-running real-time factors to request')
    parser.add_argument('--step-periods', type=floats, default=[0.005, 0.01, 0.02, 0.05],
                        help='twin step periods (s) of the lockstep runs')
    parser.add_argument('--first-domain', type=int, default=FIRST_DOMAIN,
                        help='ROS domain of the first run; each run takes the next one')
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    modes = [{'name': 'free', 'factor': f, 'lockstep': False, 'step_s': 0.005}
             for f in args.factors]
    modes += [{'name': 'lockstep', 'factor': 0.0, 'lockstep': True, 'step_s': s}
              for s in args.step_periods]
    last = args.first_domain + len(modes) * args.repeats - 1
    if not 0 <= args.first_domain <= last <= LAST_DOMAIN:
        parser.error(f'--first-domain {args.first_domain}: the runs would take domains '
                     f'{args.first_domain} to {last}, outside 0 to {LAST_DOMAIN}')
    rows = [measure(mode, args.cycles, args.repeats, args.first_domain + args.repeats * i)
            for i, mode in enumerate(modes)]
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print(f'{args.cycles} cycles, {args.repeats} runs per mode, target {TARGET_KPA:g} kPa')
    print(f'{"mode":>8} {"step s":>6} {"asked":>5} {"reached":>13} {"over %":>6} '
          f'{"under %":>7} {"spread mm":>9} {"same":>4} {"steps/s":>13} {"msgs/s":>13} '
          f'{"vs off %":>8} {f"vs {FINEST_STEP_S * 1e3:g}ms mm":>9} {"cycle s":>7}')
    for r in rows:
        def span(values, fmt):
            return f'{min(values):{fmt}}-{max(values):{fmt}}'
        asked = 'max' if r['requested_rtf'] == 0 else f'{r["requested_rtf"]:g}'
        print(f'{r["mode"]:>8} {r["step_period_s"]:>6g} {asked:>5} '
              f'{span(r["reached_rtf"], ".2f"):>13} {r["overshoot_pct"]:>6.2f} '
              f'{r["undershoot_pct"]:>7.2f} {r["spread_mm"]:>9.4f} '
              f'{"yes" if r["identical_runs"] else "no":>4} '
              f'{span(r["steps_per_wall_s"], ".0f"):>13} {span(r["messages_per_wall_s"], ".0f"):>13} '
              f'{r["vs_offline_pct"]:>8.4f} {r["vs_finest_mm"]:>9.4f} {r["cycle_s"]:>7.3f}')


if __name__ == '__main__':
    main()
