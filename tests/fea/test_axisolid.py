"""Axisymmetric Q9 solid: Lame cylinder order, volumetric locking, bellow cross-check."""

import pytest

from worm_sim.fea import verify
from worm_sim.fea.bellow import BellowDesign, elongation_m, elongation_solid_m


@pytest.mark.parametrize("nu", [0.3, 0.49, 0.4999])
def test_lame_cylinder_converges_at_fourth_order_with_selective_integration(nu):
    ns = [1, 2, 4, 8]
    err = [verify.lame_error(n, nu) for n in ns]
    assert err[-1] < 1e-5
    assert verify.observed_order([1 / n for n in ns], err) == pytest.approx(3.7, abs=0.3)


def test_full_integration_locks_near_incompressibility():
    # the hard case nu -> 0.5: full 3x3 integration is 100x worse on a coarse mesh
    locked, free = verify.lame_error(2, 0.4999, selective=False), verify.lame_error(2, 0.4999)
    assert locked > 0.3 and free < 1e-3


def test_thick_wall_solid_agrees_with_the_thin_shell_within_a_few_percent():
    d = BellowDesign()
    shell = elongation_m(d, 3000.0)
    solid = elongation_solid_m(d, 3000.0, h_m=0.2e-3, n_through=2)
    assert solid == pytest.approx(shell, rel=0.03)


def test_nonlinear_solid_has_no_force_in_a_rigid_axial_shift_and_linearises_to_k():
    import numpy as np

    from worm_sim.fea.bellow import solid_mesh

    m = solid_mesh(BellowDesign(), 0.4e-3, 1)
    shift = np.zeros(m.ndof)
    shift[1::2] = 1e-3
    f, _ = m.internal_nonlinear(shift)
    assert np.abs(f).max() < 1e-9
    _, k = m.internal_nonlinear(np.zeros(m.ndof))
    k_lin = m.stiffness(selective=False)
    assert abs(k - k_lin).max() < 1e-6 * abs(k_lin).max()


def test_large_displacement_bellow_stays_near_linear_at_the_stated_modulus():
    from worm_sim.fea.bellow import elongation_nonlinear

    d = BellowDesign()
    r = elongation_nonlinear(d, [3000.0, 12000.0], h_m=0.4e-3, n_through=1)
    lin = elongation_solid_m(d, 3000.0, h_m=0.4e-3, n_through=1, selective=False)
    assert r.converged
    assert r.elongation_m[1] == pytest.approx(lin, rel=0.02)
    assert 0.9 * 4 * lin < r.elongation_m[2] < 4 * lin  # mild stiffening at 12 kPa
