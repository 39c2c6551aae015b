"""Bellows: the central pneumatic actuator (8 normal bellows in series).

Model: the stack behaves as a spring of stiffness ``k`` whose free length grows with the
chamber pressure, so the axial force it exerts on the two extremes (pushing apart > 0) is

    F(e, p) = k * (e_free(p) - e) - c * de/dt,

``e`` the elongation [m], ``p`` the gauge pressure [Pa]. ``e_free`` is the paper's reduced
FEA result: linear, ``count * compliance * p`` (9.5504 mm at 3 kPa), or a nonlinear curve
of one bellow from a reduced-model file. ``k = effective_area / (count * compliance)``: the
pressure force on the end cap, ``p * A``, balances the stack's spring at the free elongation.
Assumptions: gravity on the bellows neglected (as in the paper), the stiffness ``k`` stays the
small-pressure value when a curve is given, damping ``c`` is viscous (structural loss of TPU).
"""

from __future__ import annotations

import math

from ..params import Param, ParamGroup
from ..reduced_model import interpolate, slope

PARAMS = ParamGroup("bellows", (
    Param("count", "1", 8, "normal bellows that make the elongation (paper: 8)", kind=int, lo=1, hi=64),
    Param("compliance_m_per_pa", "m/Pa", 9.5504e-3 / (8 * 3000.0),
          "one bellow's elongation per pressure (paper: 9.5504 mm for 8 at 3 kPa, 0.39793 mm/kPa)",
          lo=0.0, lo_open=True),
    Param("effective_area_m2", "m^2", math.pi * 0.015 ** 2,
          "pressure area of the end cap, pi*(15 mm)^2 from the 27/33 mm hoops (derived)",
          lo=0.0, lo_open=True),
    Param("damping_n_s_per_m", "N*s/m", 2.0,
          "viscous damping of the stack (assumption; damping ratio ~0.4 with the default masses)",
          lo=0.0),
    Param("bellow_stroke_limit_m", "m", 12e3 * 9.5504e-3 / (8 * 3000.0),
          "one bellow's largest validated elongation, the paper's FEA at 12 kPa (4.775 mm); "
          "a run beyond count times it warns (the stack's end stop is not modelled)",
          lo=0.0, lo_open=True),
), doc="the elastic pneumatic actuator")


class Bellows:
    """Free elongation, stiffness and force of the bellows stack (the plant's ``actuator``
    role). SI units throughout."""

    ROLE = "actuator"

    def __init__(self, params: dict, context) -> None:
        model = context.reduced_model
        self.count = model.bellow_count if model else params["count"]
        self.compliance = model.compliance_m_per_pa if model else params["compliance_m_per_pa"]
        self.curve = model.bellow_curve if model else None
        self.area = params["effective_area_m2"]
        self.damping = params["damping_n_s_per_m"]
        self.stiffness = self.area / (self.count * self.compliance)   # k [N/m]

    def free_elongation(self, p: float) -> float:
        """Elongation [m] with no load at gauge pressure ``p`` [Pa] (zero at p <= 0 for a curve)."""
        if self.curve is None:
            return self.count * self.compliance * p
        return self.count * interpolate(self.curve, p)

    def free_elongation_slope(self, p: float) -> float:
        """d e_free / d p [m/Pa] at ``p``."""
        if self.curve is None:
            return self.count * self.compliance
        return self.count * slope(self.curve, p)

    def bellow_elongation(self, p: float) -> float:
        """One bellow's free elongation [m] at ``p`` [Pa]."""
        return self.free_elongation(p) / self.count
