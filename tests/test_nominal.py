"""Nominal H2 design (13): published gains, LQR + Kalman cross-check, closed-loop H2 norm."""

import control
import numpy as np
import pytest
from hypothesis import assume, given, settings

from _problems import random_nominal_problem
from admittance import RiccatiError
from admittance.examples import paper
from admittance.nominal import h2_design


def test_paper_gains_to_printed_decimals():
    # Source: Section IV of the paper, F = [-990.0500 -43.0514], L = [-7.6537 -29.2894]'
    # (4 printed decimals: agreement to half a unit of the last decimal).
    d = h2_design(paper())
    np.testing.assert_allclose(d.F, [[-990.0500, -43.0514]], rtol=0, atol=5e-5)
    np.testing.assert_allclose(d.L, [[-7.6537], [-29.2894]], rtol=0, atol=5e-5)
    assert d.control.residual < 1e-12 and d.filter.residual < 1e-12
    assert np.all(d.closed_loop_poles.real < 0)


def test_paper_h2_norm_against_python_control():
    # Independent reference: python-control's interconnection of the plant and the observer-based
    # controller, and its H2 norm (Gramian, slycot if present).
    p = paper()
    P = p.plant
    d = h2_design(p)
    plant = control.ss(P.A, np.hstack([P.B1, P.B3]), np.vstack([P.C1, P.C3]),
                       np.block([[np.zeros((3, 2)), P.D13], [P.D31, np.zeros((1, 1))]]))
    K = control.ss(P.A + P.B3 @ d.F + d.L @ P.C3, -d.L, d.F, 0)
    cl = plant.lft(K, nu=1, ny=1)
    ref = control.norm(cl, p=2)
    np.testing.assert_allclose(d.h2_z1w1, ref, rtol=1e-8)




@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(random_nominal_problem())
def test_h2_design_equals_lqr_plus_kalman(problem):
    # Cross-method check: F from LQR with cross term, L from the Kalman filter with correlated noise
    # (python-control lqr, slycot SB02MD when present), on random MIMO problems, stable and unstable.
    P = problem.plant
    try:
        d = h2_design(problem)
    except RiccatiError:
        assume(False)  # the random draw nearly violates an assumption: draw another
    K, _, _ = control.lqr(P.A, P.B3, P.C1.T @ P.C1, P.R1, P.C1.T @ P.D13)
    # python-control's lqe does not implement the noise cross-covariance: use LQR on the dual system.
    Kd, _, _ = control.lqr(P.A.T, P.C3.T, P.B1 @ P.B1.T, P.R3, P.B1 @ P.D31.T)
    Lk = Kd.T
    np.testing.assert_allclose(d.F, -K, rtol=1e-6, atol=1e-8 * max(1.0, np.abs(K).max()))
    np.testing.assert_allclose(d.L, -Lk, rtol=1e-6, atol=1e-8 * max(1.0, np.abs(Lk).max()))
    assert np.all(d.closed_loop_poles.real < 0)
