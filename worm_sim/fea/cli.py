"""Command line of the FEA module: ``python -m worm_sim fea {reduce,bench,study} ...``.

``main(argv)`` is called by the ``worm_sim`` CLI with the arguments after ``fea`` and
returns a process exit code (0 success, 1 failure, 2 usage error: a bad option, or an output
path that cannot be written, found before any computation starts).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..params import SceneError, output_dir


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="worm_sim fea", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("reduce", help="write the reduced-model JSON from a design file")
    r.add_argument("--design", required=True, help="design YAML (e.g. config/robot.yaml)")
    r.add_argument("--out", required=True, help="output JSON path")
    b = sub.add_parser("bench", help="mesh-refinement sweep: error against solve time")
    b.add_argument("--json", action="store_true", help="print the results as JSON")
    b.add_argument("--out-dir", default="results/fea", help="where the CSV and PNG go")
    b.add_argument("--quick", action="store_true", help="coarser sweeps (for tests)")
    st = sub.add_parser("study", help="comparison with the paper and sensitivity to chosen inputs")
    st.add_argument("--json", action="store_true", help="print the results as JSON")
    st.add_argument("--quick", action="store_true", help="coarser meshes")
    return p


def main(argv: list[str]) -> int:
    """Run ``fea`` with ``argv`` (without the leading ``fea``); returns the exit code."""
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        if args.command == "reduce":
            output_dir("--out", Path(args.out).parent)
        elif args.command == "bench":
            output_dir("--out-dir", args.out_dir)
    except SceneError as exc:
        print(f"fea {args.command}: {exc}", file=sys.stderr)
        return 2
    if args.command == "reduce":
        from .reduce import reduce, write

        try:
            model = reduce(args.design)
        except (OSError, ValueError, RuntimeError) as exc:
            print(f"fea reduce: {exc}", file=sys.stderr)
            return 1
        path = write(model, args.out)
        b, fit = model["bellow"], model["poisson_fit"]
        print(f"wrote {path}: bellow compliance {b['compliance_m_per_pa']:.4g} m/Pa "
              f"({b['compliance_m_per_pa'] * 3000 * 1e3:.3f} mm per bellow at 3 kPa), "
              f"Poisson fit {fit['slope_per_deg']:.5f} theta + {fit['intercept']:.5f}")
        return 0
    if args.command == "study":
        from . import study

        res = study.run(quick=args.quick, quiet=args.json)
        print(json.dumps(res, indent=1) if args.json else study.text(res))
        return 0
    from .bench import run

    report = run(args.out_dir, quick=args.quick, quiet=args.json)
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        print(report["table"])
        print(f"wrote {', '.join(report['files'])}")
    return 0
