"""The generalised tracking output (9') ``z1 = C1 x - C1d x_d + D13 u`` and desired output (7') ``y_d = Cdd x_d``.

The desired model need not live in the plant's coordinates. The reference problem is a
two-joint arm (``x = [q; q']``, 4 states) whose desired model is a one-dimensional
mass-damper-spring of the tip velocity ``v = J q'`` (``x_d = [p_d; v_d]``, 2 states), the
interaction force ``f`` at the tip entering through ``B2 = [0; M^-1 J^T]`` and the passivity
output ``z2 = J q'`` (colocated with ``f``): a hand-made Cartesian-like problem. Every guarantee
is checked on the closed loop built from the designed controller, and that loop is checked
against an independent frequency-domain evaluation of the interconnection (plant, desired
model and controller combined transfer matrix by transfer matrix, no state-space assembly).

Tolerances: frequency responses of two constructions of the same loop agree to rounding
(relative 1e-9 here, gains of order 1e3); the exact H-infinity norm of the loop equals the
feed-forward design's to 1e-7 relative (two realizations of the same map); the certified gap
of this problem is below 1e-6 (measured 1e-9).
"""

import numpy as np
import pytest

from admittance.analysis import hinf_norm, passivity
from admittance.builders import state_space_problem
from admittance.closedloop import closed_loop, nominal_maps, subsystem
from admittance.config import parse_config
from admittance.examples import paper
from admittance.feedforward import feedforward_design
from admittance.nominal import h2_design
from admittance.problem import AdmittanceProblem, DesiredAdmittance
from admittance.synthesis import design


def tip_problem(md: float = 0.5, bd: float = 4.0, kd: float = 10.0) -> AdmittanceProblem:
    """Two-joint arm, desired model a 1-D admittance ``md v' + bd v + kd p = f`` of the tip."""
    M = np.array([[2.10, 0.62], [0.62, 0.45]])
    Bm = np.array([[6.0, 0.4], [0.4, 3.0]])
    K = np.array([[18.0, 2.5], [2.5, 6.0]])
    J = np.array([[0.8, 0.35]])
    Mi, Z, I = np.linalg.inv(M), np.zeros((2, 2)), np.eye(2)
    A = np.block([[Z, I], [-Mi @ K, -Mi @ Bm]])
    Bu = np.vstack([Z, Mi])
    wp, wv = 1000.0, 10.0
    C1 = np.vstack([np.hstack([wp * J, np.zeros((1, 2))]), np.hstack([np.zeros((1, 2)), wv * J]), np.zeros((2, 4))])
    C1d = np.array([[wp, 0.0], [0.0, wv], [0.0, 0.0], [0.0, 0.0]])
    return state_space_problem(
        A=A, B1=np.hstack([Bu, np.zeros((4, 2))]), B2=Bu @ J.T, B3=Bu, C1=C1,
        D13=np.vstack([np.zeros((2, 2)), I]), C3=np.hstack([I, Z]), D31=np.hstack([Z, 0.01 * I]),
        Cd=np.hstack([np.zeros((1, 2)), J]), Ad=[[0.0, 1.0], [-kd / md, -bd / md]], Bd=[[0.0], [1.0 / md]],
        C1d=C1d, Cdd=[[0.0, 1.0]], gamma="optimal")


@pytest.fixture(scope="module")
def tip_design():
    p = tip_problem()
    return p, design(p)


def _tf(A, B, C, D, s):
    return C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D


def _independent_loop(p: AdmittanceProblem, K, s: complex) -> np.ndarray:
    """``[w1; w2] -> [z1; z2]`` at ``s`` from the transfer matrices of plant, desired model and controller."""
    P, Dm = p.plant, p.desired
    q1, q2, pp = P.q1, P.q2, P.p
    X = np.linalg.solve(s * np.eye(P.n) - P.A, np.hstack([P.B1, P.B2, P.B3]))  # x from [w1, w2, u]
    Xd = np.linalg.solve(s * np.eye(p.nd) - Dm.Ad, Dm.Bd)                       # x_d from w2
    Kyw = _tf(*K, s)                                                               # u from [y, w2]
    Ky, Kw = Kyw[:, :pp], Kyw[:, pp:]
    Yw = P.C3 @ X[:, : q1 + q2] + np.hstack([P.D31, np.zeros((pp, q2))])          # y from [w1, w2] at u = 0
    Yu = P.C3 @ X[:, q1 + q2:]
    # u = Ky (Yw w + Yu u) + Kw w2
    U = np.linalg.solve(np.eye(P.m) - Ky @ Yu, Ky @ Yw + np.hstack([np.zeros((P.m, q1)), Kw]))
    Xw = X[:, : q1 + q2] + X[:, q1 + q2:] @ U
    Xdw = np.hstack([np.zeros((p.nd, q1)), Xd])
    z1 = P.C1 @ Xw - p.C1d @ Xdw + P.D13 @ U
    z2 = P.Cd @ Xw
    return np.vstack([z1, z2])


