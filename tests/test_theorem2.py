"""Theorem 2: nominal and robust performance decoupled, measured as H-infinity norms of differences.

Tolerance: every check holds the relative residual ``||T_a - T_b||_inf / ||T_b||_inf`` to
``THEOREM2_RTOL = 1e-7`` (admittance.verification). Measured on this implementation: about
1e-11 on the paper's example, median 1e-14 and worst 5e-9 over 300 random plants designed
at 1.01 gamma_opt. A structural error (a sign of (18)) gives residuals of order one, which
the mutation tests below check.

Random draws are held to the same filter as tests/test_robust.py (assumption margins >= 1e-3,
gamma_opt <= 1e3 for unit-scale data): on near-degenerate plants (gamma_opt ~ 1e4, P1, P2 ~
1e5) the realizations' rounding reaches 2e-7 relative, above the tolerance, and
check_theorem2 reports it as a VerificationError, which is the intended loud failure.
"""

from dataclasses import replace

import control
import numpy as np
import pytest
from hypothesis import assume, given, settings

from _problems import random_theorem2_problem
from admittance import RiccatiError, VerificationError
from admittance._lti import SS
from admittance.analysis import hinf_norm
from admittance.assumptions import assumption_checks
from admittance.builders import joint_problem
from admittance.controller import assemble_controller
from admittance.nominal import h2_design
from admittance.robust import (
    central_closed_loop,
    gamma_optimal,
    robust_design,
    robustification_controller,
    w1_loop,
)
from admittance.verification import THEOREM2_RTOL, check_theorem2, difference, embedded_difference

#: Feed-forward gains of Section IV, found by the authors with MATLAB systune (14).
PAPER_FD = [[989.9736, 43.0125]]
PAPER_FW2 = [[3.9982]]


def test_paper_theorem2_with_systune_gains(paper_gamma11):
    p, nom, rd = paper_gamma11
    rep = check_theorem2(p, nom, PAPER_FD, PAPER_FW2, rd)
    assert rep.ok and rep.rtol == THEOREM2_RTOL
    assert len(rep.checks) == 7
    # With against without Q is bounded through (15) (triangle inequality), the others are exact norms.
    assert [c.bound for c in rep.checks] == [True, True, False, False, False, False, False]
    # Well-conditioned: every check is held to the fixed tolerance, not a rounding level.
    assert all(c.tolerance == THEOREM2_RTOL for c in rep.checks)
    # Measured 1e-14 .. 1e-11 (see module docstring); 1e-9 leaves room for other BLAS builds.
    assert rep.worst_relative < 1e-9
    # The maps themselves: ||T_z1w1|| is the central loop's, below gamma = 11.
    assert rep["(ii) T_z1w1 = central"].reference_norm < 11.0
    assert rep["(i) T_z2w2 = (15)"].reference_norm > 0


def test_paper_theorem2_other_feedforward(paper_gamma11):
    # (ii) does not depend on (Fd, Fw2): any gains, same T_z1w1; (i) holds for any gains.
    p, nom, rd = paper_gamma11
    rng = np.random.default_rng(1)
    rep = check_theorem2(p, nom, rng.standard_normal((1, 2)) * 100, rng.standard_normal((1, 1)), rd)
    assert rep.worst_relative < 1e-9


def test_theorem2_ii_independent_of_f_and_l(paper_gamma11):
    # (ii): T_z1w1 equals the central loop (19) for any stabilizing (F, L), with Q rebuilt by (18)
    # from that (F, L). Here (F, L) come from pole placement instead of the H2 design.
    p, _, rd = paper_gamma11
    P = p.plant
    F = -control.place(P.A, P.B3, [-3.0, -4.0])
    L = -control.place(P.A.T, P.C3.T, [-20.0, -25.0]).T
    Q = robustification_controller(p, F, L, rd.central)
    K = assemble_controller(p, F, L, np.zeros((1, 2)), np.zeros((1, 1)), Q=Q)
    T = w1_loop(p, K)
    ref = central_closed_loop(p, rd.central)
    diff, _ = hinf_norm(difference(T, ref))
    assert diff < THEOREM2_RTOL * hinf_norm(ref)[0]


