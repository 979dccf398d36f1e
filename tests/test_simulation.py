"""Time-domain simulation of Section IV, the integrator's accuracy and the sampled-data passivity."""

import dataclasses

import numpy as np
import pytest
import scipy.signal
from scipy.integrate import solve_ivp

from admittance import InvalidInputError
from admittance._lti import SS
from admittance.baselines import force_feedforward_controller, pd_position_controller
from admittance.examples import paper
from admittance.sampled import lowest_passive_rate, sampled_admittance, sampled_passivity
from admittance.simulation import METRIC_KEYS, Scenario, discretize, simulate
from admittance.synthesis import design


@pytest.fixture(scope="module")
def paper_design():
    return design(paper())


@pytest.fixture(scope="module")
def paper_run(paper_design):
    p = paper()
    controllers = {
        "complementary": paper_design.sampled_controller(1000.0),
        "nominal": paper_design.sampled_controller(1000.0, with_q=False),
        "pd_position": pd_position_controller(p),
        "force_feedforward": force_feedforward_controller(p),
    }
    return controllers, simulate(p, controllers, Scenario())


@pytest.mark.slow
def test_paper_claims_hold(paper_run):
    # Section IV, Fig. 6: before the onset Q does not change the response (Theorem 2 (i));
    # after it, Q restores the tracking the disturbance destroys.
    _, r = paper_run
    c, n = r.metrics["complementary"], r.metrics["nominal"]
    for key in ("rms_position_before", "rms_velocity_before"):
        assert abs(c[key] - n[key]) <= 0.01 * n[key], (key, c[key], n[key])
    assert c["rms_position_after"] < 0.5 * n["rms_position_after"]
    assert c["rms_velocity_after"] < 0.6 * n["rms_velocity_after"]
    assert set(r.metrics) == {"complementary", "nominal", "pd_position", "force_feedforward"}
    assert all(set(m) == set(METRIC_KEYS) for m in r.metrics.values())
    # The force feed-forward of Fig. 1(b) improves on the plain PD of Fig. 1(a) before the onset.
    assert r.metrics["force_feedforward"]["rms_position_before"] < r.metrics["pd_position"]["rms_position_before"]


def test_tracking_error_close_to_continuous_time(paper_run, paper_design):
    # Before the onset the sampled complementary loop must track about as well as the continuous
    # design promises: the steady-state RMS of theta - theta_d from T_z1w2 (15) at w = pi rad/s.
    _, r = paper_run
    # Source of the reference: the steady-state sinusoid through (15); the sampled run's RMS also
    # contains the start-up transient, hence the +-30 % window.
    from admittance.closedloop import nominal_maps

    T1, _ = nominal_maps(paper(), paper_design.nominal.F, paper_design.feedforward.Fd, paper_design.feedforward.Fw2)
    amp = abs(T1(1j * np.pi)[0, 0]) / 1000 * 4.0
    rms_continuous = amp / np.sqrt(2)
    assert 0.7 * rms_continuous < r.metrics["complementary"]["rms_position_before"] < 1.3 * rms_continuous


@pytest.mark.slow
def test_halving_the_integration_step_changes_metrics_below_0_1_percent(paper_run):
    controllers, r1 = paper_run
    r2 = simulate(paper(), controllers, dataclasses.replace(Scenario(), substeps=2))
    for name in r1.metrics:
        for key in METRIC_KEYS:
            a, b = r1.metrics[name][key], r2.metrics[name][key]
            assert abs(a - b) <= 1e-5 * abs(b), (name, key, a, b)  # README: "less than 1e-5"


@pytest.mark.slow
def test_integrator_against_solve_ivp_open_loop():
    # Independent reference: scipy's adaptive solver at tight tolerance on the nonlinear robot with u = 0,
    # including the sin(theta) term, the step and the pulse train (edges on the sample grid).
    p = paper()
    sc = Scenario(duration=4.0, onset=1.0, rate=1000.0, step=-6.0, pulse_amplitude=9.0, gravity=20.0)
    zero = SS(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), np.zeros((1, 2)))
    r = simulate(p, {"open": zero}, sc)
    m, b, k = 1.2, 7.232, 10.0

    def rhs(t, x):
        d = (sc.gravity * np.sin(x[0]) + sc.held_disturbance(t)) if t >= sc.onset else 0.0
        return [x[1], (sc.force(t) + d - b * x[1] - k * x[0]) / m]

    edges = np.unique(np.concatenate([[0.0], sc.onset + 0.3 * np.arange(10), [sc.duration]]))
    pieces = []
    x0 = np.zeros(2)
    for t0, t1 in zip(edges[:-1], edges[1:]):  # integrate piecewise between the pulse edges
        ts = r.time[(r.time >= t0) & (r.time < t1)]
        sol = solve_ivp(rhs, (t0, t1), x0, t_eval=np.append(ts, t1), rtol=1e-11, atol=1e-13, method="DOP853")
        pieces.append(sol.y[:, :-1].T)
        x0 = sol.y[:, -1]
    ref = np.vstack(pieces)
    np.testing.assert_allclose(r.q["open"][:, 0], ref[:, 0], rtol=0, atol=1e-6 * np.abs(ref[:, 0]).max())
    np.testing.assert_allclose(r.dq["open"][:, 0], ref[:, 1], rtol=0, atol=1e-6 * np.abs(ref[:, 1]).max())


