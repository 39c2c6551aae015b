"""Command line: ``python -m worm_sim {model,poisson,run,sweep,calibrate,bench,render,params,fea} ... [--json]``.

Every command prints a human-readable summary, or one JSON object with ``--json``. The long
ones (``bench``, ``sweep``, ``fea study``, ``fea bench``) show a progress bar on stderr when it
is a terminal, and none with ``--json`` (:mod:`worm_sim.progress`). Exit
status: 0 done; 1 a run went unstable or its gait faulted (``sweep``: a design went unstable;
designs whose gait faults are results, counted in its summary); 2 bad input (a scene, a ``--set``
value, an argument, or a bag ``calibrate`` cannot use), with a message naming the key and the
value (for a bag: the missing topic or the time range); ``render``: 1 also when no
offscreen OpenGL works for the 3D view. Results outside an
effect's validity range carry ``warnings`` (and ``warning:`` lines in the text).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .params import Param, SceneError, output_dir
from .scene import load_scene, parse_overrides
from .static import poisson_ratio


def _arg(kind: type, unit: str, lo: float | None = None, hi: float | None = None,
         lo_open: bool = False):
    """An argparse ``type`` that checks like a scene parameter (finite, whole, in range)."""
    param = Param("", unit, None, "", kind=kind, lo=lo, hi=hi, lo_open=lo_open)

    def parse(text: str):
        try:
            return param.convert(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    parse.__name__ = kind.__name__
    return parse


def _scene_args(p: argparse.ArgumentParser, default: str | None) -> None:
    p.add_argument("--scene", default=default, required=default is None,
                   help="scene name (config/scenes/NAME.yaml) or path to a YAML file")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene parameter, e.g. friction.mu_static_pad=0.8 (repeatable)")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m worm_sim", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("model", help="the paper's static model at one pressure")
    p.add_argument("--pressure-kpa", type=_arg(float, "kPa", lo=0.0), required=True,
                   help="static gauge pressure [kPa]")
    _scene_args(p, "flat")
    p.add_argument("--json", action="store_true")
    p = sub.add_parser("poisson", help="the paper's Poisson's-ratio fit and its inverse")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--angle-deg", type=_arg(float, "deg", lo=0.0, hi=360.0, lo_open=True),
                   help="unit-cell interior angle [deg], 0 to 360 (the fit: 120 to 240)")
    g.add_argument("--ratio", type=_arg(float, "1", lo=poisson_ratio(360.0), hi=poisson_ratio(0.0)),
                   help="Poisson's ratio (gives the angle)")
    p.add_argument("--json", action="store_true")
    p = sub.add_parser("run", help="crawl N cycles on a scene with one tier")
    _scene_args(p, None)
    p.add_argument("--cycles", type=_arg(int, "cycles", lo=1), required=True)
    p.add_argument("--tier", default="L2", choices=("L0", "L1", "L2", "L3"))
    p.add_argument("--control-dt", type=_arg(float, "s", lo=0.0, hi=1.0, lo_open=True), default=0.01,
                   help="gait control period [s], up to 1 s")
    p.add_argument("--max-step", type=_arg(float, "s", lo=0.0, hi=1.0, lo_open=True), default=None,
                   help="tier's internal step [s], up to 1 s")
    p.add_argument("--increments", type=_arg(int, "steps", lo=1, hi=100000), default=2,
                   help="L1 pressure steps per ramp (exact for monotone ramps; more only matter "
                        "if the anchors switch mid-ramp while an end slides)")
    p.add_argument("--closed-loop", action="store_true",
                   help="step L0/L1 in time through the gait too (default: per-cycle quasi-static)")
    p.add_argument("--plant-cutoff", action="store_true",
                   help="the pump cuts itself at the target at the tier's internal step, as in "
                        "the ROS system (default: at the control step after the sample)")
    p.add_argument("--json", action="store_true")
    p = sub.add_parser("sweep", help="many designs through the compiled batch kernel (L0, L1, L2)")
    p.add_argument("--grid", required=True, help="grid file (config/sweeps/NAME.yaml, see worm_sim.sweep)")
    p.add_argument("--out", required=True, help="folder for designs.csv, cycles.csv, summary.json")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter of the grid's base scene (repeatable)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on this Dask scheduler, e.g. tcp://host:8786 (default: all local cores)")
    p.add_argument("--threads", type=_arg(int, "threads", lo=1), default=None,
                   help="local cores to use (default: all)")
    p.add_argument("--chunk", type=_arg(int, "designs", lo=1), default=64,
                   help="designs per chunk (the unit of progress and of a Dask task)")
    p.add_argument("--resume", action="store_true",
                   help="keep the chunks an interrupted run of the same sweep wrote to OUT/chunks")
    p.add_argument("--fea-cache", default=None, metavar="DIR",
                   help="folder of the reduced models of the grid's design.* inputs, one FE "
                        "solve per distinct design (default: OUT/reduced_models)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress bar (it is off with --json, and off a terminal)")
    p.add_argument("--json", action="store_true")
    p = sub.add_parser("calibrate", help="fit scene parameters to a bag recorded by worm_recorder")
    p.add_argument("--bag", required=True, help="rosbag2 folder (MCAP or sqlite3) of worm_recorder")
    p.add_argument("--out", required=True, metavar="FILE.yaml",
                   help="scene overlay to write (section.key: value); FILE.json (errors, "
                        "correlations, RMS) and FILE.png (pressure before/after) beside it")
    p.add_argument("--params", default=None, metavar="KEY,KEY,...",
                   help="parameters to fit (default: what the bag identifies: the pneumatics "
                        "from pressure, compliance and casing friction from positions)")
    _scene_args(p, "flat")
    p.add_argument("--tier", default="L2", choices=("L0", "L1", "L2", "L3"))
    p.add_argument("--command-delay-s", type=_arg(float, "s", lo=0.0, hi=0.5), default=None,
                   help="delay from a command's stamp to its effect [s] (default: fitted)")
    p.add_argument("--reading-lag-s", type=_arg(float, "s", lo=0.0, hi=0.5), default=None,
                   help="how late the bag's pressure reads a ramp [s] (default: the pump "
                        "board's filter, 3 ms, for a serial-backend bag; 0 for the twin's)")
    p.add_argument("--max-step-s", type=_arg(float, "s", lo=0.0, lo_open=True), default=None,
                   help="the replay's internal step bound [s] (default: the tier's)")
    p.add_argument("--pressure-noise-pa", type=_arg(float, "Pa", lo=0.0, lo_open=True),
                   default=None, help="pressure measurement noise [Pa] (default: one count of "
                                      "the board's 10-bit ADC, 54.3 Pa, as a uniform error: "
                                      "15.7 Pa)")
    p.add_argument("--position-noise-m", type=_arg(float, "m", lo=0.0, lo_open=True),
                   default=None, help="position measurement noise [m] (default 1e-4)")
    p.add_argument("--max-relative-error", type=_arg(float, "1", lo=0.0, lo_open=True),
                   default=None, help="a parameter whose relative standard error would exceed "
                                      "this is reported unidentifiable, not fitted (default 0.1)")
    p.add_argument("--json", action="store_true")
    p = sub.add_parser("bench", help="accuracy against cost of every tier and step size")
    p.add_argument("--out", default="results", help="folder for bench.csv and bench.png")
    p.add_argument("--quick", action="store_true", help="fewer step sizes and cycles (for tests)")
    p.add_argument("--batch", action="store_true",
                   help="instead: the per-design Python loop against the compiled batch kernel")
    p.add_argument("--json", action="store_true")
    p = sub.add_parser("render", help="draw a crawl to a GIF (MP4 too with ffmpeg), or a PNG still")
    _scene_args(p, "flat3d")
    p.add_argument("--tier", default=None, choices=("L0", "L1", "L2", "L3"),
                   help="default: L3 if the scene has contact3d, else L2")
    p.add_argument("--cycles", type=_arg(int, "cycles", lo=1, hi=10000), default=2)
    p.add_argument("--out", required=True,
                   help="file to write: NAME.gif (and NAME.mp4 beside it when an encoder is "
                        "available), NAME.mp4, or NAME.png (the last frame)")
    p.add_argument("--width", type=_arg(int, "px", lo=64, hi=4096), default=640)
    p.add_argument("--height", type=_arg(int, "px", lo=64, hi=4096), default=360)
    p.add_argument("--fps", type=_arg(float, "frames/s", lo=1.0, hi=120.0), default=30.0,
                   help="frames per second of sim time (and of the video)")
    p.add_argument("--frames", type=_arg(int, "frames", lo=1), default=None,
                   help="stop after this many frames (default: the whole crawl)")
    p.add_argument("--view", default=None, choices=("3d", "2d"),
                   help="3d: MuJoCo offscreen (tier L3); 2d: matplotlib side view from any "
                        "tier (default: 3d for L3, else 2d)")
    p.add_argument("--json", action="store_true")
    p = sub.add_parser("params", help="every scene parameter with unit, default and range")
    p.add_argument("--json", action="store_true")
    sub.add_parser("fea", help="finite-element tools (worm_sim.fea), arguments passed through",
                   add_help=False)
    return ap


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "fea":
        return _fea(argv[1:])
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:          # argparse: usage errors (2, message printed) or --help (0)
        return int(exc.code or 0)
    from .render.gl import GLUnavailableError

    try:
        result, text = _COMMANDS[args.command](args)
    except (SceneError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except GLUnavailableError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    text += "".join(f"\nwarning: {w}" for w in result.get("warnings", ()))
    print(json.dumps(result, indent=2) if args.json else text)
    if args.command in ("run", "render") and (not result["stable"] or result["fault"]):
        return 1
    if args.command == "sweep" and result["unstable"]:
        return 1
    return 0


def _fea(rest: list[str]) -> int:
    try:
        from .fea.cli import main as fea_main
    except ImportError as exc:
        print(f"error: the fea tools are not available (worm_sim.fea.cli: {exc})", file=sys.stderr)
        return 2
    return int(fea_main(rest) or 0)


def _model(args) -> tuple[dict, str]:
    from .scene import build_plant
    from .static import static_model
    from .validity import Monitor, bellows_pressure_range, operating_pressure_warning

    scene = load_scene(args.scene, parse_overrides(args.overrides))
    pressure_pa = args.pressure_kpa * 1e3
    res = static_model(scene, pressure_pa)
    text = "\n".join(f"{k:26s} {v}" for k, v in res.items())
    plant = build_plant(scene)
    warnings = list(Monitor(plant).observe(pressure_pa, res["elongation_mm"] * 1e-3))
    if pressure_pa < bellows_pressure_range(plant)[0]:     # above the range: observed already
        warnings += filter(None, [operating_pressure_warning(plant, pressure_pa, "pressure_pa")])
    res["warnings"] = warnings
    return res, text


def _poisson(args) -> tuple[dict, str]:
    from .static import poisson_angle
    from .validity import POISSON_FIT_ANGLE

    if args.angle_deg is not None:
        res = {"angle_deg": args.angle_deg, "poisson_ratio": poisson_ratio(args.angle_deg)}
    else:
        res = {"poisson_ratio": args.ratio, "angle_deg": poisson_angle(args.ratio)}
    res["fit"] = "v = -0.028 * angle_deg + 5.16538"
    res["warnings"] = ([] if POISSON_FIT_ANGLE.contains(res["angle_deg"])
                       else [POISSON_FIT_ANGLE.warning(res["angle_deg"])])
    return res, f"angle {res['angle_deg']:.3f} deg  <->  Poisson's ratio {res['poisson_ratio']:.5f}"


def _run(args) -> tuple[dict, str]:
    from .runner import run

    scene = load_scene(args.scene, parse_overrides(args.overrides))
    res = run(scene, args.tier, args.cycles, args.control_dt, args.max_step, args.increments,
              True if args.closed_loop else None, args.plant_cutoff)
    lines = [f"scene {res['scene']}  tier {res['tier']}  ({res['mode']})",
             f"{'cycle':>5} {'disp mm':>8} {'elong mm':>8} {'slip ext':>8} {'slip con':>8} "
             f"{'lost mm':>8} {'peak kPa':>8} {'dur s':>6}"]
    shown = res["cycles"] if len(res["cycles"]) <= 20 else res["cycles"][:10] + res["cycles"][-5:]
    for c in shown:
        lines.append(f"{c['cycle']:5d} {c['displacement_mm']:8.3f} {c['elongation_mm']:8.3f} "
                     f"{c['backslip_extension_mm']:8.3f} {c['backslip_contraction_mm']:8.3f} "
                     f"{c['lost_elongation_mm']:8.3f} {c['peak_pressure_kpa']:8.3f} {c['duration_s']:6.2f}")
    tot = res["totals"]
    lines.append(f"total {tot['displacement_mm']:.3f} mm over {tot['cycles']} cycles; sim {res['sim_time_s']:.2f} s, "
                 f"wall {res['wall_time_s']:.3f} s ({res['real_time_factor']:.0f}x real time, "
                 f"{res['cycles_per_s']:.0f} cycles/s); stable {res['stable']} {res['unstable_reason']}"
                 + (f"; fault: {res['fault']}" if res["fault"] else ""))
    return res, "\n".join(lines)


def _sweep(args) -> tuple[dict, str]:
    from .sweep import critical_slopes, format_summary, load_grid, run_sweep, write_results

    out_dir = output_dir("--out", args.out)
    fea_cache = Path(args.fea_cache) if args.fea_cache else out_dir / "reduced_models"
    quiet = args.quiet or args.json
    sweep = load_grid(args.grid, parse_overrides(args.overrides), fea_cache, quiet)
    result, timing = run_sweep(sweep, args.scheduler, args.threads, args.chunk, quiet,
                               out_dir / "chunks", args.resume)
    outputs = {}
    if "critical_slope_deg" in sweep.outputs:
        outputs["critical_slope_deg"] = critical_slopes(sweep, args.threads)
    summary = write_results(sweep, result, timing, out_dir, outputs)
    return summary, format_summary(summary)


def _calibrate(args) -> tuple[dict, str]:
    from .calibration import calibrate, format_result, write_outputs
    from .recording import read_bag

    out = Path(args.out)
    if out.suffix not in (".yaml", ".yml"):
        raise SceneError(f"--out {args.out!r}: the overlay is YAML, name it FILE.yaml")
    scene = load_scene(args.scene, parse_overrides(args.overrides))
    recording = read_bag(args.bag)
    keys = [k.strip() for k in args.params.split(",") if k.strip()] if args.params else None
    options = {name: getattr(args, name) for name in ("command_delay_s", "pressure_noise_pa",
                                                     "position_noise_m", "max_relative_error",
                                                     "reading_lag_s", "max_step_s")
               if getattr(args, name) is not None}
    result = calibrate(scene, recording, keys, args.tier, **options)
    files = write_outputs(result, out, recording, scene)
    report = result.to_dict() | {"files": {k: str(v) for k, v in files.items()}}
    return report, format_result(result, files)


def _bench(args) -> tuple[dict, str]:
    if args.batch:
        from .batch.bench import format_batch_bench, run_batch_bench

        res = run_batch_bench(quick=args.quick, quiet=args.json)
        return res, format_batch_bench(res)
    from .bench import format_table, run_bench

    res = run_bench(out_dir=output_dir("--out", args.out), quick=args.quick, quiet=args.json)
    return res, format_table(res)


def _render(args) -> tuple[dict, str]:
    from .render import render_crawl
    from .render.video import NO_ENCODER, mp4_encoder, write_gif, write_mp4, write_png

    out = Path(args.out)
    if out.suffix.lower() not in (".gif", ".mp4", ".png"):
        raise ValueError(f"--out: {out} must end in .gif, .mp4 or .png")
    if not out.parent.is_dir():
        raise ValueError(f"--out: folder {out.parent} does not exist")
    encoder = mp4_encoder()
    if out.suffix.lower() == ".mp4" and encoder is None:
        raise ValueError(f"--out: {out}: {NO_ENCODER}; write a .gif instead")
    scene = load_scene(args.scene, parse_overrides(args.overrides))
    tier = args.tier or ("L3" if "contact3d" in scene.effects else "L2")
    try:
        rendering = render_crawl(scene, tier, args.cycles, args.width, args.height, args.fps,
                                 args.frames, args.view)
    except ValueError as exc:   # name the option of an argument render_crawl refused
        named = str(exc).split(":")[0] in ("cycles", "width", "height", "fps", "frames", "view",
                                           "tier")
        raise ValueError(f"--{exc}" if named else str(exc)) from None
    written, notes = [], []
    suffix = out.suffix.lower()
    if suffix == ".png":
        write_png(rendering.frames[-1], out)
        written.append(out)
    if suffix == ".gif":
        write_gif(rendering.frames, out, args.fps)
        written.append(out)
    if suffix == ".mp4" or (suffix == ".gif" and encoder is not None):
        mp4 = out.with_suffix(".mp4")
        write_mp4(rendering.frames, mp4, args.fps, encoder)
        written.append(mp4)
    elif suffix == ".gif":
        notes.append(f"note: {NO_ENCODER}: wrote the GIF only")
    how = (f"MuJoCo offscreen ({rendering.gl_backend.upper()})" if rendering.view == "3d"
           else "2D side view")
    res = {"scene": scene.name, "tier": tier, "view": rendering.view,
           "gl_backend": rendering.gl_backend, "written": [str(p) for p in written],
           "frames": len(rendering.frames), "width": args.width, "height": args.height,
           "fps": args.fps, "sim_time_s": rendering.times_s[-1],
           "robot_boxes_px": rendering.robot_boxes_px, "caption_box_px": rendering.caption_box_px,
           "stable": rendering.stable, "fault": rendering.fault, "notes": notes}
    lines = [f"wrote {', '.join(map(str, written))}: {len(rendering.frames)} frames, "
             f"{args.width}x{args.height} at {args.fps:g} fps, {rendering.times_s[-1]:.2f} s of "
             f"scene {scene.name}, tier {tier}, {how}", *notes]
    if rendering.fault or not rendering.stable:
        lines.append(f"the crawl stopped early: {rendering.fault}")
    return res, "\n".join(lines)


def _params(args) -> tuple[dict, str]:
    from . import gait, robot
    from .effects import REGISTRY, effect_params
    from .validity import PARAMETER_RANGES, ValidRange

    groups = [robot.PARAMS, gait.PARAMS] + [effect_params(n) for n in REGISTRY]
    rows = [row for g in groups for row in g.describe()]
    text = "\n".join(f"{r['key']:38s} {str(r['default']):>12s} {r['unit']:12s} {r['doc']}" for r in rows)
    ranges = [r.to_dict() for effect in REGISTRY for r in PARAMETER_RANGES.get(effect, ())]
    text += "\n\nvalidated ranges (a scene outside them runs with a warning):\n" + "\n".join(
        f"{r['effect']:11s} {r['key']:32s} {ValidRange(**r).span():22s} {r['basis']}" for r in ranges)
    text += ("\nstate: the chamber pressure up to 12 kPa (bellows) and within 20 kPa of the "
             "atmosphere (dynamic pneumatics); the elongation up to bellows.count x "
             "bellows.bellow_stroke_limit_m")
    return {"params": rows, "validated_ranges": ranges}, text


_COMMANDS = {"model": _model, "poisson": _poisson, "run": _run, "sweep": _sweep,
             "calibrate": _calibrate, "bench": _bench, "render": _render, "params": _params}
