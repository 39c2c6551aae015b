"""Incline: the ground slopes by ``angle_deg``, positive uphill in the crawl direction.

Gravity then has a component ``-m g sin(angle)`` along the crawl and the normal load is
``m g cos(angle)``. The ground stays a plane (no curvature).
"""

from __future__ import annotations

import math

from ..params import Param, ParamGroup

PARAMS = ParamGroup("incline", (
    Param("angle_deg", "deg", 0.0, "slope angle, uphill positive", lo=-60.0, hi=60.0),
), doc="slope of the ground")


class Incline:
    """Slope angle [rad] of the ground (a ``loads`` role: it tilts the gravity the ends feel)."""

    ROLE = "loads"

    def __init__(self, params: dict, context) -> None:
        self.angle_rad = math.radians(params["angle_deg"])

    def apply_loads(self, loads) -> None:
        """Tilt the ground by the slope."""
        loads.slope_rad += self.angle_rad
