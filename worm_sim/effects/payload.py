"""Payload: weights added on each extreme, as in the paper's test (their mass is not given).

They add to the normal load, hence to the friction, and to the inertia at tier L2/L3.
Assumption: 20 g on each extreme by default.
"""

from __future__ import annotations

from ..params import Param, ParamGroup

PARAMS = ParamGroup("payload", (
    Param("front_kg", "kg", 0.020, "weight on the front extreme (assumption)", lo=0.0),
    Param("rear_kg", "kg", 0.020, "weight on the rear extreme (assumption)", lo=0.0),
), doc="added weights")


class Payload:
    """Added masses [kg] on the two extremes (a ``loads`` role)."""

    ROLE = "loads"

    def __init__(self, params: dict, context) -> None:
        self.front_kg = params["front_kg"]
        self.rear_kg = params["rear_kg"]

    def apply_loads(self, loads) -> None:
        """Add the weights to the extremes' masses."""
        loads.mass_front_kg += self.front_kg
        loads.mass_rear_kg += self.rear_kg