@pytest.mark.slow
def test_tip_loop_matches_an_independent_interconnection(tip_design):
    p, d = tip_design
    G = closed_loop(p, d.controller)
    for w in (0.0, 0.37, 3.1, 29.0, 410.0):
        ref = _independent_loop(p, d.controller, 1j * w)
        got = _tf(*G, 1j * w)
        assert np.allclose(got, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_tip_every_guarantee_on_the_loop_built(tip_design):
    p, d = tip_design
    P = p.plant
    assert p.nd == 2 and P.n == 4 and not p.shared_coordinates
    G = closed_loop(p, d.controller)
    ev = np.linalg.eigvals(G.A)
    assert ev.real.max() < -1e-3  # plant, observer, desired model and Q: all stable
    z1, z2 = slice(0, P.q3), slice(P.q3, P.q3 + P.q2)
    w1, w2 = slice(0, P.q1), slice(P.q1, P.q1 + P.q2)
    # Exact passivity of the closed-loop admittance f -> J q', on the loop with Q.
    T22 = subsystem(G, z2, w2)
    verdict = passivity(T22)
    assert verdict.passive
    ws = np.logspace(-3, 4, 400)
    herm = [np.linalg.eigvalsh(H + H.conj().T).min() for H in (_tf(*T22, 1j * w) for w in ws)]
    assert min(herm) >= -1e-9 * max(np.abs(herm).max(), 1.0)
    # ||T_z1w2|| on the loop equals the certified design value; the certificate brackets it.
    h12 = hinf_norm(subsystem(G, z1, w2))[0]
    ff = d.feedforward
    assert h12 == pytest.approx(ff.hinf_z1w2, rel=1e-7)
    assert ff.lower_bound <= h12 * (1 + 1e-8) and ff.gap < 1e-6
    # Robustness: ||T_z1w1|| on the loop below gamma, and equal to the robust design's value.
    h11 = hinf_norm(subsystem(G, z1, w1))[0]
    assert h11 < d.robust.gamma
    assert h11 == pytest.approx(d.robust.hinf_z1w1, rel=1e-7)
    assert d.robust.gamma_opt <= d.robust.gamma
    # Theorem 2 (i) and (ii) on the loop, in the generalised form.
    assert d.theorem2.ok
    assert all(c.relative <= c.tolerance for c in d.theorem2.checks)


@pytest.mark.slow
def test_tip_cutting_plane_reaches_the_same_optimum_without_an_anchor(tip_design):
    # With n_d != n there is no model-matching anchor (x = x_d is meaningless); the
    # cutting-plane path must still reach an exactly passive, certified optimum.
    p, d = tip_design
    cp = feedforward_design(p, d.nominal.F, method="cutting-plane")
    assert cp.passive
    assert cp.hinf_z1w2 == pytest.approx(d.feedforward.hinf_z1w2, rel=1e-6)
    assert cp.lower_bound <= cp.hinf_z1w2 * (1 + 1e-8)


def test_desired_model_in_other_coordinates_gives_the_same_design():
    """The paper's joint with ``x_d`` in scaled, rotated coordinates: an invariant of the method.

    With ``x_d = S xi``: ``Ad' = S^-1 Ad S``, ``Bd' = S^-1 Bd``, ``Cdd = Cd S``, ``C1d = C1 S``.
    The optimum of (14) and every closed-loop map are unchanged (``F_d' = F_d S``).
    """
    p = paper()
    S = np.array([[2.0, 0.5], [-0.3, 0.25]])
    Si = np.linalg.inv(S)
    desired = DesiredAdmittance(Ad=Si @ p.desired.Ad @ S, Bd=Si @ p.desired.Bd, Cd=p.plant.Cd @ S)
    q = AdmittanceProblem(plant=p.plant, desired=desired, gamma=p.gamma, C1d=p.plant.C1 @ S)
    assert not q.shared_coordinates
    F = h2_design(p).F
    a, b = feedforward_design(p, F), feedforward_design(q, F)
    assert b.passive and b.hinf_z1w2 == pytest.approx(a.hinf_z1w2, rel=1e-7)
    assert b.lower_bound <= b.hinf_z1w2 * (1 + 1e-8) and b.gap < 1e-6
    # The paper's gains mapped into the new coordinates give the same maps (15).
    T1a, T2a = nominal_maps(p, F, a.Fd, a.Fw2)
    T1b, T2b = nominal_maps(q, F, a.Fd @ S, a.Fw2)
    for w in (0.0, 1.0, 30.0):
        assert np.allclose(_tf(*T1a, 1j * w), _tf(*T1b, 1j * w), rtol=1e-10)
        assert np.allclose(_tf(*T2a, 1j * w), _tf(*T2b, 1j * w), rtol=1e-10)
    # A wrong sign on C1d would show: the maps then differ at DC by 2 C1 x_d(0).
    T1c, _ = nominal_maps(AdmittanceProblem(plant=p.plant, desired=desired, C1d=-p.plant.C1 @ S), F, a.Fd @ S, a.Fw2)
    assert not np.allclose(_tf(*T1a, 0.0), _tf(*T1c, 0.0), rtol=1e-3)


def test_state_space_config_accepts_C1d_and_Cdd():
    p = tip_problem()
    P = p.plant
    rows = "\n".join(f"{k} = {np.asarray(v).tolist()}" for k, v in P.matrices().items())
    text = (f'[plant]\nmodel = "state-space"\n{rows}\n[desired]\nAd = {p.desired.Ad.tolist()}\n'
            f'Bd = {p.desired.Bd.tolist()}\nC1d = {p.C1d.tolist()}\nCdd = {p.Cdd.tolist()}\n')
    q = parse_config(text).problem
    assert q.nd == 2 and np.array_equal(q.C1d, p.C1d) and np.array_equal(q.Cdd, p.Cdd)
