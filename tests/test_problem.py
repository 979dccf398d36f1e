"""Problem model (6), (7), (9), (10): shapes, builders and validation messages."""

import numpy as np
import pytest

from admittance import (
    AdmittanceProblem,
    DesiredAdmittance,
    GeneralizedPlant,
    InvalidInputError,
    joint_problem,
    joints_problem,
    state_space_problem,
)
from admittance.examples import paper


def test_paper_matrices_match_section_iv():
    # Source: Section IV of the paper, m = 1.2, b = 7.232, k = 10.0, desired 0.2 (m, b, k).
    p = paper()
    m, b, k = 1.2, 7.232, 10.0
    P = p.plant
    np.testing.assert_allclose(P.A, [[0, 1], [-k / m, -b / m]], rtol=1e-15)
    np.testing.assert_allclose(P.B1, [[0, 0], [1 / m, 0]], rtol=1e-15)
    np.testing.assert_allclose(P.B2, [[0], [1 / m]], rtol=1e-15)
    np.testing.assert_allclose(P.B3, [[0], [1 / m]], rtol=1e-15)
    np.testing.assert_allclose(P.C1, [[1000, 0], [0, 10], [0, 0]], rtol=1e-15)
    np.testing.assert_allclose(P.D13, [[0], [0], [1]], rtol=1e-15)
    np.testing.assert_allclose(P.C3, [[1, 0]], rtol=1e-15)
    np.testing.assert_allclose(P.D31, [[0, 0.01]], rtol=1e-15)
    np.testing.assert_allclose(P.Cd, [[0, 1]], rtol=1e-15)
    md, bd, kd = 0.2 * m, 0.2 * b, 0.2 * k
    np.testing.assert_allclose(p.desired.Ad, [[0, 1], [-kd / md, -bd / md]], rtol=1e-14)
    np.testing.assert_allclose(p.desired.Bd, [[0], [1 / md]], rtol=1e-14)
    assert (P.n, P.m, P.p, P.q1, P.q2, P.q3) == (2, 1, 1, 2, 1, 3)
    assert p.gamma == 11.0


def test_matrices_are_read_only():
    P = paper().plant
    with pytest.raises(ValueError):
        P.A[0, 0] = 5.0


@pytest.mark.parametrize(
    "name, bad, expected",
    [
        ("B1", np.zeros((3, 2)), r"B1 has the wrong shape: expected \(2, any\) but found \(3, 2\)"),
        ("D13", np.zeros((3, 2)), r"D13 has the wrong shape: expected \(3, 1\) but found \(3, 2\)"),
        ("Cd", np.zeros((2, 2)), r"Cd has the wrong shape: expected \(1, 2\) but found \(2, 2\)"),
        ("D31", np.zeros((1, 3)), r"D31 has the wrong shape: expected \(1, 2\) but found \(1, 3\)"),
        ("A", np.zeros((2, 3)), r"A must be square"),
    ],
)
def test_shape_errors_name_the_matrix(name, bad, expected):
    mats = paper().plant.matrices()
    mats[name] = bad
    with pytest.raises(InvalidInputError, match=expected):
        GeneralizedPlant(**mats)


def test_non_finite_entry_is_named():
    mats = paper().plant.matrices()
    A = np.array(mats["A"])
    A[1, 0] = np.nan
    mats["A"] = A
    with pytest.raises(InvalidInputError, match=r"A\[1, 0\] is nan"):
        GeneralizedPlant(**mats)


def test_desired_state_dimension_other_than_plant_needs_C1d():
    p = paper()
    d = DesiredAdmittance(Ad=[[-1.0]], Bd=[[1.0]], Cd=[[1.0]])
    with pytest.raises(InvalidInputError, match=r"desired model has 1 states and the plant 2.*C1d \(3, 1\)"):
        AdmittanceProblem(plant=p.plant, desired=d)
    with pytest.raises(InvalidInputError, match=r"C1d has the wrong shape: expected \(3, 1\)"):
        AdmittanceProblem(plant=p.plant, desired=d, C1d=np.zeros((3, 2)))
    q = AdmittanceProblem(plant=p.plant, desired=d, C1d=[[0.0], [10.0], [0.0]])
    assert q.nd == 1 and not q.shared_coordinates


