"""The robot's body: fixed geometry and the always-present ``robot`` parameter group.

Numbers are from ``robot-spec.md`` (the paper) unless marked as assumptions.
"""

from __future__ import annotations

from .params import Param, ParamGroup

#: Rest length of the whole robot, front edge of CS1 casing to rear edge of CS2 casing [m] (paper).
REST_LENGTH_M = 0.16014
#: Each PLA casing's (length along the crawl, width, height) [m] (paper: 58.87 x 41 x 46 mm).
CASING_SIZE_M = (0.05887, 0.041, 0.046)
#: Each pad's footprint (length, width) [m]: 8 mm long (paper), 12 mm wide (the CS thickness).
PAD_FOOTPRINT_M = (0.008, 0.012)
#: Pad heights [m] (paper): CS1's (front) 5 mm, CS2's (rear) 3 mm.
FRONT_PAD_HEIGHT_M = 0.005
REAR_PAD_HEIGHT_M = 0.003
#: Outer (large hoop) diameter of the bellows stack [m] (paper: 33 mm).
BELLOWS_DIAMETER_M = 0.033

PARAMS = ParamGroup("robot", (
    Param("rest_length_m", "m", REST_LENGTH_M, "whole-robot rest length (paper: 160.14 mm)",
          lo=0.0, lo_open=True),
    Param("front_mass_kg", "kg", 0.030,
          "front extreme (casing + CS1 + half the body); assumption, not in the paper",
          lo=0.0, lo_open=True),
    Param("rear_mass_kg", "kg", 0.030,
          "rear extreme (casing + CS2 + half the body); assumption, not in the paper",
          lo=0.0, lo_open=True),
    Param("gravity_m_s2", "m/s^2", 9.81, "gravitational acceleration", lo=0.0),
    Param("reduced_model", "path", "",
          "reduced-model JSON (schema worm_sim.reduced_model/1); '' = the paper's numbers; "
          "relative paths are relative to the scene file", kind=str),
), doc="the body every scene has")
