"""The run-time guard in the loop (issue 24 item 4): the numbers of the README's "guard on the robot" section.

Run from the repository root (about 40 s; ``--panda`` adds the Panda, about 2 min more)::

    PYTHONPATH=src python scripts/guarded_robot.py [--panda]

1. The paper joint at 1 kHz, the exported C step through ctypes in the linear sampled loop
   (exact zero-order hold), against a 1e4 N·m/rad contact tapped by 10 N·m for 50 ms, and
   with a rigid limb of inertia ``m_h`` (the force sample sees the limb's reaction to
   ``u[k-1]``); free motion (Section IV's push and disturbance): the guard's cost.
2. The planar arm (and with ``--panda`` the Cartesian Panda) on the nonlinear robot
   (:func:`admittance.robots.guarded.simulate_guarded`): a contact above the linear loop's
   stability limit, with 5 % period jitter and 1 % lost samples, and free motion.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import scipy.linalg as sla

from admittance._lti import SS
from admittance.config import load_config
from admittance.envelope.box import Deployment
from admittance.envelope.loop import spectral_radius
from admittance.envelope.zwidth import stability_limit
from admittance.export import deploy, runtime_for
from admittance.robots.guarded import GuardedScenario, PortEnvironment, guarded_controllers, simulate_guarded
from admittance.synthesis import design

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
T = 1e-3


def _zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * h, B * h
    E = sla.expm(M)
    return E[:n, :n], E[:n, n:]


def _paper_loop(rt, P, steps: int, stiffness: float = 0.0, limb: float = 0.0, tap: float = 10.0):
    """Joint angle history, the tap's work and the lowest port energy; contact ``stiffness`` or rigid limb ``limb``."""
    a, b2, b3, b1 = P.A[1], P.B2[1, 0], P.B3[1, 0], P.B1[1, 0]
    c = 1.0 / (1.0 + limb * b2)  # w2 = -limb q'' solved with q'' = a x + b2 w2 + b3 u + b1 d
    Ac = P.A - np.outer(P.B2[:, 0], limb * c * a) - stiffness * np.outer(P.B2[:, 0], [1.0, 0.0])
    Bu = P.B3[:, 0] - P.B2[:, 0] * limb * c * b3
    Bd = P.B1[:, 0] - P.B2[:, 0] * limb * c * b1
    Phi, Gam = _zoh(Ac, np.column_stack([Bu, Bd]), T)
    x, u, d_prev, work, q, e_min = np.zeros(2), np.zeros(1), 0.0, 0.0, [], 0.0
    for k in range(steps):
        w2 = -stiffness * x[0] - limb * c * (a @ x + b3 * u[0] + b1 * d_prev)
        u = rt.step(x[:1], [w2])
        e_min = min(e_min, rt.energy)
        d = tap if k < 50 else 0.0
        x_next = Phi @ x + Gam @ np.array([u[0], d])
        work += d * (x_next[0] - x[0])
        x, d_prev = x_next, d
        q.append(x[0])
        if not abs(x[0]) < 1e3:
            break
    return np.abs(np.array(q)), work, e_min


def paper_joint() -> None:
    cfg = load_config(EXAMPLES / "paper.toml")
    d = design(cfg.problem, gamma=cfg.problem.gamma, gamma_margin=cfg.gamma_margin)
    dep = deploy(d, 1000.0, measure_float=False)
    P = d.problem.plant
    K = SS(dep.A, dep.B, dep.C, dep.D)
    dep_at = Deployment(1000.0)
    print(f"paper joint at 1 kHz: linear loop stable below {stability_limit(cfg.problem, K, dep_at, 'stiffness', 1e5):.4g} "
          f"N·m/rad and {stability_limit(cfg.problem, K, dep_at, 'mass', 10.0):.4g} kg·m²")
    for env, value in (("stiffness", 1e4), ("limb", 0.3), ("limb", 0.45), ("limb", 1.0)):
        kw = {"stiffness": value} if env == "stiffness" else {"limb": value}
        rho = spectral_radius(cfg.problem, K, dep_at, **({"stiffness": value} if env == "stiffness" else {"mass": value}))
        for guard in (True, False):
            rt, backend = runtime_for(dep, guard=guard)
            q, work, e_min = _paper_loop(rt, P, 4000, **kw)
            end = "diverged at step %d" % len(q) if len(q) < 4000 else f"last 0.5 s max |q| {q[-500:].max():.3g} rad"
            print(f"  {env} {value:g} (rho {rho:.5f}) guard={guard} [{backend[:6]}]: first 0.1 s max |q| "
                  f"{q[:100].max():.3g} rad, {end}, E_min {e_min:.3g} J (tap work {work:.3g} J)")
    P, Dm = d.problem.plant, d.problem.desired
    Phi, Gam = _zoh(P.A, np.hstack([P.B3, P.B2, P.B1[:, :1]]), T)
    PhiD, GamD = _zoh(Dm.Ad, Dm.Bd, T)
    rms = {}
    for guard in (True, False):
        rt, _ = runtime_for(dep, guard=guard)
        x, xd, err = np.zeros(2), np.zeros(2), []
        for k in range(6000):
            t = k * T
            tau = 4.0 * math.sin(math.pi * t)
            dist = 20 * math.sin(x[0]) - 60.0 + (90.0 if (t % 0.6) < 0.3 else 0.0) if t >= 3.0 else 0.0
            u = rt.step(x[:1], [tau])
            x = Phi @ x + Gam @ np.array([u[0], tau, dist])
            xd = PhiD @ xd + GamD @ np.array([tau])
            err.append(x[1] - (Dm.Cd @ xd)[0])
        rms[guard] = float(np.sqrt(np.mean(np.square(err))))
    print(f"  free motion (Section IV, 6 s): RMS velocity error {rms[False]:.6g} rad/s without the guard, "
          f"{rms[True]:.6g} with it (cost {abs(rms[True] - rms[False]) / rms[False]:.2%})")


