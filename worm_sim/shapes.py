"""The robot drawn from its state: casings, bellows and pads as solids in the world frame.

One picture of the robot for every viewer: the ROS markers (``worm_ros.markers``), the 2D side
view and the decorations of the MuJoCo view (``worm_sim.render``). Frame: REP 103, x along the
crawl, z up, the ground at z = 0, the robot's axis at y = 0. Lengths in m.

The drawing is schematic where the state says nothing: the casings stand on the ground, the
bellows run between the casings' inner faces at the casings' mid-height, and each pad sits
under the middle of its casing, on the ground when engaged and
:data:`RELEASED_PAD_CLEARANCE_M` above it when released (the casing is drawn translucent so
the pad shows through it). The bellows' drawn length is the body length minus both casings;
the ~15 mm of the stack inside each casing (paper) is hidden there.
"""

from __future__ import annotations

from dataclasses import dataclass

from .robot import (BELLOWS_DIAMETER_M, CASING_SIZE_M, FRONT_PAD_HEIGHT_M, PAD_FOOTPRINT_M,
                    REAR_PAD_HEIGHT_M)

#: The grid board the robot crawls on (as in the paper's test): a line every GRID_STEP_M [m],
#: a longer one every GRID_MAJOR_EVERY lines.
GRID_STEP_M = 0.01
GRID_MAJOR_EVERY = 5

#: Height [m] of a released pad's bottom above the ground (the CS2 gap at rest, paper: 2 mm).
RELEASED_PAD_CLEARANCE_M = 0.002

#: Colours (r, g, b, a in [0, 1]).
CASING_RGBA = (0.80, 0.80, 0.76, 0.45)        # PLA, translucent to show the pad inside
BELLOWS_RGBA = (0.55, 0.70, 0.95, 0.95)       # TPU
ENGAGED_RGBA = (0.15, 0.65, 0.25, 1.0)        # pad anchoring, holding
SLIPPING_RGBA = (0.90, 0.30, 0.10, 1.0)       # pad engaged but sliding over the ground
RELEASED_RGBA = (0.45, 0.50, 0.58, 1.0)       # pad lifted, the casing slides


@dataclass(frozen=True)
class Solid:
    """A box or a cylinder. ``size`` is (x, y, z) extent [m]; a cylinder's axis is x, its
    diameter ``size[1]`` (= ``size[2]``) and its length ``size[0]``."""

    name: str          # rear_casing, front_casing, bellows, rear_pad, front_pad
    shape: str         # "box" or "cylinder"
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    rgba: tuple[float, float, float, float]

    @property
    def x_range(self) -> tuple[float, float]:
        return self.center[0] - self.size[0] / 2, self.center[0] + self.size[0] / 2

    @property
    def z_range(self) -> tuple[float, float]:
        return self.center[2] - self.size[2] / 2, self.center[2] + self.size[2] / 2


def pad_rgba(engaged: bool, slipping: bool) -> tuple[float, float, float, float]:
    """A pad's colour: engaged (green), engaged but slipping (red-orange), released (grey)."""
    if not engaged:
        return RELEASED_RGBA
    return SLIPPING_RGBA if slipping else ENGAGED_RGBA


def bellows_length_m(rear_position_m: float, front_position_m: float) -> float:
    """Visible length [m] of the bellows between the casings: body length minus both casings
    (0 if the casings overlap, which no valid state has)."""
    return max(0.0, front_position_m - rear_position_m - 2 * CASING_SIZE_M[0])


def robot_solids(rear_position_m: float, front_position_m: float, rear_anchor: bool,
                 front_anchor: bool, rear_slipping: bool = False,
                 front_slipping: bool = False) -> list[Solid]:
    """The five solids of the robot whose rear edge is at ``rear_position_m`` and front edge at
    ``front_position_m`` (world x [m]), with each pad engaged (``*_anchor``) or not."""
    length, width, height = CASING_SIZE_M
    pad_length, pad_width = PAD_FOOTPRINT_M
    rear_mid = rear_position_m + length / 2
    front_mid = front_position_m - length / 2
    bellows = bellows_length_m(rear_position_m, front_position_m)

    def pad(name: str, x: float, pad_height: float, engaged: bool, slipping: bool) -> Solid:
        bottom = 0.0 if engaged else RELEASED_PAD_CLEARANCE_M
        return Solid(name, "box", (x, 0.0, bottom + pad_height / 2),
                     (pad_length, pad_width, pad_height), pad_rgba(engaged, slipping))

    return [
        Solid("rear_casing", "box", (rear_mid, 0.0, height / 2), CASING_SIZE_M, CASING_RGBA),
        Solid("front_casing", "box", (front_mid, 0.0, height / 2), CASING_SIZE_M, CASING_RGBA),
        Solid("bellows", "cylinder", (rear_position_m + length + bellows / 2, 0.0, height / 2),
              (bellows, BELLOWS_DIAMETER_M, BELLOWS_DIAMETER_M), BELLOWS_RGBA),
        pad("rear_pad", rear_mid, REAR_PAD_HEIGHT_M, rear_anchor, rear_slipping),
        pad("front_pad", front_mid, FRONT_PAD_HEIGHT_M, front_anchor, front_slipping),
    ]
