"""The critical slope and its sensitivity to every assumed parameter.

``python -m worm_sim.slope [--tier L1|L2] [--scene flat] [--rel 0.1]`` prints a markdown table:
for each parameter the paper does not give, the critical slope [deg] with the parameter
scaled by ``1 - rel`` and ``1 + rel``, and the sensitivity ``d alpha_c / d ln(value)`` [deg]
(central difference). The critical slope is the steepest uphill angle at which the steady
cycle (the third) still advances, found by bisection to ``TOLERANCE_DEG``.
"""

from __future__ import annotations

import argparse

from .runner import run
from .scene import load_scene

#: parameters that are assumptions (docs/physics.md), with the tiers they can affect
ASSUMED = (
    ("robot.front_mass_kg", "L1"), ("robot.rear_mass_kg", "L1"),
    ("payload.front_kg", "L1"), ("payload.rear_kg", "L1"),
    ("friction.mu_static_pad", "L1"), ("friction.mu_kinetic_pad", "L1"),
    ("friction.mu_static_casing", "L1"), ("friction.mu_kinetic_casing", "L1"),
    ("bellows.damping_n_s_per_m", "L2"), ("pneumatics.pump_free_flow_m3_s", "L2"),
    ("pneumatics.chamber_volume_m3", "L2"), ("pneumatics.orifice_diameter_m", "L2"),
    ("pneumatics.orifice_cd", "L2"), ("pneumatics.leak_m3_per_s_pa", "L2"),
)
TOLERANCE_DEG = 0.02
MAX_ANGLE_DEG = 45.0


def advances(scene_name: str, tier: str, angle_deg: float, overrides: dict) -> bool:
    """True if the steady cycle moves the robot uphill at ``angle_deg``."""
    scene = load_scene(scene_name, {**overrides, "incline.angle_deg": str(angle_deg)})
    res = run(scene, tier, 3)
    return bool(res["stable"] and res["cycles"] and res["cycles"][-1]["displacement_mm"] > 0.0)


def critical_slope(scene_name: str = "flat", tier: str = "L1", overrides: dict | None = None) -> float:
    """Critical slope [deg] by bisection on [0, MAX_ANGLE_DEG]."""
    overrides = dict(overrides or {})
    lo, hi = 0.0, MAX_ANGLE_DEG
    if not advances(scene_name, tier, lo, overrides):
        return 0.0
    while hi - lo > TOLERANCE_DEG:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if advances(scene_name, tier, mid, overrides) else (lo, mid)
    return 0.5 * (lo + hi)


def sensitivity(scene_name: str = "flat", tier: str = "L1", rel: float = 0.1) -> list[dict]:
    """One row per assumed parameter the tier can feel (the pneumatics only at L2)."""
    if not 0.0 < rel < 1.0:
        raise ValueError(f"rel: must be in (0, 1), got {rel!r}")
    base_scene = load_scene(scene_name)
    rows = []
    for key, lowest_tier in ASSUMED:
        if lowest_tier == "L2" and tier in ("L0", "L1"):
            continue
        section, name = key.split(".")
        values = base_scene.robot if section == "robot" else base_scene.effects.get(section, {})
        if name not in values or values[name] == 0:
            continue
        value = values[name]
        low = critical_slope(scene_name, tier, {key: repr(value * (1 - rel))})
        high = critical_slope(scene_name, tier, {key: repr(value * (1 + rel))})
        slope = (high - low) / ((1 + rel) - (1 - rel))       # d alpha / d ln(value), at rel << 1
        rows.append({"key": key, "value": value, "low_deg": low, "high_deg": high,
                     "deg_per_ln": slope})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m worm_sim.slope", description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="flat")
    ap.add_argument("--tier", default="L1", choices=("L1", "L2"))
    ap.add_argument("--rel", type=float, default=0.1, help="relative change of each parameter")
    args = ap.parse_args(argv)
    base = critical_slope(args.scene, args.tier)
    print(f"critical slope, {args.tier} on {args.scene}: {base:.2f} deg")
    print(f"\n| parameter | default | alpha_c at -{args.rel:.0%} | alpha_c at +{args.rel:.0%} "
          "| d alpha_c / d ln(value) |")
    print("|---|---|---|---|---|")
    for r in sensitivity(args.scene, args.tier, args.rel):
        print(f"| `{r['key']}` | {r['value']:g} | {r['low_deg']:.2f} | {r['high_deg']:.2f} "
              f"| {r['deg_per_ln']:+.1f} deg |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
