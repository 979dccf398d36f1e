"""Cartesian admittance at a robot's frame (issue 13): the guarantees on the loop rebuilt here.

The closed loop is assembled in this file from the plant's matrices and the controller (11) as
returned, independently of admittance.closedloop; its stability and the passivity of the
Cartesian admittance (wrench on the selected axes -> twist of the frame) are then decided by the
exact test and cross-checked against python-control's LMI test and a frequency grid.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pinocchio", reason="the robots extra (pip install 'admittance[robots]') is not installed")

import control  # noqa: E402

from _problems import has_panda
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


@pytest.mark.slow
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


def test_planar_cartesian_admittance_is_within_the_tracking_bound_of_the_desired_model(planar_design):
    # z1 holds Wp (J dq - p_d) and Wv (J dq' - p_d'): each is a block of T_z1w2, so at every frequency the
    # twist error per unit wrench is bounded by ||T_z1w2||_inf times min(w / Wp, 1 / Wv). Checked on the
    # loop rebuilt here against the desired model s / (m s^2 + b s + k) on each axis.
    r = planar_design
    A, _, B_w2, C_z2 = _rebuilt_loop(r)
    m, b, k, Wp, Wv = 1.5, 15.0, 100.0, 1000.0, 10.0
    bound = r.feedforward.hinf_z1w2
    for wi in (0.1, 0.3, 1.0, 3.0, 10.0, 30.0):
        H = C_z2 @ np.linalg.solve(1j * wi * np.eye(A.shape[0]) - A, B_w2)
        desired = 1j * wi / (m * (1j * wi) ** 2 + b * 1j * wi + k)
        err = np.linalg.norm(H - desired * np.eye(2), 2)
        assert err <= bound * min(wi / Wp, 1 / Wv) * (1 + 1e-6)
        if wi <= 3.0:  # below the desired model's corner (8 rad/s) the bound is 16 % of the desired admittance
            assert err < 0.2 * abs(desired)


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


@pytest.mark.slow
def test_nonlinear_simulation_agrees_with_the_linear_loop_for_small_pushes(planar_design):
    # For a push small enough that the robot stays at its linearization point, the multibody simulation
    # (pinocchio ABA, RK4, the sampled controller) must reproduce the continuous linear closed loop
    # rebuilt here (scipy's lsim), up to the sampling (1 kHz) and the second-order nonlinear terms.
    from scipy.signal import lsim

    from admittance.robots.simulate import RobotScenario, simulate_robot

    r = planar_design
    sc = RobotScenario(force_amplitude=0.05, push_duration=2.0, payload=0.0, hold=1.0)
    sim = simulate_robot(r.problem, {"complementary": r.sampled_controller(sc.rate)}, sc)
    A, _, B_w2, _ = _rebuilt_loop(r)
    Js = r.problem.metadata["cartesian"]["jacobian"]
    C_pos = np.hstack([Js, np.zeros((2, A.shape[0] - Js.shape[1]))])
    t = sim.time
    _, y, _ = lsim((A, B_w2, C_pos, np.zeros((2, 2))), sim.force, t)
    moved = sim.motion["complementary"]
    scale = np.abs(y).max()
    assert scale > 1e-4  # the push moves the tool (0.05 N on a 100 N/m desired spring: ~0.5 mm)
    # Measured 1.2e-3 (the half-sample effects of sampling at 1 kHz); 5e-3 leaves room for rounding only.
    assert np.abs(moved - y).max() < 5e-3 * scale
    # And the desired model's response from the simulation is the desired model's own (exact, linear).
    Dm = r.problem.desired
    _, yd, _ = lsim((Dm.Ad, Dm.Bd, np.hstack([np.eye(2), np.zeros((2, 2))]), np.zeros((2, 2))), sim.force, t)
    assert np.abs(sim.desired - yd).max() < 1e-3 * np.abs(yd).max()


def test_robot_scenario_pushes_one_axis_at_a_time():
    from admittance.robots.simulate import RobotScenario

    sc = RobotScenario(force_amplitude=2.0, force_frequency=0.5, push_duration=2.0)
    assert sc.onset(3) == 6.0 and sc.total(3) == 10.0
    assert np.allclose(sc.force(0.5, 3), [2.0, 0.0, 0.0])
    assert np.allclose(sc.force(2.5, 3), [0.0, 2.0, 0.0])
    assert np.allclose(sc.force(7.0, 3), 0.0)
    with pytest.raises(InvalidInputError, match="push_duration must be a positive"):
        RobotScenario(push_duration=0.0)


def _drift_removed(result, A, B, C):
    """Remove the desired model's drift modes (free-drive axes) from the rebuilt loop.

    The loop built here has state [x; x_hat; x_d; x_q]; along a free direction W of Ad the plant and
    the observer rest in the steady posture X held by the effort U (A X + B3 U = 0), so V = [X; X; W; 0]
    satisfies A V = 0 and C V = 0 (the twist vanishes at rest). Both are checked, then the modes are
    removed by the coordinates [V, V_perp], which keep the transfer matrix.
    """
    from admittance.freedrive import axis_modes, steady_state

    P = result.problem.plant
    modes = axis_modes(result.problem.desired)
    X = steady_state(result.problem, modes).X
    nq = A.shape[0] - 2 * P.n - modes.W.shape[0]
    V = np.vstack([X, X, modes.W, np.zeros((nq, modes.r))])
    assert np.linalg.norm(A @ V) <= 1e-8 * np.linalg.norm(A) * np.linalg.norm(V)
    assert np.linalg.norm(C @ V) <= 1e-8 * np.linalg.norm(C) * np.linalg.norm(V)
    Q, _ = np.linalg.qr(V, mode="complete")
    T = np.hstack([V, Q[:, modes.r:]])
    Ti = np.linalg.inv(T)
    r = modes.r
    return (Ti @ A @ T)[r:, r:], (Ti @ B)[r:], (C @ T)[:, r:]


@pytest.mark.slow
def test_mixed_free_drive_cartesian_loop_is_stable_and_passive():
    # Free drive on x (zero stiffness), a spring on z: the Remark 1 formulation on a Cartesian problem.
    problem = urdf_problem(robot="planar_arm", pose=POSE, frame="tool", axes=["x", "z"], desired_inertia=1.5,
                           desired_damping=15.0, desired_stiffness=[0.0, 100.0])
    assert problem.metadata["cartesian"]["effort_reference"] == "holding"
    r = design(problem, gamma="optimal")
    assert np.isfinite(r.feedforward.hinf_z1w2) and np.isfinite(r.robust.hinf_z1w1)
    A, _, B_w2, C_z2 = _rebuilt_loop(r)
    eig = np.linalg.eigvals(A)
    assert np.sum(np.abs(eig) < 1e-8 * np.abs(eig).max()) == 1  # the drift of the desired x, nothing else
    Ar, Br, Cr = _drift_removed(r, A, B_w2, C_z2)
    assert np.linalg.eigvals(Ar).real.max() < 0
    T = control.ss(Ar, Br, Cr, np.zeros((2, 2)))
    assert passivity(T).passive and control.ispassive(T)
    # Free drive on x: the tool's x twist per unit x force is the mass-damper's 1 / (m s + b) at low frequency.
    for wi in (0.3, 1.0):
        H = Cr @ np.linalg.solve(1j * wi * np.eye(Ar.shape[0]) - Ar, Br)
        desired_x = 1.0 / (1.5 * 1j * wi + 15.0)
        assert abs(H[0, 0] - desired_x) < 0.05 * abs(desired_x)


def test_absolute_effort_with_free_drive_is_refused_with_the_reason():
    from admittance.exceptions import AssumptionError
    from admittance.robots import linearize, load_robot

    lin = linearize(load_robot(robot="planar_arm"), POSE, frame="tool")
    p = cartesian_problem(lin.inertia, lin.damping, lin.stiffness, lin.jacobian, ["x", "z"], 1.5, 15.0, [0.0, 100.0],
                          effort_reference="absolute")
    with pytest.raises(AssumptionError, match="infinite for every feed-forward"):
        design(p, gamma="optimal")


PANDA = Path(__file__).resolve().parents[1] / "examples" / "panda_cartesian.toml"




@pytest.mark.slow
@pytest.mark.skipif(not has_panda(), reason="example-robot-data (the Panda's URDF) is not installed")
def test_panda_example_loop_is_stable_and_the_cartesian_admittance_passive():
    # The shipped example: 7 joints, 3 translational axes (4 null-space directions), free drive on x, y.
    from admittance.config import load_config

    cfg = load_config(PANDA)
    r = design(cfg.problem, gamma=cfg.problem.gamma, gamma_margin=cfg.gamma_margin)
    assert r.problem.plant.n == 14 and r.problem.plant.q2 == 3
    assert r.problem.metadata["cartesian"]["null_basis"].shape == (7, 4)
    A, B_w1, B_w2, C_z2 = _rebuilt_loop(r)
    eig = np.linalg.eigvals(A)
    assert np.sum(np.abs(eig) < 1e-8 * np.abs(eig).max()) == 2  # the desired model's x, y drift only
    Ar, Br, Cr = _drift_removed(r, A, B_w2, C_z2)
    assert np.linalg.eigvals(Ar).real.max() < 0  # plant (unstable under gravity at this pose), null space, observer, Q
    T = control.ss(Ar, Br, Cr, np.zeros((3, 3)))
    assert passivity(T).passive
    assert hinf_norm(T - control.ss(*r.admittance))[0] <= 1e-7 * hinf_norm(T)[0]
    assert np.isfinite(r.feedforward.hinf_z1w2) and r.feedforward.gap < 1e-5
    assert r.robust.hinf_z1w1 < r.robust.gamma
