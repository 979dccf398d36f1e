"""Theorem 2, measured: the nominal and the robust performance are decoupled.

Theorem 2 of the paper states, for the complete controller (11) with the
robustification ``Q`` of Theorem 1 (18):

(i) ``T_z1w2`` and ``T_z2w2`` (admittance tracking and passivity) are
    determined by ``(F, F_d, F_w2)`` alone, whatever ``Q`` is: they equal the
    maps (15) and the maps of the same loop without ``Q``;
(ii) ``T_z1w1`` equals the closed loop (19) of the plant with the central
    H-infinity controller alone, whatever ``(F, F_d, F_w2)`` are.

Each statement is checked as the exact H-infinity norm of the difference of
two transfer matrices, built by parallel connection with a minus sign
(``[[A1, 0], [0, A2]]``, ``[B1; B2]``, ``[C1, -C2]``, ``D1 - D2``): both sides are
stable realizations, so the difference is stable and
:func:`~admittance.analysis.hinf_norm` applies (the desired-model states need
``Ad`` Hurwitz, Assumption 2). Realizations are never compared entry by entry.

In exact arithmetic every difference is zero: (i) because the residual
``f = C3 x_hat - y`` obeys ``e' = (A + L C3) e + (B1 + L D31) w1``,
``f = -C3 e - D31 w1`` with ``e = x - x_hat``, so ``w2`` never reaches ``Q``;
(ii) because ``Q`` re-creates the central controller's input ``y`` from ``f``
(see :mod:`admittance.robust`). The measured residuals are rounding errors;
the tolerance :data:`THEOREM2_RTOL` is relative to the norm of the map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike

from ._lti import SS
from .closedloop import closed_loop, nominal_maps, subsystem
from .controller import assemble_controller
from .exceptions import VerificationError
from .nominal import NominalDesign
from .problem import AdmittanceProblem
from .robust import RobustDesign, central_closed_loop, w1_loop

__all__ = ["THEOREM2_RTOL", "Theorem2Check", "Theorem2Report", "check_theorem2", "difference"]

#: Largest accepted ``||T_a - T_b||_inf / ||T_b||_inf``. The residuals are rounding
#: errors: about ``1e-11`` on the paper's example at ``γ = 11`` (gains of order
#: ``1e3``), median ``1e-14`` and worst ``5e-9`` over 300 random plants (``n <= 6``)
#: designed at ``γ = 1.01 γ_opt``, where the near-optimal central controller has
#: gains of order ``1e4``. ``1e-7`` keeps a margin above that while any structural
#: error (a wrong sign in (18)) gives relative residuals of order one.
THEOREM2_RTOL = 1e-7


def difference(Ga: SS, Gb: SS) -> SS:
    """``Ga - Gb`` by parallel connection: states ``[x_a; x_b]``.

    Examples
    --------
    >>> import numpy as np
    >>> G = SS(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[0.0]]))
    >>> D = difference(G, G)
    >>> D.A.shape, float(abs(D(1j)).max())
    ((2, 2), 0.0)
    """
    if Ga.D.shape != Gb.D.shape:
        raise ValueError(f"difference of systems of different shapes: {Ga.D.shape} and {Gb.D.shape}")
    return SS(
        sla.block_diag(Ga.A, Gb.A),
        np.vstack([Ga.B, Gb.B]),
        np.hstack([Ga.C, -Gb.C]),
        Ga.D - Gb.D,
    )


@dataclass(frozen=True)
class Theorem2Check:
    """One statement of Theorem 2, measured.

    Attributes
    ----------
    name
        Short label, e.g. ``"(ii) T_z1w1"``.
    statement
        What is compared with what.
    absolute
        ``||T_a - T_b||_inf``.
    reference_norm
        ``||T_b||_inf`` (the map the statement is about).
    relative
        ``absolute / reference_norm`` (``0`` if both are zero).
    ok
        ``relative <= rtol`` of the report.
    """

    name: str
    statement: str
    absolute: float
    reference_norm: float
    relative: float
    ok: bool


@dataclass(frozen=True)
class Theorem2Report:
    """All Theorem 2 checks for one design.

    Attributes
    ----------
    checks
        The measured statements, (i) first.
    rtol
        The tolerance each relative residual was held to.
    """

    checks: tuple[Theorem2Check, ...]
    rtol: float

    @property
    def ok(self) -> bool:
        """Whether every check passed."""
        return all(c.ok for c in self.checks)

    @property
    def worst_relative(self) -> float:
        """The largest relative residual."""
        return max(c.relative for c in self.checks)

    def __getitem__(self, name: str) -> Theorem2Check:
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(f"no check named {name!r}; the checks are {[c.name for c in self.checks]}")

    def as_dict(self) -> dict[str, dict[str, float | bool | str]]:
        """Plain data for reports, by check name."""
        return {
            c.name: {
                "statement": c.statement,
                "absolute": c.absolute,
                "reference_norm": c.reference_norm,
                "relative": c.relative,
                "ok": c.ok,
            }
            for c in self.checks
        }


def _measure(name: str, statement: str, Ga: SS, Gb: SS, rtol: float) -> Theorem2Check:
    from .analysis import hinf_norm  # local: analysis imports nothing from here

    absolute, _ = hinf_norm(difference(Ga, Gb))
    reference, _ = hinf_norm(Gb)
    if reference > 0:
        relative = absolute / reference
    else:
        relative = 0.0 if absolute == 0 else float("inf")
    return Theorem2Check(name, statement, float(absolute), float(reference), float(relative), relative <= rtol)


def check_theorem2(
    problem: AdmittanceProblem,
    nominal: NominalDesign,
    Fd: ArrayLike,
    Fw2: ArrayLike,
    robust: RobustDesign,
    *,
    rtol: float = THEOREM2_RTOL,
) -> Theorem2Report:
    """Measure Theorem 2 (i) and (ii) on the closed loops actually built.

    Parameters
    ----------
    problem
        The design problem.
    nominal
        The nominal design (13): gains ``F, L``.
    Fd, Fw2
        The feed-forward gains of (11), (14) (any values: the theorem holds for all).
    robust
        The robustification (Theorem 1): ``Q`` and the central controller.
    rtol
        Largest accepted relative residual (default :data:`THEOREM2_RTOL`).

    Returns
    -------
    Theorem2Report
        Five checks: (i) ``T_z1w2`` and ``T_z2w2`` with ``Q`` against the loop
        without ``Q`` and against (15); (ii) ``T_z1w1`` with ``Q`` against the
        central loop (19).

    Raises
    ------
    VerificationError
        If a relative residual exceeds ``rtol``; the message lists the
        residuals and the exception's ``report`` attribute holds the report.
    UnstableSystemError
        If a closed loop is not stable (``Ad`` not Hurwitz: Assumption 2).

    Examples
    --------
    >>> from admittance.examples import paper
    >>> from admittance.nominal import h2_design
    >>> from admittance.robust import robust_design
    >>> p = paper(); nom = h2_design(p)
    >>> rep = check_theorem2(p, nom, [[989.9736, 43.0125]], [[3.9982]], robust_design(p, nom, 11.0))
    >>> rep.ok, bool(rep.worst_relative < 1e-10)
    (True, True)
    """
    P = problem.plant
    q1, q3 = P.q1, P.q3
    # w2 -> (z1, z2) on the whole loop (the desired model included); w1 -> z1 on the
    # feedback states only (w1_loop drops the desired-model states, unreachable from w1).
    K_q = assemble_controller(problem, nominal.F, nominal.L, Fd, Fw2, Q=robust.Q)
    K_0 = assemble_controller(problem, nominal.F, nominal.L, Fd, Fw2)
    G_q, G_0 = closed_loop(problem, K_q), closed_loop(problem, K_0)
    z1, z2 = slice(0, q3), slice(q3, q3 + P.q2)
    w2 = slice(q1, q1 + P.q2)
    T15_z1w2, T15_z2w2 = nominal_maps(problem, nominal.F, Fd, Fw2)
    checks = (
        _measure("(i) T_z1w2, with vs without Q", "T_z1w2 under (11) with Q against (11) with Q = 0",
                 subsystem(G_q, z1, w2), subsystem(G_0, z1, w2), rtol),
        _measure("(i) T_z2w2, with vs without Q", "T_z2w2 under (11) with Q against (11) with Q = 0",
                 subsystem(G_q, z2, w2), subsystem(G_0, z2, w2), rtol),
        _measure("(i) T_z1w2 = (15)", "T_z1w2 under (11) with Q against the map (15) of (F, F_d, F_w2)",
                 subsystem(G_q, z1, w2), T15_z1w2, rtol),
        _measure("(i) T_z2w2 = (15)", "T_z2w2 under (11) with Q against the map (15) of (F, F_d, F_w2)",
                 subsystem(G_q, z2, w2), T15_z2w2, rtol),
        _measure("(ii) T_z1w1 = central", "T_z1w1 under (11) with Q against (19), the central controller alone",
                 w1_loop(problem, K_q), central_closed_loop(problem, robust.central), rtol),
    )
    report = Theorem2Report(checks=checks, rtol=float(rtol))
    if not report.ok:
        lines = "; ".join(
            f"{c.name}: relative residual {c.relative:.3e} (absolute {c.absolute:.3e}, "
            f"||map|| = {c.reference_norm:.6g})"
            for c in checks
            if not c.ok
        )
        err = VerificationError(
            f"Theorem 2 does not hold on the closed loop to relative tolerance {rtol:g}: {lines}"
        )
        err.report = report  # type: ignore[attr-defined]
        raise err
    return report