def test_discretize_matches_scipy_bilinear_and_zoh():
    rng = np.random.default_rng(3)
    K = SS(rng.standard_normal((4, 4)) - 3 * np.eye(4), rng.standard_normal((4, 2)),
           rng.standard_normal((1, 4)), rng.standard_normal((1, 2)))
    for ours, theirs in (("tustin", "bilinear"), ("zoh", "zoh")):
        Kd = discretize(K, 0.01, ours)
        ref = scipy.signal.cont2discrete(tuple(K), 0.01, method=theirs)
        for M, R in zip(Kd, ref[:4]):
            np.testing.assert_allclose(M, R, rtol=1e-12, atol=1e-13)


def test_sampled_admittance_passive_and_matches_grid(paper_design):
    p = paper()
    v = sampled_passivity(p, paper_design.sampled_controller(1000.0), 1000.0)
    assert v.stable and v.passive
    # The exact margin is a lower bound of any unit-circle grid of the Hermitian part (up to rounding).
    Phi, G, H, J = sampled_admittance(p, paper_design.sampled_controller(1000.0), 1000.0)
    grid = []
    for th in np.linspace(1e-4, np.pi, 3000):
        z = np.exp(1j * th)
        Gz = H @ np.linalg.solve(z * np.eye(Phi.shape[0]) - Phi, G) + J
        grid.append(np.linalg.eigvalsh(Gz + Gz.conj().T).min())
    assert v.margin <= min(grid) + 1e-12
    assert min(grid) >= -1e-9


def test_q_barely_touches_the_sampled_admittance(paper_design):
    # The observer-consistent controller interpolates the force linearly while this analysis holds it
    # (zero-order hold), so f is not exactly zero: Q's effect on the sampled admittance is O(T).
    p = paper()

    def effect(rate):
        A = sampled_admittance(p, paper_design.sampled_controller(rate), rate)
        B = sampled_admittance(p, paper_design.sampled_controller(rate, with_q=False), rate)
        diff, size = 0.0, 0.0
        for w in np.logspace(-1, 2.5, 40):  # physical frequencies [rad/s]
            z = np.exp(1j * w / rate)
            ga = A.C @ np.linalg.solve(z * np.eye(A.A.shape[0]) - A.A, A.B) + A.D
            gb = B.C @ np.linalg.solve(z * np.eye(B.A.shape[0]) - B.A, B.B) + B.D
            diff, size = max(diff, float(np.abs(ga - gb).max())), max(size, float(np.abs(gb).max()))
        return diff / size

    e500, e1000 = effect(500.0), effect(1000.0)
    assert e1000 < 1e-3
    assert e500 / e1000 > 1.7  # first order in the sampling period: vanishes as the rate grows


def test_lowest_passive_rate_accepts_a_continuous_controller(paper_design):
    # A continuous-time controller is discretized (Tustin) at every rate tried.
    r = lowest_passive_rate(paper(), paper_design.controller, start=1000.0, rtol=0.05)
    assert 1.0 < r < 1000.0


def test_lowest_passive_rate_is_a_threshold(paper_design):
    p = paper()
    r = lowest_passive_rate(p, paper_design.sampled_controller, start=1000.0, rtol=0.01)
    assert 1.0 < r < 1000.0
    assert sampled_passivity(p, paper_design.sampled_controller(r), r).passive
    below = r / 1.05
    assert not sampled_passivity(p, paper_design.sampled_controller(below), below).passive


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(duration=0.0), "duration must be a positive"),
        (dict(rate=-1.0), "rate must be a positive"),
        (dict(noise=-0.1), "noise must be >= 0"),
        (dict(pulse_width=1.5), "pulse_width"),
        (dict(substeps=0), "substeps"),
    ],
)
def test_scenario_validation(kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        Scenario(**kwargs)


def test_state_space_problem_is_refused_with_reason(paper_design):
    from admittance.builders import state_space_problem

    P = paper()
    q = state_space_problem(**P.plant.matrices(), Ad=P.desired.Ad, Bd=P.desired.Bd)
    with pytest.raises(InvalidInputError, match="mechanical model"):
        simulate(q, {"nominal": paper_design.controller})


def test_pd_gains_of_the_wrong_shape_are_rejected():
    from admittance import InvalidInputError
    from admittance.baselines import pd_position_controller
    from admittance.examples import chain

    with pytest.raises(InvalidInputError, match="Kp"):
        pd_position_controller(chain(2), Kp=np.eye(3), Kd=np.eye(2))
    with pytest.raises(InvalidInputError, match="Kd"):
        pd_position_controller(chain(2), Kp=np.eye(2), Kd=[[1.0, float("nan")], [0.0, 1.0]])
    K = pd_position_controller(chain(2), Kp=np.eye(2), Kd=np.eye(2))
    assert K.D.shape == (2, 4)