def test_theorem2_i_holds_for_any_q_but_ii_needs_q_of_18(paper_gamma11):
    # (i) holds whatever Q is (w2 never reaches the residual f); (ii) needs the Q of (18).
    p, nom, rd = paper_gamma11
    rng = np.random.default_rng(3)
    Aq = -np.eye(3) - 0.3 * rng.standard_normal((3, 3)) @ rng.standard_normal((3, 3)).T
    other = SS(Aq, rng.standard_normal((3, 1)), rng.standard_normal((1, 3)), np.zeros((1, 1)))
    with pytest.raises(VerificationError, match=r"\(ii\) T_z1w1") as exc:
        check_theorem2(p, nom, PAPER_FD, PAPER_FW2, replace(rd, Q=other))
    rep = exc.value.report
    assert all(c.ok for c in rep.checks if c.name.startswith("(i)"))
    assert rep["(ii) T_z1w1 = central"].relative > 1e-2


@pytest.mark.parametrize("block", ["L", "Bh", "F"])
def test_sign_errors_in_18_are_caught(paper_gamma11, block):
    # Mutation: flip the sign of one block of (18); (ii) must fail by an order-one residual.
    p, nom, rd = paper_gamma11
    n = p.plant.n
    Bq, Cq = rd.Bq.copy(), rd.Cq.copy()
    if block == "L":
        Bq[:n] *= -1
    elif block == "Bh":
        Bq[n:] *= -1
    else:
        Cq[:, :n] *= -1
    bad = replace(rd, Q=SS(rd.Aq, Bq, Cq, rd.Dq))
    with pytest.raises(VerificationError) as exc:
        check_theorem2(p, nom, PAPER_FD, PAPER_FW2, bad)
    assert exc.value.report["(ii) T_z1w1 = central"].relative > 1e-2


def test_unstable_plant_theorem2():
    # An inverted (unstable) joint, designed at the optimal gamma.
    p = joint_problem(1.2, 7.232, -10.0, 0.24, 1.4464, 2.0)
    nom = h2_design(p)
    rd = robust_design(p, nom, "optimal")
    rep = check_theorem2(p, nom, PAPER_FD, PAPER_FW2, rd)
    assert rep.ok


def test_embedded_difference_realizes_the_difference_for_any_embedding():
    # [x_a; x_b] -> [x_a - V x_b; x_b] is a similarity for every V: the transfer matrix is Ga - Gb
    # whether or not V embeds Gb in Ga (V only changes the conditioning).
    rng = np.random.default_rng(7)
    Ga = SS(-3 * np.eye(4) + rng.standard_normal((4, 4)), rng.standard_normal((4, 2)),
            rng.standard_normal((3, 4)), rng.standard_normal((3, 2)))
    Gb = SS(-2 * np.eye(2) + 0.5 * rng.standard_normal((2, 2)), rng.standard_normal((2, 2)),
            rng.standard_normal((3, 2)), rng.standard_normal((3, 2)))
    V = rng.standard_normal((4, 2))
    E, D = embedded_difference(Ga, Gb, V), difference(Ga, Gb)
    for w in (0.0, 0.3, 2.0, 40.0):
        assert np.allclose(E(1j * w), D(1j * w), rtol=1e-12, atol=1e-12)
    assert np.isclose(hinf_norm(E)[0], hinf_norm(D)[0], rtol=1e-9)
    with pytest.raises(ValueError, match="does not fit"):
        embedded_difference(Ga, Gb, V[:3])


