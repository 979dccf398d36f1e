"""Robustification (Theorem 1): optimal gamma, central controller, Q, verified closed loops.

Independent references: slycot's SB10AD (``control.hinfsyn`` / ``slycot.sb10ad``) for
gamma_opt, slycot's Riccati solver (``control.care(method="slycot")``) for the existence
test, ``control.norm`` (SB10AD's companion AB13DD) and a frequency grid for norms.

SB10AD as a reference. On the paper's example its gamma agrees with ours to 3e-7. On
random plants it is not reliable by itself: in a survey of 300 plants drawn like
``random_robust_problem`` (``tests/_problems.py``), ``control.hinfsyn``'s gamma agreed with ours to 1e-5 on 2/3 of
them; on the rest its own closed loop does not achieve its gamma (norm above it, or
unstable), and on some (``test_sb10ad_gamma_can_be_below_the_full_information_bound``)
its gamma is below the full-information bound, where no controller at all can reach it.
The random-plant test therefore accepts exactly two outcomes: agreement to 1e-5, or
SB10AD shown wrong by a measurement that does not use our existence test.
"""

import math

import control
import numpy as np
import pytest
import scipy.linalg as sla
import slycot
from hypothesis import assume, event, given, settings

from _problems import random_robust_problem
from admittance import InfeasibleError, InvalidInputError, RiccatiError
from admittance.analysis import hinf_norm
from admittance.assumptions import assumption_checks
from admittance.builders import joint_problem, state_space_problem
from admittance.examples import paper
from admittance.nominal import h2_design
from admittance.robust import (
    DEFAULT_GAMMA_MARGIN,
    central_closed_loop,
    central_controller,
    gamma_optimal,
    hinf_feasible,
    hinf_riccati,
    robust_design,
)
from admittance.verification import THEOREM2_RTOL

#: SB10AD's gamma on the paper's example (control.hinfsyn, slycot 0.7.1, SB10AD job=3 from 1e100).
SB10AD_PAPER_GAMMA = 10.878810513124272


def standard_plant(P):
    """The standard H-infinity plant of (6), (9) with w2 = 0: [[A, B1, B3], [C1, 0, D13], [C3, D31, 0]]."""
    return control.ss(
        P.A, np.hstack([P.B1, P.B3]), np.vstack([P.C1, P.C3]),
        np.block([[np.zeros((P.q3, P.q1)), P.D13], [P.D31, np.zeros((P.p, P.m))]]),
    )


def slycot_existence(P, gamma):
    """Theorem 1's existence test with slycot's Riccati solver (SB02OD through control.care)."""
    n = P.n
    try:
        X, _, _ = control.care(P.A, np.hstack([P.B1, P.B3]), P.C1.T @ P.C1,
                               sla.block_diag(-gamma**2 * np.eye(P.q1), P.R1),
                               np.hstack([np.zeros((n, P.q1)), P.C1.T @ P.D13]), method="slycot")
        Y, _, _ = control.care(P.A.T, np.hstack([P.C1.T, P.C3.T]), P.B1 @ P.B1.T,
                               sla.block_diag(-gamma**2 * np.eye(P.q3), P.R3),
                               np.hstack([np.zeros((n, P.q3)), P.B1 @ P.D31.T]), method="slycot")
    except Exception:  # slycot raises several kinds when no stabilizing solution exists
        return False
    for M in (X, Y):
        if np.linalg.eigvalsh((M + M.T) / 2).min() < -1e-8 * max(np.abs(M).max(), 1e-300):
            return False
    return max(abs(np.linalg.eigvals(X @ Y))) < gamma**2


def grid_norm(G, w=np.logspace(-4, 4, 2001)):
    """max over a frequency grid of sigma_max(G(jw)): a lower bound of the H-infinity norm."""
    return max(np.linalg.norm(G(1j * x), 2) for x in w)




