"""Bellow shell model: mesh order, linearity, calibration, the thin-shell factor."""

import dataclasses
import math

import pytest

from worm_sim.fea.bellow import (PAPER_ELONGATION_M_AT_3KPA, BellowDesign, compliance_m_per_pa,
                                 effective_modulus_pa, elongation_m, half_meridian)


def test_meridian_spans_root_to_crest():
    d = BellowDesign()
    m = half_meridian(d, 0.1e-3)
    assert m.nodes[0, 0] == pytest.approx(d.small_diameter_m / 2)
    assert m.nodes[-1, 0] == pytest.approx(d.large_diameter_m / 2)
    assert m.nodes[-1, 1] - m.nodes[0, 1] == pytest.approx(d.pitch_m / 2)


def test_elongation_converges_at_second_order():
    d = BellowDesign()
    e = [elongation_m(d, 3000.0, h) for h in (0.4e-3, 0.2e-3, 0.1e-3)]
    order = math.log2((e[1] - e[0]) / (e[2] - e[1]))
    assert order == pytest.approx(2.0, abs=0.2)


def test_elongation_is_linear_in_pressure_and_inverse_in_modulus():
    d = BellowDesign()
    assert elongation_m(d, 12000.0) == pytest.approx(4 * elongation_m(d, 3000.0), rel=1e-12)
    soft = dataclasses.replace(d, youngs_modulus_pa=d.youngs_modulus_pa / 2)
    assert compliance_m_per_pa(soft) == pytest.approx(2 * compliance_m_per_pa(d), rel=1e-9)


def test_thin_shell_is_far_stiffer_than_the_paper_and_calibration_recovers_it():
    d = BellowDesign()
    factor = PAPER_ELONGATION_M_AT_3KPA / elongation_m(d, 3000.0)
    assert 15 < factor < 25  # documented in docs/fea.md: about 19
    e_eff = effective_modulus_pa(d, PAPER_ELONGATION_M_AT_3KPA / 3000.0)
    cal = dataclasses.replace(d, youngs_modulus_pa=e_eff)
    assert elongation_m(cal, 3000.0) == pytest.approx(PAPER_ELONGATION_M_AT_3KPA, rel=1e-6)


def test_impossible_profile_is_refused():
    with pytest.raises(ValueError, match="convolution"):
        BellowDesign(large_diameter_m=0.027, small_diameter_m=0.033).radii()


def test_wall_pressure_balances_the_cap_thrusts_of_crest_and_root():
    d = BellowDesign()
    m = half_meridian(d, 0.1e-3)
    rmin, rmax, _, _ = d.radii()
    fz = m.pressure_load(-1000.0)[1::3].sum()
    assert fz == pytest.approx(-1000.0 * math.pi * (rmax**2 - rmin**2), rel=1e-9)