def test_theorem2_large_realizations_use_certified_bounds(paper_gamma11, monkeypatch):
    # Above EXACT_MAX_STATES the residuals are certified upper bounds: still far below the tolerance,
    # and a wrong Q still fails (ii) with the exact residual.
    import admittance.verification as ver

    p, nom, rd = paper_gamma11
    exact = check_theorem2(p, nom, PAPER_FD, PAPER_FW2, rd)
    monkeypatch.setattr(ver, "EXACT_MAX_STATES", 0)
    rep = check_theorem2(p, nom, PAPER_FD, PAPER_FW2, rd)
    assert rep.ok and all(c.bound or c.absolute == 0 for c in rep.checks)
    for a, b in zip(rep.checks, exact.checks):
        assert b.absolute <= a.absolute * (1 + 1e-9) + 1e-300 and a.relative <= THEOREM2_RTOL
    bad = replace(rd, Q=SS(rd.Aq, -rd.Bq, rd.Cq, rd.Dq))
    with pytest.raises(VerificationError) as exc:
        check_theorem2(p, nom, PAPER_FD, PAPER_FW2, bad)
    assert not exc.value.report["(ii) T_z1w1 = central"].bound
    assert exc.value.report["(ii) T_z1w1 = central"].relative > 1e-2


def test_rounding_floor_scales_with_the_gains_of_the_realization():
    from admittance.analysis.norms import rounding_floor

    # The same transfer matrix 1/(s+1), once plainly and once through a loop with gain k that cancels.
    base = rounding_floor(SS(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.zeros((1, 1))))
    floors = []
    for k in (1e2, 1e4, 1e6):
        A = np.array([[-1.0 - k, k], [0.0, -1.0]])  # x1 follows x2 with gain k; G = 1/(s+1) from x2
        G = SS(A, np.array([[0.0], [1.0]]), np.array([[0.0, 1.0]]), np.zeros((1, 1)))
        floors.append(rounding_floor(G))
    assert base < 1e-15 and floors[0] < floors[1] < floors[2]
    assert floors[2] > 1e3 * base


def test_difference_of_different_shapes_is_rejected():
    G = SS(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[0.0]]))
    H = SS(np.array([[-1.0]]), np.array([[1.0, 0.0]]), np.array([[1.0]]), np.array([[0.0, 0.0]]))
    with pytest.raises(ValueError, match="different shapes"):
        difference(G, H)




@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(random_theorem2_problem())
def test_random_theorem2(drawn):
    problem, seed = drawn
    P = problem.plant
    assume(all(c.ok and c.margin >= 1e-3 for c in assumption_checks(problem)))
    try:
        nom = h2_design(problem)
    except RiccatiError:
        assume(False)  # the draw nearly violates an assumption
    assume(gamma_optimal(problem) <= 1e3)
    rd = robust_design(problem, nom, "optimal")
    rng = np.random.default_rng(seed + 1)
    rep = check_theorem2(problem, nom, rng.standard_normal((P.m, P.n)), rng.standard_normal((P.m, P.q2)), rd)
    assert rep.ok and rep.worst_relative <= THEOREM2_RTOL


def test_theorem2_i_catches_an_observer_that_misses_w2(paper_gamma11, monkeypatch):
    # Mutation of the controller (11): the observer ignores the measured interaction force w2. Then the
    # residual f no longer vanishes under w2 and (i) must fail by an order-one residual.
    import admittance.verification as ver

    p, nom, rd = paper_gamma11
    real = ver.assemble_controller

    def broken(problem, F, L, Fd, Fw2, Q=None):
        K = real(problem, F, L, Fd, Fw2, Q=Q)
        B = K.B.copy()
        n, py = problem.plant.n, problem.plant.p
        B[:n, py:] = 0.0  # x_hat no longer driven by w2
        return SS(K.A, B, K.C, K.D)

    monkeypatch.setattr(ver, "assemble_controller", broken)
    with pytest.raises(VerificationError, match=r"\(i\)") as exc:
        check_theorem2(p, nom, PAPER_FD, PAPER_FW2, rd)
    assert exc.value.report["(i) T_z1w2 = (15)"].relative > 1e-2