#: Draws are rejected when an assumption margin (the relative PBH / rank margins of
#: admittance.assumptions) is below MIN_ASSUMPTION_MARGIN or when gamma_opt exceeds
#: MAX_GAMMA_OPT (the data are of unit scale): such plants nearly violate Assumption 1 or 3,
#: P1, P2 reach 1e5-1e6, and the central controller within 1e-3 of gamma_opt is accurate only
#: to about 1e-6 relative, less than its margin below gamma. robust_design then refuses with
#: VerificationError, as it should; at the default 1 % margin it succeeds (a survey of 2000
#: draws found 3 such plants, gamma_opt 8e3 to 3e5, SB10AD agreeing with our gamma_opt).
MIN_ASSUMPTION_MARGIN = 1e-3
MAX_GAMMA_OPT = 1e3


def well_posed(problem):
    """``(nominal design, gamma_opt)`` of a well-posed draw; other draws are rejected."""
    assume(all(c.ok and c.margin >= MIN_ASSUMPTION_MARGIN for c in assumption_checks(problem)))
    try:
        nom = h2_design(problem)
    except RiccatiError:
        assume(False)  # the draw nearly violates an assumption
    g = gamma_optimal(problem)
    assume(g <= MAX_GAMMA_OPT)
    return nom, g


# ----------------------------------------------------------------------------- paper example


def test_paper_gamma_11_closed_loop(paper_gamma11):
    # Section IV designs at gamma = 11: the complete loop must be stable with ||T_z1w1|| < 11.
    p, _, rd = paper_gamma11
    assert rd.gamma == 11.0
    assert np.all(rd.closed_loop_poles.real < 0)
    assert rd.hinf_z1w1 < 11.0
    # Our measurement (regression values, this implementation): 10.99877 with Q, 16.5731 without.
    np.testing.assert_allclose(rd.hinf_z1w1, 10.998770153, rtol=1e-8)
    np.testing.assert_allclose(rd.hinf_z1w1_without_q, 16.57310252, rtol=1e-8)
    assert rd.hinf_z1w1_without_q > 11.0  # the nominal H2 loop alone misses the bound: Q is needed
    assert max(rd.residuals.values()) < 1e-12
    # Q is stable (Theorem 1), with the poles of the central closed loop (19).
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(rd.Aq)),
                               np.sort_complex(np.linalg.eigvals(central_closed_loop(p, rd.central).A)),
                               rtol=1e-9)
    assert np.all(np.linalg.eigvals(rd.Aq).real < 0)


def test_paper_closed_loop_norm_against_python_control(paper_gamma11):
    # Independent interconnection: python-control's lft of the standard plant with the complete
    # controller's y -> u part (w2 = 0), and AB13DD's norm.
    p, nom, rd = paper_gamma11
    P = p.plant
    Q = control.ss(*rd.Q)
    # complete controller, w2 = 0: x_hat' = (A + B3 F + L C3) x_hat - L y + B3 u_f, u = F x_hat + u_f, u_f = Q(C3 x_hat - y)
    A_k = np.block([[P.A + P.B3 @ nom.F + nom.L @ P.C3, P.B3 @ Q.C], [Q.B @ P.C3, Q.A]])
    K = control.ss(A_k, np.vstack([-nom.L, -Q.B]), np.hstack([nom.F, Q.C]), np.zeros((1, 1)))
    cl = standard_plant(P).lft(K, nu=P.m, ny=P.p)
    np.testing.assert_allclose(control.norm(cl, "inf"), rd.hinf_z1w1, rtol=1e-8)
    assert grid_norm(cl) <= rd.hinf_z1w1 * (1 + 1e-10)


def test_paper_gamma_opt_agrees_with_sb10ad():
    # Reference: SB10AD_PAPER_GAMMA (control.hinfsyn); our bisection is to rtol 1e-6.
    g = gamma_optimal(paper())
    np.testing.assert_allclose(g, SB10AD_PAPER_GAMMA, rtol=1e-5)
    K, CL, g_sly, _ = control.hinfsyn(standard_plant(paper().plant), 1, 1)
    np.testing.assert_allclose(g, g_sly, rtol=1e-5)


