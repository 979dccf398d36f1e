"""Assumptions 1-3, R1 > 0, R3 > 0: each failure names the assumption and its evidence."""

import numpy as np
import pytest

from admittance import AssumptionError
from admittance.assumptions import assumption_checks, check_assumptions
from admittance.builders import state_space_problem
from admittance.examples import paper


def _paper_mats(**changes):
    p = paper()
    mats = {**p.plant.matrices(), "Ad": p.desired.Ad, "Bd": p.desired.Bd}
    mats.update(changes)
    return mats


def test_paper_example_satisfies_all():
    checks = check_assumptions(paper())
    assert [c.name for c in checks] == [
        "R1 > 0", "R3 > 0", "Assumption 1", "Assumption 2", "Assumption 3 (i)", "Assumption 3 (ii)",
    ]
    assert all(c.ok for c in checks)
    assert all(c.margin > 0 for c in checks)


def _fails(mats, assumption, match):
    problem = state_space_problem(**mats)
    with pytest.raises(AssumptionError, match=match) as info:
        check_assumptions(problem)
    assert info.value.assumption == assumption
    # The report form lists the same failure without raising.
    bad = [c for c in assumption_checks(problem) if not c.ok]
    assert bad and bad[0].name == assumption


def test_r1_singular():
    _fails(_paper_mats(D13=[[0.0], [0.0], [0.0]]), "R1 > 0", r"R1 > 0 fails: R1 = D13'D13 is singular")


def test_r3_singular():
    _fails(_paper_mats(D31=[[0.0, 0.0]]), "R3 > 0", r"R3 > 0 fails: R3 = D31 D31' is singular")


def test_unstabilizable():
    # Inverted load (k = -10): eigenvalue +1.16 that no actuator reaches.
    m, b, k = 1.2, 7.232, -10.0
    A = [[0.0, 1.0], [-k / m, -b / m]]
    lam = max(np.linalg.eigvals(A).real)
    _fails(_paper_mats(A=A, B3=[[0.0], [0.0]]), "Assumption 1",
           rf"\(A, B3\) is not stabilizable; the eigenvalue {lam:.6g}")


def test_undetectable():
    m, b, k = 1.2, 7.232, -10.0
    A = np.array([[0.0, 1.0], [-k / m, -b / m]])
    lam, V = np.linalg.eig(A)
    v = V[:, np.argmax(lam.real)].real
    C3 = [[-v[1], v[0]]]  # orthogonal to the unstable eigenvector: that mode is invisible
    _fails(_paper_mats(A=A, C3=C3), "Assumption 1", r"\(C3, A\) is not detectable")


def test_desired_not_hurwitz():
    md, bd, kd = 0.24, -1.4464, 2.0  # negative damping
    _fails(_paper_mats(Ad=[[0.0, 1.0], [-kd / md, -bd / md]]), "Assumption 2", r"Ad is not Hurwitz")


def test_desired_not_passive():
    # A position admittance 1/(m s^2 + b s + k) is not positive real: its phase reaches -180 degrees.
    _fails(_paper_mats(Cd=[[1.0, 0.0]]), "Assumption 2", r"desired admittance w2 -> y_d is not passive")


def test_assumption_3i_rank_drop_on_axis():
    # Undamped joint (b = 0) whose oscillation is not weighted in z1: zero of u -> z1 at w = sqrt(k/m).
    m, k = 1.2, 10.0
    A = [[0.0, 1.0], [-k / m, 0.0]]
    w = np.sqrt(k / m)
    _fails(_paper_mats(A=A, C1=np.zeros((3, 2))), "Assumption 3 (i)", rf"loses column rank at w = {w:.6g}")


def test_assumption_3ii_rank_drop_on_axis():
    m, k = 1.2, 10.0
    A = [[0.0, 1.0], [-k / m, 0.0]]
    w = np.sqrt(k / m)
    _fails(_paper_mats(A=A, B1=np.zeros((2, 2))), "Assumption 3 (ii)", rf"loses row rank at w = {w:.6g}")
