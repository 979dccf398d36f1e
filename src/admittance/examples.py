"""Shipped example problems.

:func:`paper` is the Section IV example of the paper: one robot joint for
human arm strength augmentation with ``m = 1.2``, ``b = 7.232``, ``k = 10.0``,
desired model ``0.2 (m, b, k)``, ``z1 = [1000 θ, 10 θ', u]``, ``z2 = θ'``,
``D31 = [0 0.01]`` and ``gamma = 11``.

:func:`chain` is the scalable family of the benchmarks: a serial chain of
joints, each the paper's, coupled to its neighbours; ``chain(1)`` is ``paper()``.
"""

from __future__ import annotations

import numpy as np

from .builders import joint_problem, joints_problem
from .exceptions import InvalidInputError
from .problem import AdmittanceProblem
from .resources import check_fits

__all__ = ["paper", "chain", "by_name", "PAPER_JOINT"]

#: Physical parameters of the Section IV example (SI units: N·m·s²/rad, N·m·s/rad, N·m/rad).
PAPER_JOINT = {"inertia": 1.2, "damping": 7.232, "stiffness": 10.0}


def paper() -> AdmittanceProblem:
    """The paper's Section IV problem.

    Examples
    --------
    >>> p = paper()
    >>> p.plant.D31.tolist(), p.gamma
    ([[0.0, 0.01]], 11.0)
    """
    m, b, k = PAPER_JOINT["inertia"], PAPER_JOINT["damping"], PAPER_JOINT["stiffness"]
    return joint_problem(
        inertia=m,
        damping=b,
        stiffness=k,
        desired_inertia=0.2 * m,
        desired_damping=0.2 * b,
        desired_stiffness=0.2 * k,
        noise=0.01,
        position_weight=1000.0,
        velocity_weight=10.0,
        effort_weight=1.0,
        gamma=11.0,
        description="Section IV: admittance control for human arm strength augmentation",
    )


def chain(joints: int, *, gamma: float | str = "optimal") -> AdmittanceProblem:
    """A serial chain of ``joints`` robot joints, ``2 * joints`` plant states.

    ``M q'' + B q' + K q = u + d + tau`` with ``M = m I``, ``B = b I + Lp``,
    ``K = k I + Lp``, where ``(m, b, k)`` are the paper's joint parameters and
    ``Lp`` is the Laplacian of the path graph on ``joints`` nodes (unit
    coupling between neighbours). One actuator, one interaction torque, one
    disturbance and one angle sensor (noise 0.01) per joint; weights
    (1000, 10, 1) per joint; desired model ``0.2 (M, B, K)``.

    Parameters
    ----------
    joints : int
        Number of joints.
    gamma : float or str
        The H-infinity bound of the problem, or ``"optimal"``.

    Examples
    --------
    >>> p = chain(3)
    >>> p.plant.n, p.plant.m, p.plant.q1
    (6, 3, 6)
    >>> bool(np.allclose(chain(1).plant.A, paper().plant.A))
    True
    """
    if isinstance(joints, bool) or not isinstance(joints, (int, np.integer)) or joints < 1:
        raise InvalidInputError(f"joints must be a positive integer; found {joints!r}")
    n = int(joints)
    check_fits(2 * n, f"chain:{n}")  # before the k x k matrices are allocated
    Lp = np.zeros((n, n))
    for i in range(n - 1):
        Lp[i, i] += 1.0
        Lp[i + 1, i + 1] += 1.0
        Lp[i, i + 1] = Lp[i + 1, i] = -1.0
    m, b, k = PAPER_JOINT["inertia"], PAPER_JOINT["damping"], PAPER_JOINT["stiffness"]
    M, B, K = m * np.eye(n), b * np.eye(n) + Lp, k * np.eye(n) + Lp
    return joints_problem(
        M, B, K, 0.2 * M, 0.2 * B, 0.2 * K, noise=0.01, position_weight=1000.0, velocity_weight=10.0,
        effort_weight=1.0, gamma=gamma, description=f"chain of {n} joints (benchmark family)",
    )


def by_name(spec: str) -> AdmittanceProblem:
    """An example by name: ``"paper"`` or ``"chain:N"``.

    Parameters
    ----------
    spec : str
        ``"paper"`` or ``"chain:N"`` (``N`` joints).

    Examples
    --------
    >>> by_name("chain:2").plant.n
    4
    """
    if spec == "paper":
        return paper()
    if spec.startswith("chain:"):
        try:
            count = int(spec.split(":", 1)[1])
        except ValueError:
            raise InvalidInputError(f"chain:N needs an integer N; found {spec!r}") from None
        return chain(count)
    raise InvalidInputError(f'unknown example {spec!r}; the examples are "paper" and "chain:N"')
