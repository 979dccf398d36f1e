"""Random design problems for the tests, defined once and imported by the test modules.

Each generator keeps the distribution its tests were written for (the suite's
hypothesis profile is derandomized, so a generator's code fixes the examples a
test sees):

* :func:`random_nominal_problem` — Gaussian state-space data, ``q2 <= 2``, tall ``D13`` with a
  row per state and input, a random Hurwitz ``Ad`` (the H2 design (13), ``test_nominal.py``);
* :func:`random_robust_problem` — one interaction channel, ``Ad = -I`` (Theorem 1, ``test_robust.py``);
* :func:`random_theorem2_problem` — several interaction channels, random ``Ad`` (Theorem 2,
  ``test_theorem2.py``);
* :func:`random_robot` — a ``k``-joint robot in random coordinates: random symmetric positive definite
  inertia, positive definite damping, symmetric (possibly indefinite: unstable) stiffness, a random passive
  desired model, random full-rank weights and sensor noise, all through a random state similarity so that
  every matrix is dense (the whole design: ``test_properties.py``, ``test_feedforward.py``,
  ``test_decomposition.py``, ``test_ffnum.py``, ``test_verdict.py``, ``benchmarks/bench_coupled.py``).

It also holds the paths the test modules share: :data:`ROOT` (the repository), :data:`EXAMPLES` (its
example configurations) and :data:`ADMITTANCE` (the console script of the environment running the tests).

The module is not collected by pytest (no ``test_`` prefix), so importing it runs no tests.
"""

import sys
from pathlib import Path

import numpy as np
from hypothesis import strategies as st

from admittance.builders import joints_problem, state_space_problem

__all__ = ["random_nominal_problem", "random_robust_problem", "random_theorem2_problem", "random_robot", "has_panda", "ROOT",
           "EXAMPLES", "ADMITTANCE"]

#: The repository's root directory.
ROOT = Path(__file__).resolve().parents[1]
#: The shipped example configurations.
EXAMPLES = ROOT / "examples"
#: The ``admittance`` console script next to the running interpreter (the subprocess tests run it).
ADMITTANCE = str(Path(sys.executable).with_name("admittance"))


@st.composite
def random_nominal_problem(draw):
    """Random problems satisfying Assumptions 1 and 3 generically (Gaussian data, full-rank D13, D31)."""
    seed = draw(st.integers(0, 2**31 - 1))
    n = draw(st.integers(1, 6))
    m = draw(st.integers(1, 3))
    p = draw(st.integers(1, 3))
    q1 = p + draw(st.integers(0, 2))
    q2 = draw(st.integers(1, 2))
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    if draw(st.booleans()):  # stable or unstable
        A -= (max(np.linalg.eigvals(A).real) + 0.5) * np.eye(n)
    C1 = rng.standard_normal((n + m, n))
    D13 = rng.standard_normal((n + m, m))
    Ad = -np.eye(n) - 0.1 * np.abs(rng.standard_normal((n, n)))
    return state_space_problem(
        A=A, B1=rng.standard_normal((n, q1)), B2=rng.standard_normal((n, q2)), B3=rng.standard_normal((n, m)),
        C1=C1, D13=D13, C3=rng.standard_normal((p, n)), D31=rng.standard_normal((p, q1)),
        Cd=rng.standard_normal((q2, n)), Ad=Ad, Bd=rng.standard_normal((n, q2)),
    )


@st.composite
def random_robust_problem(draw):
    """Random plants meeting the assumptions generically: n <= 6, up to 3 signals per channel,
    D13 tall full-rank with C1'D13 != 0, D31 wide full-rank with B1 D31' != 0, stable or unstable A."""
    seed = draw(st.integers(0, 2**31 - 1))
    n = draw(st.integers(1, 6))
    m = draw(st.integers(1, 3))
    p = draw(st.integers(1, 3))
    q1 = draw(st.integers(p, 3))
    q3 = m + draw(st.integers(1, 2))
    stable = draw(st.booleans())
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    if stable:
        A -= (max(np.linalg.eigvals(A).real) + 0.5) * np.eye(n)
    return state_space_problem(
        A=A, B1=rng.standard_normal((n, q1)), B2=rng.standard_normal((n, 1)), B3=rng.standard_normal((n, m)),
        C1=rng.standard_normal((q3, n)), D13=rng.standard_normal((q3, m)), C3=rng.standard_normal((p, n)),
        D31=rng.standard_normal((p, q1)), Cd=rng.standard_normal((1, n)), Ad=-np.eye(n), Bd=np.ones((n, 1)),
    )


@st.composite
def random_theorem2_problem(draw):
    """Random plants (n <= 6, up to 3 signals per channel), stable or unstable, Ad Hurwitz."""
    seed = draw(st.integers(0, 2**31 - 1))
    n = draw(st.integers(1, 6))
    m = draw(st.integers(1, 3))
    p = draw(st.integers(1, 3))
    q1 = draw(st.integers(p, 3))
    q2 = draw(st.integers(1, 2))
    q3 = m + draw(st.integers(1, 2))
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    if draw(st.booleans()):
        A -= (max(np.linalg.eigvals(A).real) + 0.5) * np.eye(n)
    N = rng.standard_normal((n, n))
    return state_space_problem(
        A=A, B1=rng.standard_normal((n, q1)), B2=rng.standard_normal((n, q2)), B3=rng.standard_normal((n, m)),
        C1=rng.standard_normal((q3, n)), D13=rng.standard_normal((q3, m)), C3=rng.standard_normal((p, n)),
        D31=rng.standard_normal((p, q1)), Cd=rng.standard_normal((q2, n)),
        Ad=-np.eye(n) - 0.1 * N @ N.T, Bd=rng.standard_normal((n, q2)),
    ), seed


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


def has_panda() -> bool:
    """Whether the Panda's URDF can be found (example-robot-data installed with its meshes' package)."""
    from admittance.robots import robot_urdf

    try:
        robot_urdf("panda")
    except Exception:
        return False
    return True
