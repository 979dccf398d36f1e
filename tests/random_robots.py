"""The random robots of ``tests/test_properties.py`` (``random_robot``), importable on their own.

``k`` joints with random symmetric positive definite inertia, positive definite damping and symmetric
(possibly indefinite: unstable) stiffness, a random passive desired model, random full-rank weights and
sensor noise, all seen through a random state similarity, so that every matrix is dense. The same
generator (same draws for the same seed) as ``test_properties.random_robot``; the feed-forward
regression tests and ``benchmarks/bench_coupled.py`` use it without collecting the property tests.
"""

import numpy as np

from admittance.problem import joints_problem, state_space_problem

__all__ = ["random_robot"]


def _spd(rng, k, scale):
    R = rng.standard_normal((k, k))
    return scale * (R @ R.T / k + 0.5 * np.eye(k))


def random_robot(seed, k, unstable):
    """A random ``k``-joint robot in random coordinates (module docstring); deterministic in ``seed``."""
    rng = np.random.default_rng(seed)
    M = _spd(rng, k, rng.uniform(0.5, 2.0))
    Bm = _spd(rng, k, rng.uniform(1.0, 8.0))
    S = rng.standard_normal((k, k))
    K = (S + S.T) + (rng.uniform(-12.0, -3.0) if unstable else rng.uniform(3.0, 15.0)) * np.eye(k)
    base = joints_problem(M, Bm, K, _spd(rng, k, 0.3), _spd(rng, k, 1.5), _spd(rng, k, 2.0),
                          noise=rng.uniform(0.005, 0.05, k))
    P, Dm = base.plant, base.desired
    n = 2 * k
    T = rng.standard_normal((n, n)) + 2 * np.eye(n)
    Ti = np.linalg.inv(T)
    W = rng.standard_normal((n, n)) + 3 * np.eye(n)  # random full-rank tracking weight
    C1 = np.vstack([W @ np.diag(np.r_[np.full(k, 100.0), np.full(k, 5.0)]), np.zeros((k, n))])
    D13 = np.vstack([np.zeros((n, k)), np.diag(rng.uniform(0.5, 2.0, k))])
    return state_space_problem(
        A=T @ P.A @ Ti, B1=T @ P.B1, B2=T @ P.B2, B3=T @ P.B3, C1=C1 @ Ti, D13=D13, C3=P.C3 @ Ti, D31=P.D31,
        Cd=P.Cd @ Ti, Ad=T @ Dm.Ad @ Ti, Bd=T @ Dm.Bd, gamma="optimal",
    )
