"""URDF robots through pinocchio (issue 13): loading, linearization against ABA, name lookup."""

from __future__ import annotations

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio", reason="the robots extra (pip install 'admittance[robots]') is not installed")

from _problems import has_panda  # noqa: E402
from admittance.exceptions import InvalidInputError  # noqa: E402
from admittance.robots import linearize, load_robot, robot_urdf  # noqa: E402

PANDA_READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
PANDA_FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]




needs_erd = pytest.mark.skipif(not has_panda(), reason="example-robot-data is not installed")


def _fd_state_matrix(robot, lin, h: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Central finite differences of x' = f(x, u) built on pinocchio's ABA, about (q0, 0, u = 0).

    The robot model is M q'' + C q' + g + D q' = g(q0) + u: ABA gives q'' for the torque
    g(q0) + u - D q' (ABA itself has no joint damping).
    """
    model = robot.model
    data = model.createData()
    k = lin.k
    D = np.diag(lin.damping)

    def f(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        q, v = x[:k], x[k:]
        a = pin.aba(model, data, q, v, lin.gravity_torque + u - D * v)
        return np.concatenate([v, a])

    x0 = np.concatenate([lin.pose, np.zeros(k)])
    A = np.zeros((2 * k, 2 * k))
    B = np.zeros((2 * k, k))
    for i in range(2 * k):
        e = np.zeros(2 * k)
        e[i] = h
        A[:, i] = (f(x0 + e, np.zeros(k)) - f(x0 - e, np.zeros(k))) / (2 * h)
    for i in range(k):
        e = np.zeros(k)
        e[i] = h
        B[:, i] = (f(x0, e) - f(x0, -e)) / (2 * h)
    return A, B


def _linear(lin) -> tuple[np.ndarray, np.ndarray]:
    k = lin.k
    Minv = np.linalg.inv(lin.inertia)
    A = np.block([[np.zeros((k, k)), np.eye(k)], [-Minv @ lin.stiffness, -Minv @ lin.damping]])
    return A, np.vstack([np.zeros((k, k)), Minv])


@pytest.mark.parametrize("pose", [[0.3, 0.8, -0.5], [0.0, 0.0, 0.0], [-1.2, 2.0, 1.0]])
def test_planar_arm_linearization_matches_aba_finite_differences(pose):
    robot = load_robot(robot="planar_arm")
    lin = linearize(robot, pose, frame="tool")
    A, B = _linear(lin)
    Afd, Bfd = _fd_state_matrix(robot, lin)
    # Central differences with h = 1e-6: truncation O(h^2) and rounding O(eps/h) ~ 1e-10 relative.
    assert np.allclose(A, Afd, rtol=1e-6, atol=1e-6 * np.abs(A).max())
    assert np.allclose(B, Bfd, rtol=1e-6, atol=1e-6 * np.abs(B).max())
    # g(q0) is the torque that holds the pose: ABA with it gives zero acceleration.
    data = robot.model.createData()
    assert np.abs(pin.aba(robot.model, data, lin.pose, np.zeros(3), lin.gravity_torque)).max() < 1e-10


def test_planar_arm_jacobian_matches_finite_differences_of_the_tool_position():
    robot = load_robot(robot="planar_arm")
    q0 = np.array([0.3, 0.8, -0.5])
    lin = linearize(robot, q0, frame="tool")
    data = robot.model.createData()
    fid = robot.frame_id("tool")
    h = 1e-6

    def pos(q):
        pin.framesForwardKinematics(robot.model, data, q)
        return data.oMf[fid].translation.copy()

    Jfd = np.column_stack([(pos(q0 + h * e) - pos(q0 - h * e)) / (2 * h) for e in np.eye(3)])
    assert np.allclose(lin.jacobian[:3], Jfd, atol=1e-8)
    # Independent closed form for the planar arm (links 0.40, 0.35, 0.25 m, joints about y, x-z plane):
    # x = sum L_i cos(phi_i), z = -sum L_i sin(phi_i) with phi_i the cumulative angle.
    L = np.array([0.40, 0.35, 0.25])
    phi = np.cumsum(q0)
    assert np.allclose(lin.frame_position, [np.sum(L * np.cos(phi)), 0.0, -np.sum(L * np.sin(phi))], atol=1e-12)
    # The arm rotates about y: the angular velocity is (0, sum dq, 0).
    assert np.allclose(lin.jacobian[3:], [[0, 0, 0], [1, 1, 1], [0, 0, 0]], atol=1e-12)


def test_planar_arm_gravity_is_the_potential_gradient():
    # Independent of pinocchio's dynamics: g = dV/dq with V = sum m_i g0 z_com_i from the closed-form kinematics.
    robot = load_robot(robot="planar_arm")
    masses, lengths, com = np.array([3.0, 2.0, 1.0]), np.array([0.40, 0.35, 0.25]), np.array([0.2, 0.175, 0.125])
    g0 = 9.81

    def V(q):
        phi = np.cumsum(q)
        z_joint = np.concatenate([[0.0], -np.cumsum(lengths * np.sin(phi))[:-1]])
        return float(np.sum(masses * g0 * (z_joint - com * np.sin(phi))))

    q0 = np.array([0.3, 0.8, -0.5])
    lin = linearize(robot, q0)
    h = 1e-5
    grad = np.array([(V(q0 + h * e) - V(q0 - h * e)) / (2 * h) for e in np.eye(3)])
    hess = np.array([[(V(q0 + h * a + h * b) - V(q0 + h * a - h * b) - V(q0 - h * a + h * b) + V(q0 - h * a - h * b))
                      / (4 * h * h) for b in np.eye(3)] for a in np.eye(3)])
    assert np.allclose(lin.gravity_torque, grad, rtol=1e-7, atol=1e-8)
    assert np.allclose(lin.stiffness, hess, rtol=1e-4, atol=1e-4)
    assert np.allclose(np.diag(lin.damping), [0.5, 0.3, 0.1])  # the URDF's <dynamics damping>


def test_rotor_inertia_is_reflected_through_the_gear_ratio():
    base = linearize(load_robot(robot="planar_arm"), [0.1, 0.2, 0.3])
    geared = linearize(load_robot(robot="planar_arm", rotor_inertia=[1e-4, 2e-4, 3e-4], gear_ratio=[100, 50, 10]),
                       [0.1, 0.2, 0.3])
    assert np.allclose(np.diag(geared.inertia - base.inertia), [1.0, 0.5, 0.03], rtol=1e-12)


def test_robot_errors_are_named():
    with pytest.raises(InvalidInputError, match="pose must list 3 joint positions"):
        linearize(load_robot(robot="planar_arm"), [0.1, 0.2])
    with pytest.raises(InvalidInputError, match="no frame 'tol'.*'tool'"):
        linearize(load_robot(robot="planar_arm"), [0.1, 0.2, 0.3], frame="tol")
    with pytest.raises(InvalidInputError, match="no joint 'elbw'.*'elbow'"):
        load_robot(robot="planar_arm", locked_joints=["elbw"])
    with pytest.raises(InvalidInputError, match="URDF file not found"):
        load_robot(urdf="/nonexistent/arm.urdf")
    with pytest.raises(InvalidInputError, match="gear_ratio needs plant.rotor_inertia"):
        load_robot(robot="planar_arm", gear_ratio=[2, 2, 2])


def test_locked_joints_are_removed():
    robot = load_robot(robot="planar_arm", locked_joints=["wrist"])
    assert robot.joint_names == ["shoulder", "elbow"]
    lin = linearize(robot, [0.3, 0.8], frame="tool")
    assert lin.inertia.shape == (2, 2) and lin.jacobian.shape == (6, 2)


@needs_erd
def test_panda_linearization_matches_aba_finite_differences():
    robot = load_robot(robot="panda", locked_joints=PANDA_FINGERS)
    assert robot.nv == 7
    lin = linearize(robot, PANDA_READY, frame="panda_hand")
    A, B = _linear(lin)
    Afd, Bfd = _fd_state_matrix(robot, lin)
    assert np.allclose(A, Afd, rtol=1e-5, atol=1e-6 * np.abs(A).max())
    assert np.allclose(B, Bfd, rtol=1e-5, atol=1e-6 * np.abs(B).max())
    # The Panda at its ready pose: gravity destabilizes some directions (K has negative eigenvalues),
    # joint 1 turns about the vertical (no gravity stiffness), effort limits are the URDF's.
    assert np.linalg.eigvalsh(lin.stiffness).min() < 0
    assert np.allclose(lin.stiffness[0], 0.0, atol=1e-9)
    assert lin.effort_limit.tolist() == [87.0] * 4 + [12.0] * 3


@needs_erd
def test_example_robot_data_names():
    assert robot_urdf("panda").name == "panda.urdf"
    assert robot_urdf("ur5").name == "ur5_robot.urdf"
    with pytest.raises(InvalidInputError, match="did you mean 'panda'"):
        robot_urdf("pandaa")


def test_joint_space_urdf_problem_is_the_linearization():
    from admittance.robots.problem import robot_setup, urdf_problem

    p = urdf_problem(robot="planar_arm", pose=[0.3, 0.8, -0.5], desired_inertia=[0.3, 0.15, 0.05],
                     desired_damping=[3.0, 1.5, 0.5], desired_stiffness=[10.0, 5.0, 2.0])
    lin = robot_setup(p).linearization
    Minv = np.linalg.inv(lin.inertia)
    assert np.allclose(p.plant.A[3:, :3], -Minv @ lin.stiffness, rtol=1e-12, atol=1e-12)
    assert np.allclose(p.plant.A[3:, 3:], -Minv @ lin.damping, rtol=1e-12, atol=1e-12)
    assert np.allclose(p.plant.B2[3:], Minv, rtol=1e-12)  # w2: joint torques
    assert np.allclose(p.metadata["gravity_torque"], lin.gravity_torque)
    assert not robot_setup(p).cartesian
