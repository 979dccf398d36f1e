"""The complete design, step by step, and its machine-readable report.

:func:`design` runs the method in the paper's order: assumption checks,
nominal H2 gains (13), then (as later steps land) feed-forward (14),
robustification (Theorem 1) and the Theorem 2 checks. Each step verifies its
own result on the closed loop before returning it, so a :class:`Design`
object only exists for a design whose guarantees were measured.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .assumptions import AssumptionCheck, check_assumptions
from .nominal import NominalDesign, h2_design
from .problem import AdmittanceProblem

__all__ = ["Design", "design"]


def _mat(M: Any) -> list[list[float]]:
    """Row-major nested lists of floats, for JSON."""
    return np.asarray(M, dtype=float).tolist()


@dataclass(frozen=True)
class Design:
    """Result of :func:`design`.

    Attributes
    ----------
    problem
        The problem solved.
    checks
        Outcomes of the assumption checks (all hold, or :func:`design` raised).
    nominal
        The nominal H2 design (13).
    """

    problem: AdmittanceProblem
    checks: list[AssumptionCheck]
    nominal: NominalDesign

    def to_dict(self) -> dict[str, Any]:
        """The JSON report: matrices as nested lists, row-major."""
        P, Dm, N = self.problem.plant, self.problem.desired, self.nominal
        return {
            "plant": {k: _mat(v) for k, v in P.matrices().items()},
            "desired": {k: _mat(v) for k, v in Dm.matrices().items()},
            "nominal": {
                "F": _mat(N.F),
                "L": _mat(N.L),
                "h2_z1w1": N.h2_z1w1,
                "closed_loop_poles": [[float(p.real), float(p.imag)] for p in N.closed_loop_poles],
            },
            "checks": {
                "assumptions": {c.name: {"ok": c.ok, "detail": c.detail, "margin": c.margin} for c in self.checks},
                "riccati_residuals": {
                    N.control.equation: N.control.residual,
                    N.filter.equation: N.filter.residual,
                },
            },
        }


def design(problem: AdmittanceProblem) -> Design:
    """Design the admittance controller for ``problem``.

    Parameters
    ----------
    problem
        The design problem.

    Returns
    -------
    Design

    Raises
    ------
    AssumptionError
        If an assumption fails (named in the message).
    RiccatiError, VerificationError
        If a numerical step fails its checks.

    Examples
    --------
    >>> from admittance.examples import paper
    >>> d = design(paper())
    >>> round(d.nominal.h2_z1w1, 4) > 0
    True
    """
    checks = check_assumptions(problem)
    nominal = h2_design(problem)
    return Design(problem=problem, checks=checks, nominal=nominal)
