"""Cellular structures: geometry, Masters-Evans flexure limit, mesh order, hard cases."""

import math

import numpy as np
import pytest

from worm_sim.fea import verify
from worm_sim.fea.cells import (CellDesign, angle_study, build_frame, masters_evans_flexure,
                                solve_cells)


@pytest.mark.parametrize("angle", [120.0, 149.0, 180.0, 220.0, 240.0])
def test_cell_fills_its_20mm_box_and_closes_the_period(angle):
    d = CellDesign(angle)
    h, l = d.lengths_m()
    a = d.alpha_rad
    assert 2 * h + 2 * l * math.sin(a) == pytest.approx(d.width_m)
    assert 2 * l * math.cos(a) == pytest.approx(d.height_m)
    frame = build_frame(d, 2, 2, 1)
    assert frame.nodes[:, 0].max() == pytest.approx(0.04) and frame.nodes[:, 1].max() == pytest.approx(0.04)


def test_infeasible_angle_is_a_clear_error():
    with pytest.raises(ValueError, match="angle_deg=280"):
        CellDesign(280.0).lengths_m()


def test_masters_evans_flexure_limit_is_tan_alpha_for_a_square_cell():
    for angle in (130.0, 149.0, 200.0, 220.0):
        d = CellDesign(angle)
        assert masters_evans_flexure(d) == pytest.approx(math.tan(d.alpha_rad))


@pytest.mark.parametrize("angle", [150.0, 215.0])
def test_linear_cell_tends_to_masters_evans_at_order_two_in_slenderness(angle):
    ts = [0.4e-3, 0.2e-3, 0.1e-3, 0.05e-3]
    err = [verify.honeycomb_error(t, angle) for t in ts]
    assert err[-1] < 2e-4
    assert verify.observed_order(ts, err) == pytest.approx(2.0, abs=0.2)


def test_nonlinear_unit_cell_converges_at_second_order_under_refinement():
    d = CellDesign(149.0)
    nus = [solve_cells(d, 0.003, n_per_strut=n).poisson for n in (4, 8, 16)]
    order = math.log2((nus[0] - nus[1]) / (nus[1] - nus[2]))
    assert order == pytest.approx(2.0, abs=0.35)


def test_angle_study_is_monotone_and_its_fit_is_reported():
    s = angle_study(CellDesign(180.0), range(120, 241, 20), 0.15, n_per_strut=4)
    assert s.converged.all()
    assert np.all(np.diff(s.poisson) < 0)
    assert s.slope_per_deg < 0 and np.all(np.isfinite([s.slope_per_deg, s.intercept]))


def test_cs2_expands_toward_the_ground_and_cs1_lifts():
    cs2 = solve_cells(CellDesign(149.0), 0.003, nx=2, ny=2, n_per_strut=4)
    cs1 = solve_cells(CellDesign(220.0), 0.003, nx=2, ny=2, n_per_strut=4)
    assert cs2.converged and cs1.converged
    assert np.all(cs2.outputs_m[-1] < 0) and np.all(cs1.outputs_m[-1] > 0)


@pytest.mark.parametrize("angle", [178.0, 180.0, 182.0])
def test_near_rectangular_cells_converge_and_vary_smoothly(angle):
    r = solve_cells(CellDesign(angle), 0.003, n_per_strut=4)
    assert r.converged and r.stable and abs(r.poisson) < 0.2


def test_near_incompressible_struts_converge_like_the_nominal_material():
    # struts are beams in plane strain: nu = 0.49 only stiffens E' and G, no locking
    a = solve_cells(CellDesign(149.0, poisson_ratio=0.49), 0.003, n_per_strut=4)
    b = solve_cells(CellDesign(149.0), 0.003, n_per_strut=4)
    assert a.converged and a.poisson == pytest.approx(b.poisson, rel=0.02)


@pytest.mark.parametrize("angle", [120.0, 180.0, 240.0])
def test_large_input_strain_gives_an_answer_or_a_clear_report(angle):
    r = solve_cells(CellDesign(angle), 0.3 * 0.02, n_per_strut=4)
    assert np.all(np.isfinite(r.outputs_m))
    if r.converged:
        assert math.isfinite(r.poisson)
    else:
        assert r.poisson is None and r.reason


def test_re_entrant_cell_at_strain_0_3_reports_self_contact():
    r = solve_cells(CellDesign(240.0), 0.006, n_per_strut=8)
    assert not r.converged and r.self_contact and "self-contact" in r.reason
