"""Axisymmetric thin shell: membrane (sphere) and bending (plate) references, orders."""

import pytest

from worm_sim.fea import verify


def test_pressurised_sphere_converges_at_second_order():
    ns = [8, 16, 32, 64]
    err = [verify.sphere_error(n) for n in ns]
    assert err[-1] < 1e-4
    assert verify.observed_order([1 / n for n in ns], err) == pytest.approx(2.0, abs=0.25)


@pytest.mark.parametrize("nu", [0.3, 0.49])
def test_clamped_plate_converges_at_fourth_order_without_locking(nu):
    # nu = 0.49 enters only through D; a shell of revolution has no volumetric locking
    ns = [2, 4, 8, 16]
    err = [verify.plate_error(n, nu) for n in ns]
    assert err[-1] < 1e-5
    assert verify.observed_order([1 / n for n in ns], err) == pytest.approx(4.0, abs=0.3)
