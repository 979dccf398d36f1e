"""Standing assumptions of the method, checked by name with the evidence.

* ``R1 > 0``: ``R1 = D13' D13`` positive definite (Section II-B, after (10));
* ``R3 > 0``: ``R3 = D31 D31'`` positive definite (after (6));
* Assumption 1: ``(A, B3)`` stabilizable and ``(C3, A)`` detectable;
* Assumption 2: ``Ad`` Hurwitz and the desired admittance ``w2 -> y_d`` passive; by Remark 1, a
  desired model with free axes (eigenvalues of ``Ad`` at 0, zero desired stiffness) is accepted
  when ``w2 -> y_d`` is positive real, with a row ``Remark 1 (free drive)`` saying whether
  ``||T_z1w2||`` can be finite (:mod:`admittance.freedrive`);
* Assumption 3 (i): ``[A - jωI, B3; C1, D13]`` has full column rank for all real ω;
* Assumption 3 (ii): ``[A - jωI, B1; C3, D31]`` has full row rank for all real ω.

Assumption 3 is tested through the equivalent statement the paper quotes
([22, Lemma 13.9]): with ``R1 > 0``, (i) holds iff
``((I - D13 R1^{-1} D13') C1, A - B3 R1^{-1} D13' C1)`` has no unobservable mode
on the imaginary axis, so the only frequencies where the rank can drop are
the imaginary parts of that matrix's eigenvalues; (ii) is the dual. The tests
are rank tests with tolerances relative to the data's scale; a failure names
the eigenvalue or frequency at fault.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ._lti import unstable_pole
from .exceptions import AssumptionError
from .problem import AdmittanceProblem
from .tolerances import DRIFT_RESIDUE_TOL, RESIDUE_TOL
from .tolerances import MODE_AXIS_TOL as AXIS_TOL
from .tolerances import PBH_RANK_TOL as RANK_TOL

__all__ = ["AssumptionCheck", "assumption_checks", "check_assumptions", "check_weights"]

Matrix = NDArray[np.float64]


@dataclass(frozen=True)
class AssumptionCheck:
    """Outcome of one assumption check.

    Attributes
    ----------
    name
        ``"R1 > 0"``, ``"Assumption 1"``, ...
    ok
        Whether it holds.
    detail
        The evidence: the worst margin when it holds, the eigenvalue or
        frequency at fault when it does not.
    margin
        A scale-free number, positive when the assumption holds (smallest
        relative singular value, eigenvalue, or passivity margin).
    """

    name: str
    ok: bool
    detail: str
    margin: float


def _pd_check(name: str, R: Matrix, what: str, fix: str) -> AssumptionCheck:
    eig = np.linalg.eigvalsh((R + R.T) / 2)
    scale = max(float(np.abs(eig).max()), np.finfo(float).tiny)
    rel = float(eig.min() / scale) if eig.max() > 0 else -1.0
    if eig.min() <= RANK_TOL * scale:
        return AssumptionCheck(
            name, False, f"{name} fails: {what} is singular (smallest eigenvalue {eig.min():.3g}); {fix}", rel
        )
    return AssumptionCheck(name, True, f"smallest eigenvalue {eig.min():.6g}", rel)


def _balanced(A: Matrix, B: Matrix) -> tuple[float, Matrix]:
    """The scale ``||A||`` and ``B`` rescaled to that norm: rank tests then ignore the units of ``B``."""
    a = max(float(np.linalg.norm(A, 2)), np.finfo(float).tiny)
    b = float(np.linalg.norm(B, 2))
    return a, (B * (a / b) if b > 0 else B)


def _pbh(A: Matrix, B: Matrix, unstable_only: bool) -> tuple[float, complex | None]:
    """Smallest relative singular value of ``[A - λI, B]`` over eigenvalues λ of A.

    With ``unstable_only`` only eigenvalues in the closed right half-plane are
    tested (stabilizability); returns the margin and the worst eigenvalue.
    """
    n = A.shape[0]
    scale, B = _balanced(A, B)
    worst, worst_lam = np.inf, None
    for lam in np.linalg.eigvals(A):
        if unstable_only and lam.real < -AXIS_TOL * max(abs(lam), 1e-12 * scale):
            continue
        s = np.linalg.svd(np.hstack([A - lam * np.eye(n), B]), compute_uv=False)[-1] / scale
        if s < worst:
            worst, worst_lam = float(s), complex(lam)
    return worst, worst_lam


def _axis_rank(A: Matrix, B: Matrix) -> tuple[float, float | None]:
    """Smallest relative singular value of ``[A - λI, B]`` over eigenvalues λ of A on the imaginary axis.

    Returns ``(margin, frequency)``; ``(inf, None)`` when A has no eigenvalue on the axis.
    """
    n = A.shape[0]
    scale, B = _balanced(A, B)
    worst, worst_w = np.inf, None
    for lam in np.linalg.eigvals(A):
        if abs(lam.real) > AXIS_TOL * max(abs(lam), 1e-12 * scale):
            continue
        w = abs(lam.imag)
        s = np.linalg.svd(np.hstack([A - 1j * w * np.eye(n), B]), compute_uv=False)[-1] / scale
        if s < worst:
            worst, worst_w = float(s), w
    return worst, worst_w


def assumption_checks(problem: AdmittanceProblem) -> list[AssumptionCheck]:
    """Evaluate every standing assumption and return the outcomes (none raises).

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.

    Examples
    --------
    >>> from admittance.examples import paper
    >>> [c.ok for c in assumption_checks(paper())]
    [True, True, True, True, True, True]
    """
    P = problem.plant
    checks = _weight_checks(problem)

    # Assumption 1 by the PBH test on the closed right half-plane eigenvalues.
    s_ctrl, lam_c = _pbh(P.A, P.B3, unstable_only=True)
    s_obs, lam_o = _pbh(P.A.T, P.C3.T, unstable_only=True)
    if s_ctrl <= RANK_TOL:
        checks.append(AssumptionCheck(
            "Assumption 1", False,
            f"Assumption 1 fails: (A, B3) is not stabilizable; the eigenvalue {lam_c:.6g} of A is "
            "uncontrollable from u. Add an actuator that reaches this mode", s_ctrl))
    elif s_obs <= RANK_TOL:
        checks.append(AssumptionCheck(
            "Assumption 1", False,
            f"Assumption 1 fails: (C3, A) is not detectable; the eigenvalue {lam_o:.6g} of A is "
            "unobservable from y. Add a sensor that sees this mode", s_obs))
    else:
        m = min(s_ctrl, s_obs)
        detail = "A is Hurwitz" if np.isinf(m) else f"smallest relative PBH singular value {m:.3g}"
        checks.append(AssumptionCheck("Assumption 1", True, detail, m))

    # Assumption 2: Ad Hurwitz and the desired admittance passive.
    Dm = problem.desired
    ev = np.linalg.eigvals(Dm.Ad)
    worst = ev[np.argmax(ev.real)]
    from .freedrive import free_directions  # deferred: freedrive imports the problem model

    free = free_directions(Dm.Ad)
    bad = None if free else unstable_pole(Dm.Ad, ev)
    if free:
        checks.extend(_remark1_checks(problem))
    elif bad is not None:
        checks.append(AssumptionCheck(
            "Assumption 2", False,
            f"Assumption 2 fails: Ad is not Hurwitz (eigenvalue {bad:.6g}); the desired model "
            "needs positive inertia, damping and stiffness", float(-bad.real)))
    else:
        from .analysis import passivity  # deferred: only needed here

        res = passivity((Dm.Ad, Dm.Bd, Dm.Cd, np.zeros((P.q2, P.q2))))
        if not res.passive:
            checks.append(AssumptionCheck(
                "Assumption 2", False,
                f"Assumption 2 fails: the desired admittance w2 -> y_d is not passive; the smallest "
                f"eigenvalue of Y(jw) + Y(jw)^H is {res.margin:.6g} at w = {res.frequency:.6g} rad/s",
                float(res.margin)))
        else:
            checks.append(AssumptionCheck(
                "Assumption 2", True,
                f"Ad Hurwitz (slowest eigenvalue {worst.real:.4g}{f'{worst.imag:+.4g}j' if worst.imag else ''}); desired admittance passive "
                f"(margin {res.margin:.3g} at w = {res.frequency:.4g} rad/s)", float(-worst.real)))

    # Assumption 3 via the unobservable/uncontrollable modes on the imaginary axis.
    R1, R3 = P.R1, P.R3
    if checks[0].ok:
        Ri = np.linalg.inv(R1)
        At = P.A - P.B3 @ Ri @ P.D13.T @ P.C1
        Ct = (np.eye(P.q3) - P.D13 @ Ri @ P.D13.T) @ P.C1
        s, w = _axis_rank(At.T, Ct.T)
        if s <= RANK_TOL:
            checks.append(AssumptionCheck(
                "Assumption 3 (i)", False,
                f"Assumption 3 (i) fails: [A - jwI, B3; C1, D13] loses column rank at w = {w:.6g} rad/s "
                "(an invariant zero of u -> z1 on the imaginary axis); weight that mode in C1", s))
        else:
            checks.append(AssumptionCheck(
                "Assumption 3 (i)", True,
                "no invariant zero of u -> z1 on the imaginary axis" if np.isinf(s)
                else f"smallest relative rank margin {s:.3g}", s))
    else:
        checks.append(AssumptionCheck("Assumption 3 (i)", False, "Assumption 3 (i) not tested: R1 is singular", -1.0))
    if checks[1].ok:
        Ri = np.linalg.inv(R3)
        Ah = P.A - P.B1 @ P.D31.T @ Ri @ P.C3
        Bh = P.B1 @ (np.eye(P.q1) - P.D31.T @ Ri @ P.D31)
        s, w = _axis_rank(Ah, Bh)
        if s <= RANK_TOL:
            checks.append(AssumptionCheck(
                "Assumption 3 (ii)", False,
                f"Assumption 3 (ii) fails: [A - jwI, B1; C3, D31] loses row rank at w = {w:.6g} rad/s "
                "(an invariant zero of w1 -> y on the imaginary axis); let a disturbance reach that mode", s))
        else:
            checks.append(AssumptionCheck(
                "Assumption 3 (ii)", True,
                "no invariant zero of w1 -> y on the imaginary axis" if np.isinf(s)
                else f"smallest relative rank margin {s:.3g}", s))
    else:
        checks.append(AssumptionCheck("Assumption 3 (ii)", False, "Assumption 3 (ii) not tested: R3 is singular", -1.0))
    return checks


def _remark1_checks(problem: AdmittanceProblem) -> list[AssumptionCheck]:
    """Assumption 2 by Remark 1 for a desired model with free axes (``Ad`` singular), and finiteness.

    The desired admittance ``Y = Cdd (sI - Ad)^-1 Bd`` is split at the eigenvalue 0
    (:func:`admittance.freedrive.axis_modes`): ``Y = Y_s + R / s`` with ``Y_s`` Hurwitz and the
    residue ``R = Cdd W L Bd``. ``Y`` is positive real (the passivity condition of Remark 1) iff
    ``Y_s`` is passive (exact frequency test) and ``R`` is symmetric positive semidefinite: on
    the axis ``R / (j w) + (R / (j w))^H = (R - R^T) / (j w)``. A second row, ``Remark 1 (free
    drive)``, reports whether ``||T_z1w2||`` can be finite at all
    (:func:`admittance.freedrive.steady_state`).
    """
    from .analysis import passivity
    from .freedrive import axis_modes, steady_state

    P, Dm = problem.plant, problem.desired
    try:
        modes = axis_modes(Dm)
    except AssumptionError as exc:
        return [AssumptionCheck("Assumption 2", False, str(exc.args[0]), -1.0)]
    R = Dm.Cd @ modes.W @ modes.L @ Dm.Bd
    # Relative to the size of its factors: a residue that is zero in exact arithmetic (a velocity output
    # does not see the drift) comes out as rounding, and is zero.
    rs = max(float(np.linalg.norm(Dm.Cd, 2) * np.linalg.norm(modes.W @ modes.L, 2) * np.linalg.norm(Dm.Bd, 2)), 1e-300)
    R = np.where(np.abs(R) <= DRIFT_RESIDUE_TOL * rs, 0.0, R)
    ev_s = np.linalg.eigvals(modes.As) if modes.As.size else np.array([-np.inf])
    slow = ev_s[np.argmax(ev_s.real)]
    if (np.abs(R - R.T).max(initial=0.0) > RESIDUE_TOL * rs
            or np.linalg.eigvalsh((R + R.T) / 2).min(initial=0.0) < -RESIDUE_TOL * rs):
        return [AssumptionCheck(
            "Assumption 2", False,
            f"Assumption 2 fails (Remark 1): the desired admittance has a pole at s = 0 whose residue {R.tolist()} "
            "is not symmetric positive semidefinite, so it is not positive real", -1.0)]
    if modes.As.size:
        res = passivity((modes.As, modes.Ls @ Dm.Bd, Dm.Cd @ modes.Ws, np.zeros((P.q2, P.q2))))
        if not res.passive:
            return [AssumptionCheck(
                "Assumption 2", False,
                f"Assumption 2 fails (Remark 1): the desired admittance w2 -> y_d is not positive real; the smallest "
                f"eigenvalue of Y(jw) + Y(jw)^H is {res.margin:.6g} at w = {res.frequency:.6g} rad/s", float(res.margin))]
        pr = f"margin {res.margin:.3g} at w = {res.frequency:.4g} rad/s"
    else:
        pr = "no Hurwitz part"
    pole = "no pole at s = 0 (the drift is unobservable in y_d)" if not R.any() else f"residue at s = 0 {R.round(6).tolist()} (PSD)"
    out = [AssumptionCheck(
        "Assumption 2", True,
        f"Remark 1: Ad has {modes.r} eigenvalue(s) at 0 (free drive), the rest Hurwitz (slowest {slow.real:.4g}"
        f"{f'{slow.imag:+.4g}j' if slow.imag else ''}); desired admittance positive real ({pole}; {pr})",
        float(-slow.real) if np.isfinite(slow.real) else 1.0)]  # the stable part's distance from the axis
    try:
        st = steady_state(problem, modes)
    except AssumptionError as exc:
        out.append(AssumptionCheck("Remark 1 (free drive)", False, str(exc.args[0]), -1.0))
    else:
        out.append(AssumptionCheck(
            "Remark 1 (free drive)", True,
            f"||T_z1w2|| can be finite: a steady posture of the plant holds every drift direction of x_d "
            f"(residual {st.residual:.1e}); the drift is unobservable in z2", float(1.0 - st.residual)))
    return out


def _weight_checks(problem: AdmittanceProblem) -> list[AssumptionCheck]:
    P = problem.plant
    return [
        _pd_check("R1 > 0", P.R1, "R1 = D13'D13", "D13 needs full column rank: weight every control input in z1"),
        _pd_check("R3 > 0", P.R3, "R3 = D31 D31'", "D31 needs full row rank: every measurement needs noise"),
    ]


def check_weights(problem: AdmittanceProblem) -> list[AssumptionCheck]:
    """Check ``R1 > 0`` and ``R3 > 0`` only (cheap; every Riccati equation of the method inverts both).

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.

    Returns
    -------
    list of AssumptionCheck
        The two outcomes (both ``ok``).

    Raises
    ------
    AssumptionError
        Naming the weight that is singular.

    Examples
    --------
    >>> from admittance.examples import paper
    >>> [c.name for c in check_weights(paper())]
    ['R1 > 0', 'R3 > 0']
    """
    checks = _weight_checks(problem)
    for c in checks:
        if not c.ok:
            raise AssumptionError(c.detail, c.name)
    return checks


def check_assumptions(problem: AdmittanceProblem) -> list[AssumptionCheck]:
    """Check every assumption; raise on the first that fails.

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.

    Returns
    -------
    list of AssumptionCheck
        All outcomes (all ``ok``) for reporting.

    Raises
    ------
    AssumptionError
        Naming the assumption and the evidence.
    """
    checks = assumption_checks(problem)
    for c in checks:
        if not c.ok:
            raise AssumptionError(c.detail, c.name)
    return checks