@pytest.mark.slow
def test_rounding_level_never_loosens_a_check_beyond_the_cap(monkeypatch):
    # Weights over 7 decades: the loop's rounding level (1.5 relative to the small map (15)) would have
    # excused any error. The tolerance is capped: a (15) whose z1 feed-through is 50 % off fails, and so
    # does the correct design, whose rounding (2e-3) is beyond what can be certified.
    import admittance.verification as ver

    # joint_problem refuses this weight ratio (1e8 > limits.WEIGHT_RATIO_MAX, for this very reason): the same
    # joint with these weights as a state-space model.
    from admittance.builders import state_space_problem
    from admittance.verification import ROUNDING_CAP

    j = joint_problem(1.2, 7.232, 10.0, 0.24, 1.4464, 2.0)
    P0, D0 = j.plant, j.desired
    p = state_space_problem(A=P0.A, B1=P0.B1, B2=P0.B2, B3=P0.B3, C1=np.diag([1e6, 1e-1, 0.0])[:, :2],
                            D13=np.array([[0.0], [0.0], [1e-2]]), C3=P0.C3, D31=P0.D31, Cd=P0.Cd, Ad=D0.Ad,
                            Bd=D0.Bd, gamma=j.gamma)
    nom = h2_design(p)
    rd = robust_design(p, nom, "optimal")
    P, D = p.plant, p.desired
    X = np.linalg.lstsq(P.B3, np.hstack([D.Ad - P.A, D.Bd - P.B2]), rcond=None)[0]
    Fd, Fw2 = X[:, :P.n] - nom.F, X[:, P.n:]
    with pytest.raises(VerificationError) as exc:
        check_theorem2(p, nom, Fd, Fw2, rd)
    assert all(c.tolerance <= ROUNDING_CAP for c in exc.value.report.checks)
    real = ver.nominal_maps

    def wrong(problem, F, Fd, Fw2):
        T1, T2 = real(problem, F, Fd, Fw2)
        return SS(T1.A, T1.B, T1.C, 1.5 * T1.D), T2

    monkeypatch.setattr(ver, "nominal_maps", wrong)
    with pytest.raises(VerificationError) as exc:
        check_theorem2(p, nom, Fd, Fw2, rd)
    assert exc.value.report["(i) T_z1w2 = (15)"].relative > 0.1


def test_central_difference_is_a_realization_of_the_difference(paper_gamma11):
    # Coordinates [x; x_h; x_hat - x_a; x_hat], the central loop embedded, groups balanced and exactly
    # uncontrollable/unobservable groups removed: the transfer matrix is still w1_loop - central. Checked
    # against a *different* central loop (gamma 15), whose difference from the loop is of order one.
    from admittance.verification import _central_difference

    p, nom, rd = paper_gamma11
    K = assemble_controller(p, nom.F, nom.L, np.zeros((1, 2)), np.zeros((1, 1)), Q=rd.Q)
    w1 = w1_loop(p, K)
    other = central_closed_loop(p, robust_design(p, nom, 15.0).central)
    E, D = _central_difference(w1, other, p.plant.n), difference(w1, other)
    for w in (0.0, 0.5, 3.0, 70.0):
        np.testing.assert_allclose(E(1j * w), D(1j * w), rtol=1e-9, atol=1e-12)
    same = _central_difference(w1, central_closed_loop(p, rd.central), p.plant.n)
    assert hinf_norm(same)[0] < 1e-12 * hinf_norm(central_closed_loop(p, rd.central))[0]


def test_group_balance_keeps_the_transfer_matrix_and_drops_exactly_dead_groups():
    from admittance.verification import _group_balance

    rng = np.random.default_rng(5)
    A = -4 * np.eye(5) + rng.standard_normal((5, 5))
    A[3:, :3] = 0.0  # states 3, 4: no coupling in and no input -> exactly uncontrollable
    B = rng.standard_normal((5, 2))
    B[3:] = 0.0
    A[:3, :3] *= 1.0
    A[0, 1] *= 1e6  # badly scaled coupling inside group 0
    G = SS(A, B, rng.standard_normal((2, 5)), rng.standard_normal((2, 2)))
    H = _group_balance(G, [np.array([0]), np.array([1, 2]), np.array([3, 4])])
    assert H.A.shape == (3, 3)
    for w in (0.0, 1.0, 10.0):
        np.testing.assert_allclose(H(1j * w), G(1j * w), rtol=1e-10)