def _crossing(problem, K: SS, stable: float, unstable: float) -> float:
    """The contact stiffness between ``stable`` and ``unstable`` at which the sampled loop's spectral radius is 1."""
    rho = lambda k: spectral_radius(problem, K, Deployment(1000.0), stiffness=k)  # noqa: E731
    if not (rho(stable) < 1.0 <= rho(unstable)):
        return float("nan")
    while unstable - stable > 1e-4 * unstable:
        mid = (stable + unstable) / 2
        stable, unstable = (mid, unstable) if rho(mid) < 1.0 else (stable, mid)
    return stable


def robot(name: str, contact: float, far: float, limb: float) -> None:
    cfg = load_config(EXAMPLES / f"{name}.toml")
    d = design(cfg.problem, gamma=cfg.problem.gamma, gamma_margin=cfg.gamma_margin)
    dep = deploy(d, 1000.0, measure_float=False)
    K = SS(dep.A, dep.B, dep.C, dep.D)
    dep_at = Deployment(1000.0)
    limit = _crossing(cfg.problem, K, contact / 8, contact)  # the Panda's free loop has a mode at 1 (rho(0) = 1)
    rho = spectral_radius(cfg.problem, K, dep_at, stiffness=contact)
    rho0 = spectral_radius(cfg.problem, K, dep_at)
    print(f"{name} at 1 kHz: free loop rho {rho0:.6f}; with a contact stable from {contact / 8:g} to {limit:.4g} N/m; "
          f"{contact:g} N/m: rho {rho:.5f}")
    ctrls, backend = guarded_controllers(dep)
    amp = cfg.scenario.force_amplitude
    for label, sc in (
            (f"contact {contact:g} N/m, 5 N tap, jitter 5 %, 1 % lost",
             GuardedScenario(duration=1.5, environment=PortEnvironment(stiffness=contact), tap=5.0, jitter=0.05,
                             lost=0.01, seed=1)),
            (f"contact {far:g} N/m (rho {spectral_radius(cfg.problem, K, dep_at, stiffness=far):.4f}), 5 N tap",
             GuardedScenario(duration=1.5, environment=PortEnvironment(stiffness=far), tap=5.0)),
            (f"a hand of {limb:g} kg (rho {spectral_radius(cfg.problem, K, dep_at, mass=limb):.4f}), 2 N tap",
             GuardedScenario(duration=1.0, environment=PortEnvironment(mass=limb), tap=2.0)),
            (f"free motion, {amp:g} N push, jitter 5 %", GuardedScenario(duration=2.0, force_amplitude=amp,
                                                                          jitter=0.05)),
            (f"free motion, {amp:g} N push, jitter 5 %, 1 % lost",
             GuardedScenario(duration=2.0, force_amplitude=amp, jitter=0.05, lost=0.01, seed=1))):
        runs = simulate_guarded(cfg.problem, ctrls, sc, backend=backend)
        print(f"  {label} [{backend[:6]}]:")
        for n, r in runs.items():
            m = r.metrics
            div = f"diverged at {m['diverged_at']:.3g} s" if m["diverged"] else "bounded"
            print(f"    {n:9s} RMS e {m['rms_position_error']:.5g} m, e' {m['rms_velocity_error']:.5g} m/s, max |p| "
                  f"{m['max_port_excursion']:.3g} m, final |p| {m['final_port_excursion']:.3g} m, {div}; passivity "
                  f"calls {m['passivity_calls']}, held {m['held_calls']}, lost {m['lost_calls']}")
        g, u = runs["guarded"].metrics, runs["unguarded"].metrics
        if not u["diverged"]:
            print("    the guard changes " + ", ".join(
                f"{k} by {(g[k] - u[k]) / u[k]:+.2%}" for k in ("rms_position_error", "rms_velocity_error")))


if __name__ == "__main__":
    paper_joint()
    robot("planar_arm", 8e4, 1e5, 0.03)
    if "--panda" in sys.argv[1:]:
        robot("panda_cartesian", 2.5e5, 3e5, 0.5)
