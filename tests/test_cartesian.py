"""Cartesian admittance at a robot's frame (issue 13): the guarantees on the loop rebuilt here.

The closed loop is assembled in this file from the plant's matrices and the controller (11) as
returned, independently of admittance.closedloop; its stability and the passivity of the
Cartesian admittance (wrench on the selected axes -> twist of the frame) are then decided by the
exact test and cross-checked against python-control's LMI test and a frequency grid.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio", reason="the robots extra (pip install 'admittance[robots]') is not installed")

import control  # noqa: E402

from admittance import design  # noqa: E402
from admittance.analysis import hinf_norm, passivity  # noqa: E402
from admittance.exceptions import InvalidInputError  # noqa: E402
from admittance.robots.problem import urdf_problem  # noqa: E402
from admittance.taskspace import axis_selection, cartesian_problem, null_space_basis  # noqa: E402

POSE = [0.3, 0.8, -0.5]


def _rebuilt_loop(result):
    """The loop (6) + (11) from the plant and the controller's realization, w = [w1; w2] -> [z2; z1-free]."""
    P = result.problem.plant
    Ak, Bk, Ck, Dk = result.controller
    p = P.p
    Dky, Dkw, Bky, Bkw = Dk[:, :p], Dk[:, p:], Bk[:, :p], Bk[:, p:]
    A = np.block([[P.A + P.B3 @ Dky @ P.C3, P.B3 @ Ck], [Bky @ P.C3, Ak]])
    B_w2 = np.vstack([P.B2 + P.B3 @ Dkw, Bkw])
    B_w1 = np.vstack([P.B1 + P.B3 @ Dky @ P.D31, Bky @ P.D31])
    C_z2 = np.hstack([P.Cd, np.zeros((P.q2, Ak.shape[0]))])
    return A, B_w1, B_w2, C_z2


@pytest.fixture(scope="module")
def planar_design():
    problem = urdf_problem(robot="planar_arm", pose=POSE, frame="tool", axes=["x", "z"], desired_inertia=1.5,
                           desired_damping=15.0, desired_stiffness=100.0)
    return design(problem, gamma="optimal")


def test_planar_cartesian_loop_is_stable_and_the_admittance_passive(planar_design):
    r = planar_design
    A, B_w1, B_w2, C_z2 = _rebuilt_loop(r)
    assert np.linalg.eigvals(A).real.max() < 0  # every state, null-space motion included
    T = control.ss(A, B_w2, C_z2, np.zeros((2, 2)))
    verdict = passivity(T)
    assert verdict.passive
    # The rebuilt T_z2w2 is the design's T_z2w2 (relative H-infinity distance).
    Td = control.ss(*r.admittance)
    assert hinf_norm(T - Td)[0] <= 1e-8 * max(hinf_norm(T)[0], 1.0)
    # Independent cross-checks: python-control's LMI test and a dense grid of lambda_min(T + T^H).
    assert control.ispassive(T)
    w = np.logspace(-3, 4, 600)
    H = np.array([C_z2 @ np.linalg.solve(1j * wi * np.eye(A.shape[0]) - A, B_w2) for wi in w])
    lam = np.array([np.linalg.eigvalsh(h + h.conj().T).min() for h in H])
    assert lam.min() >= -1e-9 * np.abs(H).max()


def test_planar_cartesian_admittance_approaches_the_desired_model(planar_design):
    # At low frequency the frame's twist per unit wrench is the desired model's s / (m s^2 + b s + k) per axis.
    r = planar_design
    A, _, B_w2, C_z2 = _rebuilt_loop(r)
    m, b, k = 1.5, 15.0, 100.0
    for wi in (0.3, 1.0, 3.0):
        H = C_z2 @ np.linalg.solve(1j * wi * np.eye(A.shape[0]) - A, B_w2)
        desired = 1j * wi / (m * (1j * wi) ** 2 + b * 1j * wi + k)
        assert np.allclose(H, desired * np.eye(2), atol=0.05 * abs(desired))


def test_planar_cartesian_tightness_of_passivity(planar_design):
    # Tightness: the exact test's margin is attained; subtracting a feed-through a little larger than
    # the margin (relative 1e-6 of the admittance's size) must make the admittance non-passive.
    r = planar_design
    A, _, B_w2, C_z2 = _rebuilt_loop(r)
    T = control.ss(A, B_w2, C_z2, np.zeros((2, 2)))
    v = passivity(T)
    shift = abs(v.margin) / 2 + 1e-6 * hinf_norm(T)[0]
    assert not passivity(control.ss(A, B_w2, C_z2, -shift * np.eye(2))).passive


def test_null_space_weights_are_needed_for_a_redundant_arm():
    # A 3-joint arm on 2 axes: without weight on the null space, its motion is unobservable in z1.
    from admittance.robots import linearize, load_robot

    lin = linearize(load_robot(robot="planar_arm"), POSE, frame="tool")
    Js = axis_selection(["x", "z"]) @ lin.jacobian
    N = null_space_basis(Js)
    assert N.shape == (3, 1) and np.allclose(Js @ N, 0.0, atol=1e-12) and np.allclose(N.T @ N, 1.0)
    p = cartesian_problem(lin.inertia, lin.damping, lin.stiffness, lin.jacobian, ["x", "z"], 1.5, 15.0, 100.0)
    # C1 sees every joint direction: [J_s; N'] is square and invertible.
    C1q = p.plant.C1[[0, 1, 4], :3]
    assert np.linalg.matrix_rank(C1q) == 3


def test_cartesian_errors_are_named():
    from admittance.robots import linearize, load_robot

    lin = linearize(load_robot(robot="planar_arm"), POSE, frame="tool")
    with pytest.raises(InvalidInputError, match="unknown axis 'w'"):
        axis_selection(["x", "w"])
    with pytest.raises(InvalidInputError, match="lists an axis twice"):
        axis_selection(["x", "x"])
    with pytest.raises(InvalidInputError, match="singular at the pose"):  # a planar arm cannot move along y
        cartesian_problem(lin.inertia, lin.damping, lin.stiffness, lin.jacobian, ["x", "y"], 1.0, 10.0, 50.0)
    with pytest.raises(InvalidInputError, match="4 axes are selected but the robot has 3 joints"):
        cartesian_problem(lin.inertia, lin.damping, lin.stiffness, lin.jacobian, ["x", "z", "ry", "rx"], 1.0, 10.0, 50.0)
    with pytest.raises(InvalidInputError, match="desired.inertia must be positive definite"):
        cartesian_problem(lin.inertia, lin.damping, lin.stiffness, lin.jacobian, ["x", "z"], [1.0, 0.0], 10.0, 50.0)
    with pytest.raises(InvalidInputError, match="axes needs plant.frame"):
        urdf_problem(robot="planar_arm", pose=POSE, axes=["x"], desired_inertia=1, desired_damping=1, desired_stiffness=1)