def test_printed_coupling_condition_is_wrong():
    # Theorem 1 prints rho(P1 P2) < gamma. At gamma = 11, rho = 112.5 > 11, yet the central controller
    # reaches ||T_z1w1|| < 11: the condition is rho < gamma^2 (Zhou, Doyle & Glover ch. 16).
    p = paper()
    ric = hinf_riccati(p, 11.0)
    assert 11.0 < ric.rho < 11.0**2
    h, _ = hinf_norm(central_closed_loop(p, central_controller(p, ric)))
    assert h < 11.0


def test_printed_bh_factor_order_is_wrong():
    # The printed B_h = -(I - gamma^-2 P1 P2)^-1 L_h misses the bound on the paper's example;
    # -(I - gamma^-2 P2 P1)^-1 L_h meets it.
    p = paper()
    P = p.plant
    g = 11.0
    ric = hinf_riccati(p, g)
    K = central_controller(p, ric)
    Lh = -(ric.P2 @ P.C3.T + P.B1 @ P.D31.T) @ np.linalg.inv(P.R3)
    Bh_printed = -np.linalg.solve(np.eye(P.n) - g**-2 * ric.P1 @ ric.P2, Lh)
    Ah_printed = P.A + g**-2 * P.B1 @ P.B1.T @ ric.P1 + P.B3 @ K.C - Bh_printed @ (P.C3 + g**-2 * P.D31 @ P.B1.T @ ric.P1)
    printed = central_closed_loop(p, (Ah_printed, Bh_printed, K.C, K.D))
    ours, _ = hinf_norm(central_closed_loop(p, K))
    assert ours < g
    assert np.all(np.linalg.eigvals(printed.A).real < 0)
    assert hinf_norm(printed)[0] > g  # about 11.63


def test_paper_tightness():
    # Just below gamma_opt the design is refused with gamma_opt in the message; just above it succeeds.
    p = paper()
    nom = h2_design(p)
    g = gamma_optimal(p)
    assert hinf_feasible(p, g * (1 + 1e-5)) and not hinf_feasible(p, g * (1 - 1e-5))
    with pytest.raises(InfeasibleError, match=rf"smallest feasible gamma is {g:.8g}"):
        robust_design(p, nom, g * (1 - 1e-5))
    rd = robust_design(p, nom, g * (1 + 1e-5))
    assert rd.hinf_z1w1 < rd.gamma
    assert slycot_existence(p.plant, g * (1 + 1e-4)) and not slycot_existence(p.plant, g * (1 - 1e-5))


def test_optimal_gamma_design_and_defaults():
    p = paper()
    nom = h2_design(p)
    rd = robust_design(p, nom, "optimal")
    np.testing.assert_allclose(rd.gamma, (1 + DEFAULT_GAMMA_MARGIN) * rd.gamma_opt, rtol=1e-15)
    assert rd.hinf_z1w1 < rd.gamma
    rd2 = robust_design(p, nom, "optimal", gamma_margin=0.1)
    np.testing.assert_allclose(rd2.gamma, 1.1 * rd.gamma_opt, rtol=1e-15)
    assert robust_design(p, nom).gamma == p.gamma == 11.0  # None: the problem's gamma


@pytest.mark.parametrize("bad", [{"gamma": "best"}, {"gamma": -1.0}, {"gamma": math.nan},
                                 {"gamma": "optimal", "gamma_margin": 0.0},
                                 {"gamma": "optimal", "gamma_margin": "x"}])
def test_bad_arguments_are_input_errors(bad):
    p = paper()
    with pytest.raises(InvalidInputError):
        robust_design(p, h2_design(p), **bad)