def test_default_C1d_and_Cdd_are_the_papers():
    p = paper()
    assert p.shared_coordinates
    assert np.array_equal(p.C1d, p.plant.C1) and np.array_equal(p.Cdd, p.plant.Cd)


@pytest.mark.parametrize("gamma", [0.0, -1.0, float("nan"), float("inf"), "best", None])
def test_gamma_validation(gamma):
    p = paper()
    with pytest.raises(InvalidInputError, match="gamma"):
        AdmittanceProblem(plant=p.plant, desired=p.desired, gamma=gamma)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(inertia=0.0), "inertia must be positive"),
        (dict(inertia=-1.2), "inertia must be positive"),
        (dict(damping=float("inf")), "damping must be finite"),
        (dict(noise=0.0), "noise must be positive"),
        (dict(desired_inertia=float("nan")), "desired inertia must be positive"),
        (dict(effort_weight=-1.0), "effort weight must be positive"),
    ],
)
def test_joint_builder_rejects_bad_physics(kwargs, match):
    base = dict(inertia=1.2, damping=7.232, stiffness=10.0, desired_inertia=0.24,
                desired_damping=1.4464, desired_stiffness=2.0)
    base.update(kwargs)
    with pytest.raises(InvalidInputError, match=match):
        joint_problem(**base)


def test_joints_builder_is_mimo_and_reduces_to_joint():
    # Two uncoupled copies of the paper's joint must give a block-diagonal version of it.
    one = paper().plant
    two = joints_problem(1.2 * np.eye(2), 7.232 * np.eye(2), 10.0 * np.eye(2),
                         0.24 * np.eye(2), 1.4464 * np.eye(2), 2.0 * np.eye(2)).plant
    assert (two.n, two.m, two.p, two.q1, two.q2, two.q3) == (4, 2, 2, 4, 2, 6)
    # Joint 0 occupies states (0, 2) = (q0, q0').
    idx = [0, 2]
    np.testing.assert_allclose(two.A[np.ix_(idx, idx)], one.A, rtol=1e-15)
    np.testing.assert_allclose(two.B3[idx, 0:1], one.B3, rtol=1e-15)


def test_joints_builder_rejects_asymmetric_and_indefinite_inertia():
    with pytest.raises(InvalidInputError, match="inertia must be symmetric"):
        joints_problem([[1.0, 0.2], [0.0, 1.0]], np.eye(2), np.eye(2), np.eye(2), np.eye(2), np.eye(2))
    with pytest.raises(InvalidInputError, match="inertia must be positive definite"):
        joints_problem([[1.0, 2.0], [2.0, 1.0]], np.eye(2), np.eye(2), np.eye(2), np.eye(2), np.eye(2))


def test_state_space_builder_round_trips_paper():
    p = paper()
    mats = p.plant.matrices()
    q = state_space_problem(**mats, Ad=p.desired.Ad, Bd=p.desired.Bd)
    for k, v in mats.items():
        np.testing.assert_array_equal(getattr(q.plant, k), v)


def test_statespace_plant_signals_in_no_group_are_an_error_unless_unused():
    import control

    from admittance import InvalidInputError
    from admittance.builders import problem_from_statespace
    from admittance.examples import paper

    P = paper().plant
    B = np.hstack([P.B1, P.B2, P.B3, np.ones((2, 1))])  # an extra input "spare"
    C = np.vstack([P.C1, P.C3, P.Cd])
    D = np.zeros((5, 5))
    D[0:3, 3:4] = P.D13
    D[3:4, 0:2] = P.D31
    G = control.ss(P.A, B, C, D, inputs=["d", "n", "tau", "u", "spare"],
                   outputs=["e1", "e2", "e3", "y", "omega"])
    Y = control.ss(paper().desired.Ad, paper().desired.Bd, P.Cd, 0)
    groups = dict(disturbance=["d", "n"], interaction="tau", control="u", performance=["e1", "e2", "e3"],
                  measurement="y", passivity="omega")
    with pytest.raises(InvalidInputError, match=r"\['spare'\] belong to no group.*unused"):
        problem_from_statespace(G, Y, **groups)
    p = problem_from_statespace(G, Y, unused="spare", **groups)
    np.testing.assert_allclose(p.plant.B3, P.B3)
