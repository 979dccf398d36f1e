"""Shipped example problems.

:func:`paper` is the Section IV example of the paper: one robot joint for
human arm strength augmentation with ``m = 1.2``, ``b = 7.232``, ``k = 10.0``,
desired model ``0.2 (m, b, k)``, ``z1 = [1000 θ, 10 θ', u]``, ``z2 = θ'``,
``D31 = [0 0.01]`` and ``gamma = 11``.
"""

from __future__ import annotations

from .problem import AdmittanceProblem, joint_problem

__all__ = ["paper", "PAPER_JOINT"]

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