def test_unstable_inverted_joint():
    # Negative stiffness: an unstable plant (an inverted load). Design at gamma_opt (1 + 1e-3).
    p = joint_problem(1.2, 7.232, -10.0, 0.24, 1.4464, 2.0)
    assert np.linalg.eigvals(p.plant.A).real.max() > 0
    nom = h2_design(p)
    g = gamma_optimal(p)
    rd = robust_design(p, nom, g * (1 + 1e-3))
    assert rd.hinf_z1w1 < rd.gamma and np.all(rd.closed_loop_poles.real < 0)
    K, CL, g_sly, _ = control.hinfsyn(standard_plant(p.plant), 1, 1)
    np.testing.assert_allclose(g, g_sly, rtol=1e-5)


def test_gamma_optimal_validates_rtol():
    with pytest.raises(InvalidInputError, match="rtol"):
        gamma_optimal(paper(), rtol=0.0)
    coarse = gamma_optimal(paper(), rtol=1e-2)
    assert SB10AD_PAPER_GAMMA * (1 - 1e-5) <= coarse <= SB10AD_PAPER_GAMMA * 1.0101


# ----------------------------------------------------------------------------- random plants


def sb10ad(P, gamma0):
    """SB10AD, bisection only (job=1) from gamma0: much faster than hinfsyn's job=3 from 1e100."""
    S = standard_plant(P)
    out = slycot.sb10ad(P.n, P.q1 + P.m, P.q3 + P.p, P.m, P.p, gamma0, S.A, S.B, S.C, S.D, job=1)
    return out[0], control.ss(*out[5:9])


@pytest.mark.slow
@settings(max_examples=50, deadline=None)
@given(random_robust_problem())
def test_random_gamma_opt_against_sb10ad(problem):
    P = problem.plant
    nom, g = well_posed(problem)
    # Upper side, measured: a verified design just above gamma_opt (exact closed-loop norm below gamma).
    rd = robust_design(problem, nom, g * (1 + 1e-3))
    assert rd.hinf_z1w1 < rd.gamma and np.all(rd.closed_loop_poles.real < 0)
    # Lower side, with slycot's Riccati solver: no solution just below gamma_opt.
    assert not slycot_existence(P, g * (1 - 1e-5))
    try:
        g_sly, cl = sb10ad(P, 10 * g)
    except slycot.exceptions.SlycotError:
        event("SB10AD: no admissible controller (the verified design above exists)")
        return
    if abs(g_sly - g) <= 1e-5 * g:
        event("SB10AD agrees to 1e-5")
        return
    if g_sly > g:
        event("SB10AD above the optimum")
        # SB10AD stopped above the optimum: a verified loop of ours beats its gamma.
        rd_mid = rd if g_sly > rd.gamma else robust_design(problem, nom, math.sqrt(g * g_sly))
        assert rd_mid.hinf_z1w1 < g_sly
    else:
        event("SB10AD below the optimum")
        # SB10AD's gamma is below ours: its own loop must fail to achieve it (both estimates of
        # its norm are lower bounds, so exceeding g_sly is proof).
        unstable = cl.poles().real.max() >= 0
        assert unstable or max(control.norm(cl, "inf"), grid_norm(cl)) > g_sly * (1 + 1e-5)


@pytest.mark.slow
@settings(max_examples=30, deadline=None)
@given(random_robust_problem())
def test_random_tightness(problem):
    # The existence test flips within 1e-5 of gamma_opt, and designs below it are refused.
    nom, g = well_posed(problem)
    assert hinf_feasible(problem, g * (1 + 1e-5))
    assert not hinf_feasible(problem, g * (1 - 1e-5))
    with pytest.raises(InfeasibleError, match="smallest feasible gamma"):
        robust_design(problem, nom, g * (1 - 1e-5))
    rd = robust_design(problem, nom, "optimal")
    assert rd.gamma_opt == g
    assert rd.hinf_z1w1 < rd.gamma and np.all(rd.closed_loop_poles.real < 0)
    assert np.all(np.linalg.eigvals(rd.Aq).real < 0)  # Q stable
    assert rd.hinf_z1w1 >= g * (1 - 1e-5)  # nothing beats the optimum
    # Cross-method: the exact norm is at least any grid estimate of the same map; (19) equals
    # the complete loop to Theorem 2's tolerance (the complete loop's rounding, up to 5e-9).
    assert grid_norm(control.ss(*central_closed_loop(problem, rd.central))) <= rd.hinf_z1w1 * (1 + THEOREM2_RTOL)


