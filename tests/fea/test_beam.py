"""Co-rotational frame: tangent consistency, analytic beams, orders, failure reports."""

import math

import numpy as np
import pytest

from worm_sim.fea import verify
from worm_sim.fea.beam import Section, cantilever, solve
from worm_sim.fea.constraints import Constraints


def test_tangent_matches_finite_differences_of_internal_force():
    frame = cantilever(1.0, Section(1e7, 0.3, 0.02, 0.01, shear=True), 3)
    u = np.random.default_rng(1).normal(scale=0.2, size=frame.ndof)
    k = frame.internal(u)[1].toarray()
    h, kfd = 1e-7, np.zeros_like(k)
    for j in range(frame.ndof):
        du = np.zeros(frame.ndof)
        du[j] = h
        kfd[:, j] = (frame.internal(u + du, False)[0] - frame.internal(u - du, False)[0]) / (2 * h)
    assert np.abs(k - kfd).max() < 1e-6 * np.abs(k).max()


@pytest.mark.parametrize("guided", [False, True])
@pytest.mark.parametrize("shear", [False, True])
def test_linear_tip_deflection_is_nodally_exact_on_every_mesh(guided, shear):
    # expected order: exact (Hermite / interdependent Timoshenko element), so the error
    # stays at round-off on 1, 2 and 5 elements; a stubby beam makes shear matter
    section = Section(1e7, 0.3, 0.1 if shear else 0.01, 0.01, shear=shear)
    for n in (1, 2, 5):
        assert verify.linear_tip_error(n, guided, section) < 1e-12


def test_end_moment_rolls_the_cantilever_into_a_closed_circle():
    # M = 2 pi EI / L: the elements form a regular polygon, so the tip closes on the root
    # to round-off; part of a turn (no symmetry to help) converges at second order
    for n in (4, 8, 16):
        assert verify.end_moment_error(n, turns=1.0) < 1e-9
    ns = [4, 8, 16, 32]
    err = [verify.end_moment_error(n, turns=0.25) for n in ns]
    assert verify.observed_order([1 / n for n in ns], err) == pytest.approx(2.0, abs=0.1)


def test_elastica_tip_load_converges_at_second_order():
    ns = [4, 8, 16, 32]
    err = [verify.elastica_error(n) for n in ns]
    assert err[-1] < 1e-4
    assert verify.observed_order([1 / n for n in ns], err) == pytest.approx(2.0, abs=0.2)


def test_elastica_reference_matches_bisshopp_drucker():
    dx, dy = verify.elastica_tip(2.0)  # P L^2 / EI = 2: published 0.4935 / 0.1606
    assert dy == pytest.approx(0.4935, abs=2e-4) and -dx == pytest.approx(0.1606, abs=2e-4)


def test_compressed_column_reports_loss_of_stability_near_euler_load():
    sec = Section(1e7, 0.3, 0.01, 0.01)
    n, length = 8, 1.0
    frame = cantilever(length, sec, n)
    p_cr = math.pi**2 * sec.ei_nm2 / (4 * length**2)
    f = np.zeros(frame.ndof)
    f[3 * n] = -2.0 * p_cr
    res = solve(frame, Constraints(frame.ndof, fixed=[0, 1, 2]), f, steps=20)
    assert res.converged and not res.stable  # perfect column: trivial path, flagged unstable
    assert 0.5 <= res.unstable_at <= 0.5 + 0.05 + 0.01


def test_divergence_is_reported_not_returned_as_nan():
    sec = Section(1e7, 0.3, 0.01, 0.01)
    frame = cantilever(1.0, sec, 4)
    f = np.zeros(frame.ndof)
    f[3 * 4 + 1] = 1e3 * sec.ei_nm2  # absurd load, one Newton iteration allowed
    res = solve(frame, Constraints(frame.ndof, fixed=[0, 1, 2]), f, steps=1, max_iter=2, max_cuts=2)
    assert not res.converged and "step cuts" in res.reason
    assert np.all(np.isfinite(res.u))
