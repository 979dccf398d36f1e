"""Simulation of the paper scenario: four sampled controllers against the nonlinear robot.

Peers, on the same scenario in the same run:
* ``solve_ivp`` (scipy, RK45, rtol 1e-6) on each *continuous-time* closed loop;
* python-control's ``input_output_response`` on the same continuous-time loops
  (the robot as a ``NonlinearIOSystem`` interconnected with the linear controller).

Target: our four controllers together in under 0.5 s (20 s at 1 kHz).
Accuracy: the complementary controller's RMS position error after the onset, relative to the
continuous-time solve_ivp value (what sampling at 1 kHz costs).
"""

from __future__ import annotations

import numpy as np
from _harness import median_time, row


def _setup():
    from admittance.baselines import force_feedforward_controller, pd_position_controller
    from admittance.examples import paper
    from admittance.synthesis import design

    p = paper()
    d = design(p)
    continuous = {
        "complementary": d.controller,
        "nominal": d.nominal_controller,
        "pd_position": pd_position_controller(p),
        "force_feedforward": force_feedforward_controller(p),
    }
    sampled = {**continuous, "complementary": d.sampled_controller(1000.0),
               "nominal": d.sampled_controller(1000.0, with_q=False)}
    return p, continuous, sampled


def _rhs_factory(p, K, sc):
    m, b, k = 1.2, 7.232, 10.0
    Ak, Bk, Ck, Dk = K
    nk = Ak.shape[0]

    def rhs(t, z):
        th, om, xk = z[0], z[1], z[2:]
        tau = sc.force(t)
        v = np.array([th, tau])
        u = Ck @ xk + Dk @ v
        d = (sc.gravity * np.sin(th) + sc.held_disturbance(t)) if t >= sc.onset else 0.0
        return np.concatenate([[om, (u[0] + d + tau - b * om - k * th) / m], Ak @ xk + Bk @ v])

    return rhs, nk


def _solve_ivp_all(p, continuous, sc):
    from scipy.integrate import solve_ivp

    t_eval = np.arange(int(sc.duration * sc.rate)) / sc.rate
    out = {}
    for name, K in continuous.items():
        rhs, nk = _rhs_factory(p, K, sc)
        sol = solve_ivp(rhs, (0, sc.duration), np.zeros(2 + nk), t_eval=t_eval, rtol=1e-6, atol=1e-9,
                        max_step=0.3 * sc.pulse_period / 2)
        out[name] = sol.y
    return t_eval, out


def _iosys_all(p, continuous, sc):
    import control

    m, b, k = 1.2, 7.232, 10.0
    t = np.arange(int(sc.duration * sc.rate)) / sc.rate

    def robot_update(t_, x, u, params):
        d = (sc.gravity * np.sin(x[0]) + sc.held_disturbance(t_)) if t_ >= sc.onset else 0.0
        return [x[1], (u[0] + d + u[1] - b * x[1] - k * x[0]) / m]

    robot = control.nlsys(robot_update, lambda t_, x, u, params: x[0:1], states=2, inputs=["u", "tau"],
                          outputs=["y"], name="robot")
    out = {}
    for name, K in continuous.items():
        ctrl = control.ss(*K, inputs=["y", "tau"], outputs=["u"], name="ctrl")
        loop = control.interconnect([robot, ctrl], inplist=["tau"], outlist=["y"],
                                    connections=[["robot.u", "ctrl.u"], ["ctrl.y", "robot.y"]],
                                    inputs=["tau"], outputs=["y"])
        out[name] = control.input_output_response(loop, t, sc.force(t))
    return out


def rows(quick: bool) -> list[dict]:
    from admittance.simulation import Scenario, simulate

    p, continuous, sampled = _setup()
    sc = Scenario(duration=2.0, onset=1.0) if quick else Scenario()
    repeat = 1 if quick else 5
    ours = median_time(lambda: simulate(p, sampled, sc), repeat=repeat, warmup=0 if quick else 1)
    t_ivp = median_time(lambda: _solve_ivp_all(p, continuous, sc), repeat=1, warmup=0)
    t_io = median_time(lambda: _iosys_all(p, continuous, sc), repeat=1, warmup=0)
    res = simulate(p, sampled, sc)
    t_eval, ivp = _solve_ivp_all(p, continuous, sc)
    after = t_eval >= sc.onset
    th_d = res.q_desired[:, 0]
    ref = float(np.sqrt(np.mean((ivp["complementary"][0] - th_d)[after] ** 2)))
    rel = abs(res.metrics["complementary"]["rms_position_after"] - ref) / ref
    return [row("simulate paper scenario (4 ctrl)", f"{sc.duration:g} s @ {sc.rate:g} Hz", ours,
                {"solve_ivp": t_ivp, "control.input_output_response": t_io},
                accuracy={"rms_after vs continuous": rel}, target="< 0.5 s",
                met=None if quick else ours < 0.5)]