def test_sb10ad_gamma_can_be_below_the_full_information_bound():
    """SB10AD (slycot's ``hinfsyn``) answers this plant wrongly; the test holds for any wrong answer.

    Seen so far: gamma 0.767 with a closed loop of norm 0.806 (Zen kernels) or above 0.84 (others),
    against our gamma_opt. The answer is wrong if its gamma is below what full-information control
    can reach, or if its own closed loop is unstable or above its gamma; each is shown here without
    our synthesis code. Where SB10AD's answer is right the test skips and says so.
    """
    rng = np.random.default_rng(16)
    n, m, q1, p, q3 = 3, 2, 3, 2, 3
    A = rng.standard_normal((n, n))
    A -= (np.abs(np.linalg.eigvals(A).real).max() + 0.5) * np.eye(n)
    B1, B3, C1 = rng.standard_normal((n, q1)), rng.standard_normal((n, m)), rng.standard_normal((q3, n))
    D13, C3, D31 = rng.standard_normal((q3, m)), rng.standard_normal((p, n)), rng.standard_normal((p, q1))
    prob = state_space_problem(A, B1, rng.standard_normal((n, 1)), B3, C1, D13, C3, D31,
                               rng.standard_normal((1, n)), Ad=-np.eye(n), Bd=np.ones((n, 1)))
    _, CL, g_sly, _ = control.hinfsyn(standard_plant(prob.plant), p, m)
    g = gamma_optimal(prob)
    stable = bool(np.linalg.eigvals(CL.A).real.max() < 0)
    # A lower bound of its closed loop's norm that needs no norm code: a dense grid.
    cl_lower = grid_norm(CL) if stable else math.inf
    misses_its_gamma = cl_lower > g_sly * (1 + 1e-6)

    def full_information_fails(gt: float) -> bool:
        # The H-infinity control Hamiltonian (17) at gt: imaginary-axis eigenvalues, or a stabilizing
        # solution that is not positive semidefinite, mean no controller reaches gt (Zhou-Doyle-Glover,
        # Thm 16.4); its stable subspace from scipy's ordered Schur form, not from our Riccati code.
        R1i = np.linalg.inv(D13.T @ D13)
        Ab = A - B3 @ R1i @ D13.T @ C1
        Ham = np.block([[Ab, gt**-2 * B1 @ B1.T - B3 @ R1i @ B3.T],
                        [-C1.T @ (np.eye(q3) - D13 @ R1i @ D13.T) @ C1, -Ab.T]])
        ev = np.linalg.eigvals(Ham)
        if np.abs(ev.real).min() < 1e-9 * np.abs(ev).max():
            return True
        T, U, sdim = sla.schur(Ham, sort="lhp")
        X = U[n:, :n] @ np.linalg.inv(U[:n, :n])
        return bool(np.linalg.eigvalsh(0.5 * (X + X.T)).min() < -1e-9 * np.abs(X).max())

    below_optimum = g_sly < g * (1 - 1e-5) and full_information_fails(g_sly)
    if not (misses_its_gamma or below_optimum):
        pytest.skip(f"SB10AD answers this plant right here: gamma {g_sly:.6g} (ours {g:.6g}), its closed "
                    f"loop {'stable' if stable else 'unstable'} with norm >= {cl_lower:.6g}")
    # Whatever shape the wrong answer takes, ours is consistent: our gamma_opt is reachable by our own
    # loop (test_gamma_optimal_is_tight) and not below what full information needs.
    assert not full_information_fails(g * (1 + 1e-6))
    if g_sly < g * (1 - 1e-5):
        assert below_optimum
