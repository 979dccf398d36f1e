"""The whole design on random problems (hypothesis): every guarantee measured on the closed loop.

Random problems are built to satisfy Assumptions 1-3 generically (Gaussian data, full-rank D13 and
D31), stable and unstable, with a collocated interaction force (B2 = B3), under which passivity of
T_z2w2 is always reachable (F_w2 = -I, F_d = 0 gives T_z2w2 = 0), and a desired admittance
Cd (sI + X)^{-1} Cd' with X + X' > 0, positive real by the KYP lemma with P = I.
"""

import control
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from admittance import AdmittanceError, design
from admittance.analysis import hinf_norm, passivity
from admittance.closedloop import closed_loop, subsystem
from admittance.problem import joints_problem, state_space_problem


@st.composite
def problems(draw):
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    n = draw(st.integers(2, 8))
    m = draw(st.integers(1, 3))
    q1 = draw(st.integers(1, 3))
    p = draw(st.integers(1, q1))
    A = rng.standard_normal((n, n))
    shift = max(np.linalg.eigvals(A).real)
    A -= (shift + (0.5 if draw(st.booleans()) else -0.3)) * np.eye(n)  # stable, or unstable
    B3 = rng.standard_normal((n, m))
    C1 = rng.standard_normal((n, n))
    q3 = n + m
    Cd = rng.standard_normal((m, n))
    X = rng.standard_normal((n, n))
    X = X @ X.T / n + 0.5 * np.eye(n) + 0.3 * (X - X.T)
    return state_space_problem(
        A=A, B1=rng.standard_normal((n, q1)), B2=B3, B3=B3,
        C1=np.vstack([C1, np.zeros((m, n))]), D13=np.vstack([0.1 * rng.standard_normal((n, m)), np.eye(m)]),
        C3=rng.standard_normal((p, n)), D31=np.hstack([0.1 * np.eye(p), 0.1 * rng.standard_normal((p, q1 - p))]),
        Cd=Cd, Ad=-X, Bd=Cd.T, gamma="optimal",
    ), q3


def _slycot_gamma_opt(problem):
    P = problem.plant
    B = np.hstack([P.B1, P.B3])
    C = np.vstack([P.C1, P.C3])
    D = np.block([[np.zeros((P.q3, P.q1)), P.D13], [P.D31, np.zeros((P.p, P.m))]])
    _, _, gam, _ = control.hinfsyn(control.ss(P.A, B, C, D), P.p, P.m)
    return gam


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems())
def test_design_guarantees_on_random_problems(drawn):
    problem, _ = drawn
    d = design(problem, gamma="optimal", gamma_margin=0.05)
    P = problem.plant
    # Theorem 2 held to tolerance (design() raises otherwise); check the report anyway.
    assert d.theorem2.ok and d.theorem2.worst_relative <= d.theorem2.rtol
    # ||T_z1w1||_inf < gamma on the closed loop with the complete controller, rebuilt here.
    G = closed_loop(problem, d.controller)
    assert np.linalg.eigvals(G.A).real.max() < 0
    T11 = subsystem(G, slice(0, P.q3), slice(0, P.q1))
    keep = np.r_[0 : P.n, 2 * P.n : G.A.shape[0]]  # the desired model is not driven by w1
    val, _ = hinf_norm((T11.A[np.ix_(keep, keep)], T11.B[keep], T11.C[:, keep], T11.D))
    assert val < d.robust.gamma
    # T_z2w2 passes the exact passivity test.
    T22 = subsystem(G, slice(P.q3, P.q3 + P.q2), slice(P.q1, P.q1 + P.q2))
    assert passivity(T22).passive
    # gamma_opt agrees with slycot's SB10AD bisection.
    ref = _slycot_gamma_opt(problem)
    assert abs(d.robust.gamma_opt - ref) <= 1e-3 * ref  # SB10AD's own bisection tolerance governs


@given(st.integers(0, 10_000))
@settings(max_examples=6, deadline=None)
def test_random_joints_problems(seed):
    # Mechanical problems: random SPD inertia, symmetric damping and stiffness (possibly unstable).
    rng = np.random.default_rng(seed)
    k = int(rng.integers(1, 4))
    R = rng.standard_normal((k, k))
    M = R @ R.T + k * np.eye(k)
    Bm = np.diag(rng.uniform(1, 10, k))
    S = rng.standard_normal((k, k))
    K = (S + S.T) * 3 + rng.uniform(-5, 15) * np.eye(k)
    problem = joints_problem(M, Bm, K, 0.3 * M, 0.5 * Bm, np.eye(k) * 2.0, gamma="optimal")
    d = design(problem)
    assert d.admittance_passivity.passive
    assert d.robust.hinf_z1w1 < d.robust.gamma


def _degenerate_cases():
    m, b, k = 1.2, 7.232, 10.0
    base = joints_problem(m, b, k, 0.24, 1.4464, 2.0)
    mats = {**base.plant.matrices(), "Ad": base.desired.Ad, "Bd": base.desired.Bd}
    cases = {}
    # A lightly damped plant: poles (and the zeros of the loop) 1e-4 from the imaginary axis.
    cases["near-axis poles"] = state_space_problem(**{**mats, "A": [[0.0, 1.0], [-k / m, -1e-4]]})
    # Weights spanning 6 orders of magnitude.
    cases["weights over 6 decades"] = joints_problem(m, b, k, 0.24, 1.4464, 2.0, position_weight=1e5,
                                                     velocity_weight=1e-1, effort_weight=1e-1)
    # A nearly unweighted oscillation: Assumption 3 (i) almost fails.
    cases["nearly undetectable in z1"] = state_space_problem(
        **{**mats, "A": [[0.0, 1.0], [-k / m, 0.0]], "C1": [[1e-7, 0.0], [0.0, 0.0], [0.0, 0.0]]})
    # Very small sensor noise: R3 close to singular.
    cases["tiny sensor noise"] = joints_problem(m, b, k, 0.24, 1.4464, 2.0, noise=1e-7)
    return cases


@pytest.mark.parametrize("name", list(_degenerate_cases()))
def test_near_degenerate_problems_succeed_verified_or_fail_clearly(name):
    problem = _degenerate_cases()[name]
    try:
        d = design(problem, gamma="optimal")
    except AdmittanceError as exc:  # a specific, explained failure is acceptable
        assert str(exc).strip()
        return
    assert d.theorem2.ok
    assert d.admittance_passivity.passive
    assert d.robust.hinf_z1w1 < d.robust.gamma
