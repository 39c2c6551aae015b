"""The paper's static model at a given pressure, and its Poisson's-ratio fit.

Static means: the free elongation of the bellows (no load), and the cellular structures
under the blocked actuation force ``p * A_eff`` of the paper's f_a, which drives the CS input
to the casing's 3 mm stop at any pressure above zero.
"""

from __future__ import annotations

from .effects.cellular import PARAMS as CELLULAR_PARAMS
from .effects.cellular import Cellular
from .scene import Scene, build_plant

#: the paper's linear fit of a unit cell's Poisson's ratio against its interior angle
POISSON_SLOPE_PER_DEG = -0.028
POISSON_INTERCEPT = 5.16538


def poisson_ratio(angle_deg: float) -> float:
    """Poisson's ratio of a unit cell with interior angle ``angle_deg`` [deg] (paper's fit)."""
    return POISSON_SLOPE_PER_DEG * angle_deg + POISSON_INTERCEPT


def poisson_angle(ratio: float) -> float:
    """Interior angle [deg] giving Poisson's ratio ``ratio`` (inverse of the fit)."""
    return (ratio - POISSON_INTERCEPT) / POISSON_SLOPE_PER_DEG


def static_model(scene: Scene, pressure_pa: float) -> dict:
    """Elongations, CS outputs and anchors at static gauge pressure ``pressure_pa``.

    Uses the scene's bellows and cellular effects (the cellular defaults if the scene has
    none). Lengths in mm in the result, as the CLI prints them.
    """
    if not pressure_pa >= 0.0:
        raise ValueError(f"pressure: must be >= 0 Pa, got {pressure_pa!r}")
    plant = build_plant(scene)
    bellows = plant.bellows
    cellular = plant.cellular or Cellular(CELLULAR_PARAMS.resolve({}), _NoModel)
    force = pressure_pa * bellows.area
    u = cellular.input_for_force(force)
    low, high = cellular.front_lift(u)
    front, rear = cellular.anchors(u)
    return {
        "pressure_kpa": pressure_pa * 1e-3,
        "elongation_mm": bellows.free_elongation(pressure_pa) * 1e3,
        "bellow_elongation_mm": bellows.bellow_elongation(pressure_pa) * 1e3,
        "actuation_force_n": force,
        "cs_input_mm": u * 1e3,
        "rear_cs_output_mm": cellular.rear_output(u) * 1e3,
        "front_cs_output_mm": low * 1e3,
        "front_cs_output_high_mm": high * 1e3,
        "front_anchor": front,
        "rear_anchor": rear,
    }


class _NoModel:
    """Build context for a stand-alone cellular effect: no reduced model."""

    reduced_model = None
    bellows_area = 0.0
