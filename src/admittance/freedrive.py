"""Free-drive desired admittances (Remark 1): desired models with integrators.

A desired model without stiffness on some axes (``k_d = 0``: a mass-damper, "free drive" or hand
guiding) has ``A_d`` with eigenvalues at ``0``; Assumption 2 (``A_d`` Hurwitz) fails and Remark 1
of the paper allows it with the positive-real condition instead of the frequency test. This
module makes the method well posed for that case and keeps every guarantee checkable with the
exact (Hurwitz-only) H-infinity and passivity routines.

**The free directions.** ``A_d`` is split as ``R^{n_d} = range(A_d) (+) ker(A_d)``:
``x_d = W_s xi + W eta`` with ``W`` (``n_d x r``) a basis of ``ker A_d`` and ``W_s`` of
``range A_d``, ``[xi; eta] = [L_s; L] x_d``. Only a *semisimple* eigenvalue ``0`` is accepted
(the two subspaces then are complementary): ``eta' = L B_d w2`` (the drift of the desired pose:
for a mass-damper ``eta = theta_d + (m_d / b_d) theta_d'``, where the model comes to rest) and
``xi' = A_s xi + L_s B_d w2`` with ``A_s = L_s A_d W_s`` Hurwitz. Other eigenvalues on the axis
(an undamped desired oscillator, a repeated integrator: no damping and no stiffness) are refused
with the reason.

**When ``||T_z1w2||`` is finite.** In (15) the drift ``eta`` is controllable from ``w2``, so
``T_z1w2`` is finite only if the mode ``0`` it adds is unobservable from ``z1``. With
``A_f = A + B3 F`` Hurwitz the invariant subspace of that mode is ``{x = X eta, x_d = W eta}``
with ``A_f X + B3 F_d W = 0``, and ``z1`` vanishes on it iff ``C_f X + D13 F_d W = C1d W``.
Writing ``U = F X + F_d W`` this is the **steady-state condition**

.. math::

    A X + B_3 U = 0, \\qquad C_1 X + D_{13} U = C_{1d} W,

a linear system in ``(X, U)`` that does not involve the gains: a steady posture ``X`` of the
plant, held by the effort ``U``, must reproduce the tracking output of every drift direction.
By Assumption 3 (i) at ``omega = 0`` (and ``R1 > 0``) it has at most one solution; if it has
none, ``||T_z1w2||_inf`` is infinite for every ``(F_d, F_w2)`` (:func:`steady_state` raises and
says why). If it has one, every finite-norm design has ``F_d W = U - F X`` (forced: ``H1(0)`` is
injective), and the rest of ``F_d`` is free.

**Why the paper's (9) is never finite here.** With ``z1 = [W_p (q - q_d); W_v (q' - q_d'); W_u u]``
the condition asks for a posture ``q = q_d`` (position row) held with zero effort (effort row:
``W_u U = 0``) against the plant's stiffness ``K``: ``K q_d = 0``, false for any plant with a
spring or a gravity stiffness. Physically: the desired pose drifts and holding it takes an
effort ``u = K q_d`` that grows without bound.

**The formulation chosen: effort relative to the holding effort.** The effort row penalises
``W_u (u - K q_d)``, the effort beyond the static effort that holds the desired pose (a ``C1d``
term of (9'), ``C1d = C1 + [0; 0; W_u K, 0]``; see
:func:`admittance.builders.joints_problem`, ``effort_reference``). The steady-state condition then
holds with ``X = [v_q; 0]``, ``U = K v_q`` for every free direction ``v_q`` (the plant at rest in
the drifted pose, held by its own spring torque), so the norm is finite for every plant. The
same term is harmless where the desired model has springs (mixed case: it only redefines the
effort penalised).

**The reduced problem.** With ``x~ = x - X eta`` the closed loop (15) is

.. math::

    \\dot{\\tilde x} = A_f \\tilde x + B_3 F_{d,s} \\xi + (B_2 - X L B_d + B_3 F_{w_2}) w_2,\\quad
    \\dot\\xi = A_s \\xi + L_s B_d w_2,\\quad
    z_1 = C_f \\tilde x + (D_{13} F_{d,s} - C_{1d} W_s) \\xi + D_{13} F_{w_2} w_2,\\quad
    z_2 = C_d \\tilde x + C_d X \\eta

(``F_{d,s} = F_d W_s``): exactly the maps (15) of the problem with ``B2 - X L B_d`` as the
interaction input and the desired model ``(A_s, L_s B_d, C_dd W_s)``, ``C1d W_s`` (Hurwitz), plus
``C_d X eta`` in ``z2``. For a velocity output ``C_d X = 0`` (the plant is at rest in a steady
posture), so ``eta`` is unobservable from ``z2`` too and the admittance has no pole at ``0``;
otherwise the problem is refused. (14) is solved on this reduced problem by the existing
machinery (its optimum is that of the full problem, since the constraint on ``F_d W`` is
forced) and the gains are mapped back, ``F_d = F_{d,s} L_s + (U - F X) L``.

**Which modes lie on the axis, and why that is allowed.** The loop built from the controller
(11) has ``2 r`` eigenvalues at ``0``: ``r`` of the desired model (``eta``), controllable from
``w2`` and unobservable from ``[z1; z2]`` (to rounding, by the choice of ``F_d W``), and ``r``
of the controller's copy of it relative to the desired model (``delta = x_d,K - x_d``), which
no input reaches (exactly). Both are driven by ``w2`` only, so neither is reachable from
``w1``. Every other mode (plant, observer, ``Q``, the stable part of the desired model) must be
in the open left half-plane. :func:`finite_loop` removes exactly these two groups, by their
known structure (no rank decision on the loop), after checking that the couplings they drop are
zero (``delta``: exactly; ``eta``: to rounding, :data:`LEAK_TOL`), and returns a Hurwitz
realization of the same transfer matrix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._lti import SS
from .exceptions import AssumptionError, VerificationError
from .problem import AdmittanceProblem, DesiredAdmittance, GeneralizedPlant
from .tolerances import DRIFT_LEAK_TOL, FREE_AXIS_TOL

__all__ = [
    "AXIS_TOL",
    "LEAK_TOL",
    "AxisModes",
    "SteadyState",
    "axis_modes",
    "free_directions",
    "steady_state",
    "reduced_problem",
    "expand_gains",
    "finite_nominal_maps",
    "finite_loop",
    "finite_sampled_loop",
    "FiniteLoop",
    "GainMap",
    "gain_map",
    "with_holding_effort",
    "Drift",
    "drift_basis",
    "quotient",
]

Matrix = NDArray[np.float64]

#: A free axis: an eigenvalue of ``Ad`` within ``AXIS_TOL ||Ad||`` of 0 (:data:`admittance.tolerances.FREE_AXIS_TOL`).
AXIS_TOL = FREE_AXIS_TOL
#: Rounding level of the steady-state residual and of the removed couplings
#: (:data:`admittance.tolerances.DRIFT_LEAK_TOL`).
LEAK_TOL = DRIFT_LEAK_TOL


@dataclass(frozen=True)
class AxisModes:
    """The split ``x_d = W_s xi + W eta`` of the desired model into its stable part and its drift.

    Attributes
    ----------
    W : (n_d, r) array
        Basis of ``ker Ad`` (the free directions).
    Ws : (n_d, n_d - r) array
        Orthonormal basis of ``range Ad`` (invariant, with the nonzero eigenvalues).
    L : (r, n_d) array
        ``eta = L x_d``.
    Ls : (n_d - r, n_d) array
        ``xi = Ls x_d``.
    As : (n_d - r, n_d - r) array
        ``Ls Ad Ws``, Hurwitz.
    """

    W: Matrix
    Ws: Matrix
    L: Matrix
    Ls: Matrix
    As: Matrix

    @property
    def r(self) -> int:
        """Number of free directions (eigenvalues of ``Ad`` at 0)."""
        return self.W.shape[1]


def _axis_scale(Ad: Matrix) -> float:
    return max(float(np.linalg.norm(Ad, 2)), np.finfo(float).tiny)


def free_directions(Ad: ArrayLike) -> int:
    """Number of eigenvalues of ``Ad`` at 0 (within :data:`AXIS_TOL` relative), without judging the rest.

    Parameters
    ----------
    Ad
        State matrix of the desired model.

    Examples
    --------
    >>> free_directions([[0.0, 1.0], [0.0, -6.0]]), free_directions([[0.0, 1.0], [-8.0, -6.0]])
    (1, 0)
    """
    A = np.atleast_2d(np.asarray(Ad, dtype=float))
    ev = np.linalg.eigvals(A)
    return int(np.sum(np.abs(ev) <= AXIS_TOL * _axis_scale(A)))


def axis_modes(desired: DesiredAdmittance) -> AxisModes:
    """Split the desired model into its Hurwitz part and its free (integrating) directions.

    Parameters
    ----------
    desired
        The desired admittance (7').

    Returns
    -------
    AxisModes
        With ``r = 0`` (``W`` empty, ``Ws = I``) when ``Ad`` is Hurwitz.

    Raises
    ------
    AssumptionError
        ``Ad`` has an eigenvalue in the open right half-plane or on the imaginary axis other
        than a semisimple 0 (Assumption 2 / Remark 1), naming it and what to change.

    Examples
    --------
    >>> from admittance.problem import DesiredAdmittance
    >>> m = axis_modes(DesiredAdmittance(Ad=[[0.0, 1.0], [0.0, -6.0]], Bd=[[0.0], [4.0]], Cd=[[0.0, 1.0]]))
    >>> m.r, (m.W.ravel().round(6) + 0.0).tolist(), m.As.round(6).tolist()
    (1, [1.0, 0.0], [[-6.0]])
    """
    Ad = desired.Ad
    nd = Ad.shape[0]
    scale = _axis_scale(Ad)
    ev = np.linalg.eigvals(Ad)
    zero = np.abs(ev) <= AXIS_TOL * scale
    bad = ev[(ev.real >= -AXIS_TOL * scale) & ~zero]
    if bad.size:
        lam = bad[np.argmax(bad.real)]
        what = ("on the imaginary axis (an undamped desired oscillation); give that mode damping"
                if abs(lam.real) <= AXIS_TOL * scale else
                "in the right half-plane (an unstable desired model); the desired model needs positive "
                "inertia and damping and nonnegative stiffness")
        raise AssumptionError(f"Assumption 2 fails: Ad has the eigenvalue {lam:.6g}, {what}", "Assumption 2")
    r = int(zero.sum())
    if r == 0:
        I = np.eye(nd)
        return AxisModes(np.zeros((nd, 0)), I, np.zeros((0, nd)), I, Ad)
    U, s, Vt = np.linalg.svd(Ad)
    k = nd - r
    if k > 0 and s[k - 1] <= AXIS_TOL * scale or s[k:].max(initial=0.0) > AXIS_TOL * scale:
        raise AssumptionError(
            "Remark 1: Ad has a repeated eigenvalue 0 that is not semisimple (a free axis with neither "
            "stiffness nor damping: its velocity drifts too); give every free axis damping", "Assumption 2")
    W, Ws = Vt[k:].T, U[:, :k]
    W = W * np.sign(W[np.argmax(np.abs(W), axis=0), np.arange(r)])  # sign convention: largest entry positive
    T = np.hstack([Ws, W])
    if np.linalg.cond(T) > 1.0 / np.sqrt(AXIS_TOL):
        raise AssumptionError(
            "Remark 1: the eigenvalue 0 of Ad is defective (ker Ad and range Ad intersect): a free axis "
            "with neither stiffness nor damping; give every free axis damping", "Assumption 2")
    Ti = np.linalg.inv(T)
    Ls, L = Ti[:k], Ti[k:]
    As = Ls @ Ad @ Ws
    return AxisModes(W, Ws, L, Ls, As)


@dataclass(frozen=True)
class SteadyState:
    """The steady posture ``X`` and holding effort ``U`` of every free direction.

    Attributes
    ----------
    X : (n, r) array
        ``A X + B3 U = 0``.
    U : (m, r) array
        The effort that holds ``X``.
    residual : float
        Relative residual of ``C1 X + D13 U = C1d W`` (rounding when finite).
    z2_leak : float
        ``||Cd X|| / (||Cd|| ||X||)``: zero when the admittance output sees no drift.
    """

    X: Matrix
    U: Matrix
    residual: float
    z2_leak: float


def steady_state(problem: AdmittanceProblem, modes: AxisModes) -> SteadyState:
    """Solve the steady-state condition ``A X + B3 U = 0``, ``C1 X + D13 U = C1d W`` (module docstring).

    Parameters
    ----------
    problem
        The design problem.
    modes
        Its free directions, :func:`axis_modes`.

    Returns
    -------
    SteadyState

    Raises
    ------
    AssumptionError
        No solution: ``||T_z1w2||_inf`` is infinite for every feed-forward; the message names
        the row of ``z1`` that cannot be held and what to change. Or the drift reaches ``z2``
        (``Cd X != 0``): the closed-loop admittance would have a pole at 0.
    """
    P = problem.plant
    n, r = P.n, modes.r
    M = np.block([[P.A, P.B3], [P.C1, P.D13]])
    rhs = np.vstack([np.zeros((n, r)), problem.C1d @ modes.W])
    sol = np.linalg.lstsq(M, rhs, rcond=None)[0]
    X, U = sol[:n], sol[n:]
    res = M @ sol - rhs
    scale = np.linalg.norm(M, 2) * np.linalg.norm(sol, 2) + np.linalg.norm(rhs, 2)
    rel = float(np.linalg.norm(res, 2) / max(scale, np.finfo(float).tiny))
    if rel > LEAK_TOL:
        row = int(np.argmax(np.abs(res[n:]).max(axis=1)))
        raise AssumptionError(
            f"Remark 1 (free drive): ||T_z1w2||_inf is infinite for every feed-forward (F_d, F_w2). Ad has "
            f"{r} eigenvalue(s) at 0 (zero desired stiffness), along which x_d drifts without bound under a "
            "constant force, and no steady state of the plant (A x + B3 u = 0) gives z1 = C1 x + D13 u = "
            f"C1d x_d along that drift (relative residual {rel:.2g}, worst in row {row + 1} of {P.q3} of z1), so z1 grows "
            "without bound. With the paper's (9) the effort row D13 u must hold the drifting pose against the "
            "plant's stiffness (u = K q_d, unbounded): penalise the effort relative to that holding effort "
            '(weights.effort_reference = "holding": W_u (u - K q_d); for any problem '
            "admittance.freedrive.with_holding_effort), or give C1d the terms that make the drift steady", "Remark 1")
    leak = float(np.linalg.norm(P.Cd @ X, 2) / max(np.linalg.norm(P.Cd, 2) * np.linalg.norm(X, 2),
                                                   np.finfo(float).tiny))
    if leak > LEAK_TOL:
        raise AssumptionError(
            "Remark 1 (free drive): the drift of the desired model reaches the admittance output (Cd X != 0 "
            f"for the steady posture X, relative {leak:.2g}): T_z2w2 would have a pole at s = 0. The passivity "
            "output must vanish at rest (a velocity)", "Remark 1")
    return SteadyState(X, U, rel, leak)


def reduced_problem(problem: AdmittanceProblem, modes: AxisModes, steady: SteadyState) -> AdmittanceProblem:
    """The problem whose maps (15) are those of ``problem`` with the drift removed (module docstring).

    Parameters
    ----------
    problem
        The design problem (with free directions).
    modes, steady
        From :func:`axis_modes` and :func:`steady_state`.

    Returns
    -------
    AdmittanceProblem
        Interaction input ``B2 - X L Bd``, desired model ``(As, Ls Bd, Cdd Ws)`` and ``C1d Ws``.
    """
    P, Dm = problem.plant, problem.desired
    plant = GeneralizedPlant(A=P.A, B1=P.B1, B2=P.B2 - steady.X @ (modes.L @ Dm.Bd), B3=P.B3, C1=P.C1,
                             D13=P.D13, C3=P.C3, D31=P.D31, Cd=P.Cd)
    desired = DesiredAdmittance(Ad=modes.As, Bd=modes.Ls @ Dm.Bd, Cd=Dm.Cd @ modes.Ws)
    return AdmittanceProblem(plant=plant, desired=desired, gamma=problem.gamma,
                             description=f"{problem.description} (drift removed)".strip(),
                             C1d=problem.C1d @ modes.Ws)


def expand_gains(modes: AxisModes, steady: SteadyState, F: Matrix, Fd_s: Matrix) -> Matrix:
    """``F_d = F_{d,s} Ls + (U - F X) L``: the reduced problem's gain on ``x_d``, with the forced drift part.

    Parameters
    ----------
    modes, steady
        From :func:`axis_modes` and :func:`steady_state`.
    F : (m, n) array
        State feedback.
    Fd_s : (m, n_d - r) array
        Gain on ``xi`` (the reduced problem's ``F_d``).
    """
    return Fd_s @ modes.Ls + (steady.U - F @ steady.X) @ modes.L


def _rel(res: Matrix, *terms: float) -> float:
    return float(np.linalg.norm(res, 2) / max(sum(terms), np.finfo(float).tiny))


def finite_nominal_maps(problem: AdmittanceProblem, F: Matrix, Fd: Matrix, Fw2: Matrix,
                        modes: AxisModes, steady: SteadyState) -> tuple[SS, SS]:
    """``(T_z1w2, T_z2w2)`` of (15) on ``[x - X eta; xi]``: the drift ``eta`` removed after checking it is unobservable.

    Parameters
    ----------
    problem
        The design problem.
    F, Fd, Fw2
        Gains of (11) (``Fd`` on the full ``x_d``).
    modes, steady
        From :func:`axis_modes` and :func:`steady_state`.

    Raises
    ------
    VerificationError
        The drift is observable in ``z1`` for these gains (``F_d W != U - F X``: the norm is
        infinite), with the relative coupling found.
    """
    P, Dm = problem.plant, problem.desired
    X, W, Ws = steady.X, modes.W, modes.Ws
    Af, Cf = P.A + P.B3 @ F, P.C1 + P.D13 @ F
    FdW = Fd @ W
    nrm = lambda M: float(np.linalg.norm(M, 2))  # noqa: E731
    leaks = (
        _rel(Af @ X + P.B3 @ FdW, nrm(Af) * nrm(X), nrm(P.B3) * nrm(FdW)),
        _rel(Cf @ X + P.D13 @ FdW - problem.C1d @ W, nrm(Cf) * nrm(X), nrm(P.D13) * nrm(FdW), nrm(problem.C1d @ W)),
    )
    if max(leaks) > LEAK_TOL:
        raise VerificationError(
            "||T_z1w2||_inf is infinite for these gains: the drift of the free-drive desired model is observable "
            f"in z1 (relative coupling {max(leaks):.2g}); the gain on the drift must be F_d W = U - F X "
            "(admittance.freedrive)")
    Fds = Fd @ Ws
    ns = Ws.shape[1]
    Acl = np.block([[Af, P.B3 @ Fds], [np.zeros((ns, P.n)), modes.As]])
    Bcl = np.vstack([P.B2 - X @ (modes.L @ Dm.Bd) + P.B3 @ Fw2, modes.Ls @ Dm.Bd])
    C_z1 = np.hstack([Cf, P.D13 @ Fds - problem.C1d @ Ws])
    C_z2 = np.hstack([P.Cd, np.zeros((P.q2, ns))])
    return SS(Acl, Bcl, C_z1, P.D13 @ Fw2), SS(Acl, Bcl, C_z2, np.zeros((P.q2, P.q2)))


@dataclass(frozen=True)
class FiniteLoop:
    """A closed loop with the desired model's drift removed.

    Attributes
    ----------
    system : SS
        The loop on ``[x - X eta; xi; x_hat - X eta; x_q]`` (Hurwitz if the design is right).
    delta_coupling : float
        Largest entry coupling into the removed ``delta = x_dK - x_d`` (zero: exactly uncontrollable).
    eta_leak : float
        Largest relative coupling out of the removed drift ``eta`` (rounding).
    """

    system: SS
    delta_coupling: float
    eta_leak: float


def finite_loop(problem: AdmittanceProblem, G: SS, nq: int, modes: AxisModes, steady: SteadyState) -> FiniteLoop:
    """The loop of :func:`~admittance.closedloop.closed_loop` with (11) as controller, the axis modes removed.

    Coordinates (module docstring): ``x~ = x - X eta``, ``xi = Ls x_d``, ``x_hat~ = x_hat - X eta``,
    ``x_q``, and the two removed groups ``delta = x_dK - x_d`` (no input reaches it: its rows of
    ``A`` outside its own block and of ``B`` must be exactly zero) and ``eta = L x_d`` (its
    columns of ``A`` outside its own block and of ``C`` must be zero to :data:`LEAK_TOL`).
    The change of coordinates is applied by block operations, so exact zeros stay exact.

    Parameters
    ----------
    problem
        The design problem.
    G
        ``closed_loop(problem, K)`` with ``K`` from :func:`~admittance.controller.assemble_controller`
        (states ``[x; x_d; x_hat; x_dK; x_q]``).
    nq
        Number of states of ``Q``.
    modes, steady
        From :func:`axis_modes` and :func:`steady_state`.

    Raises
    ------
    VerificationError
        If a removed group is coupled to the rest beyond its tolerance (the removal would change
        the transfer matrix: the norm is infinite).
    """
    P = problem.plant
    n, nd = P.n, problem.nd
    A = np.asarray(G[0], dtype=float)
    if A.shape[0] != 2 * (n + nd) + nq:
        raise VerificationError(f"finite_loop expects the states [x; x_d; x_hat; x_dK; x_q]; found {A.shape[0]} states")
    ix, idd, ih = np.arange(0, n), np.arange(n, n + nd), np.arange(n + nd, 2 * n + nd)
    ik, iq = np.arange(2 * n + nd, 2 * (n + nd)), np.arange(2 * (n + nd), 2 * (n + nd) + nq)
    sysn, delta_in, leak = _strip(G, ix, ih, idd, iq, ik, modes, steady)
    if delta_in != 0.0:
        raise VerificationError(
            f"the controller's copy of the desired model is not an exact copy (coupling {delta_in:.3g} into "
            "x_dK - x_d): the loop is not the one of (11)")
    if leak > LEAK_TOL:
        raise VerificationError(
            f"the drift of the free-drive desired model is observable in the loop (relative coupling {leak:.2g}): "
            "T_z1w2 is infinite; the feed-forward gain on the drift must be F_d W = U - F X (admittance.freedrive)")
    return FiniteLoop(sysn, delta_in, leak)


def _strip(G: SS, ix: NDArray[np.intp], ih: NDArray[np.intp], idd: NDArray[np.intp], iq: NDArray[np.intp],
           ik: NDArray[np.intp] | None, modes: AxisModes, steady: SteadyState) -> tuple[SS, float, float]:
    """Remove the drift ``eta = L x_d`` (and the copy ``delta = x_dK - x_d`` if ``ik`` is given) by block operations.

    ``ix``, ``ih``: the states that follow the drift with ``X eta`` (plant, observer); ``idd``: the
    desired model; ``iq``: the rest. Returns the system on ``[x~; xi; x_hat~; rest]``, the largest
    coupling into ``delta`` and the largest relative coupling out of ``eta``.
    """
    X, W, Ws, L, Ls = steady.X, modes.W, modes.Ws, modes.L, modes.Ls
    A, B, C, D = (np.asarray(M, dtype=float) for M in G)
    copy = ik is not None

    def cols(M: Matrix) -> dict[str, Matrix]:
        # M @ Ti: old = Ti new, x = x~ + X eta, x_d = Ws xi + W eta, x_hat = x_hat~ + X eta, x_dK = x_d + delta.
        out = {"x": M[:, ix], "xi": M[:, idd] @ Ws, "h": M[:, ih], "q": M[:, iq],
               "eta": (M[:, ix] @ X + M[:, ih] @ X) + M[:, idd] @ W}
        if copy:
            out["xi"] = out["xi"] + M[:, ik] @ Ws
            out["eta"] = (M[:, ix] @ X + M[:, ih] @ X) + (M[:, idd] @ W + M[:, ik] @ W)
            out["delta"] = M[:, ik]
        return out

    def rows(M: Matrix) -> dict[str, Matrix]:
        # T @ M: x~ = x - X L x_d, xi = Ls x_d, x_hat~ = x_hat - X L x_d, delta = x_dK - x_d, eta = L x_d.
        XL = X @ L
        out = {"x": M[ix] - XL @ M[idd], "xi": Ls @ M[idd], "h": M[ih] - XL @ M[idd], "q": M[iq],
               "eta": L @ M[idd]}
        if copy:
            out["delta"] = M[ik] - M[idd]
        return out

    keep = ("x", "xi", "h", "q")
    Ac = {k: cols(v) for k, v in rows(A).items()}
    Br, Cc = rows(B), cols(C)
    delta_in = 0.0
    if copy:
        delta_in = max([float(np.abs(Ac["delta"][k]).max(initial=0.0)) for k in keep + ("eta",)]
                       + [float(np.abs(Br["delta"]).max(initial=0.0))])
    xs = max(1.0, float(np.abs(X).max(initial=0.0)))
    tiny = np.finfo(float).tiny
    leak_A = max(float(np.abs(Ac[k]["eta"]).max(initial=0.0)) for k in keep) / max(float(np.abs(A).max()) * xs, tiny)
    leak_C = float(np.abs(Cc["eta"]).max(initial=0.0)) / max(float(np.abs(C).max(initial=0.0)) * xs, tiny)
    An = np.block([[Ac[r][c] for c in keep] for r in keep])
    Bn = np.vstack([Br[k] for k in keep])
    Cn = np.hstack([Cc[k] for k in keep])
    return SS(An, Bn, Cn, D.copy()), delta_in, max(leak_A, leak_C)


def finite_sampled_loop(problem: AdmittanceProblem, Gd: SS) -> SS | None:
    """The sampled admittance loop of :func:`~admittance.sampled.sampled_admittance` without the drift.

    For a controller from :func:`~admittance.controller.sampled_controller` the discrete loop has the
    states ``[x; xi_h; xi_d; x_q]`` and the drift ``eta = L xi_d`` (eigenvalue 1) is unobservable
    in the sample-averaged velocity: the zero-order-hold plant is at rest in the steady posture
    ``X eta`` held by ``U eta`` (``A X + B3 U = 0`` is an exact equilibrium of the sampled plant).

    Parameters
    ----------
    problem
        The design problem (free drive).
    Gd
        The discrete loop.

    Returns
    -------
    SS or None
        The loop on ``[x~; xi_s; xi_h~; x_q]``, or ``None`` if the loop does not have that structure
        (the drift's couplings are not at rounding level), in which case the caller keeps the loop.
    """
    modes = axis_modes(problem.desired)
    steady = steady_state(problem, modes)
    n, nd = problem.plant.n, problem.nd
    N = np.asarray(Gd[0]).shape[0]
    if N < 2 * n + nd:
        return None
    ix, ih, idd, iq = np.arange(0, n), np.arange(n, 2 * n), np.arange(2 * n, 2 * n + nd), np.arange(2 * n + nd, N)
    sysn, _, leak = _strip(Gd, ix, ih, idd, iq, None, modes, steady)
    return sysn if leak <= LEAK_TOL else None


def with_holding_effort(problem: AdmittanceProblem, effort_rows: ArrayLike | None = None) -> AdmittanceProblem:
    """The problem with its effort rows penalising the effort beyond the one that holds the drifted posture.

    For any problem (joint or Cartesian, ``n_d`` of its own): with ``(X, U)`` the steady posture
    and holding effort of the drift directions, solved from the dynamics and the *other* rows of
    ``z1`` (``A X + B3 U = 0``, ``C1 X + D13 U = C1d W`` there), the effort rows ``e`` become
    ``D13_e (u - U eta)``, ``eta = L x_d``: ``C1d_e <- C1d_e + D13_e U L``. The steady-state
    condition then holds on every row, so ``||T_z1w2||`` is finite (for the joints builder's
    ``effort_reference = "holding"``, which uses ``K q_d``, the two agree at rest). Unchanged
    when ``Ad`` has no eigenvalue at 0.

    Parameters
    ----------
    problem
        The design problem.
    effort_rows
        Indices of the effort rows of ``z1``; default the rows with ``C1 = 0``, ``C1d = 0`` and
        ``D13 != 0``.

    Raises
    ------
    AssumptionError
        The other rows cannot be held by any steady posture (then no effort reference helps).

    Examples
    --------
    >>> from admittance.builders import joint_problem
    >>> p = with_holding_effort(joint_problem(1.2, 7.232, 10.0, 0.24, 1.4464, 0.0, effort_reference="absolute"))
    >>> p.C1d.round(4).tolist()  # effort row: 1 * (u - k (theta_d + (m_d / b_d) theta_d'))
    [[1000.0, 0.0], [0.0, 10.0], [10.0, 1.6593]]
    """
    from dataclasses import replace

    modes = axis_modes(problem.desired)
    if modes.r == 0:
        return problem
    P = problem.plant
    C1d = np.array(problem.C1d, dtype=float)
    if effort_rows is None:
        e = np.flatnonzero(~P.C1.any(axis=1) & ~C1d.any(axis=1) & P.D13.any(axis=1))
    else:
        e = np.unique(np.asarray(effort_rows, dtype=int).ravel())
    if e.size == 0:
        raise AssumptionError("Remark 1 (free drive): z1 has no effort row (C1 = 0, C1d = 0, D13 != 0) to refer to "
                              "the holding effort; name effort_rows", "Remark 1")
    other = np.setdiff1d(np.arange(P.q3), e)
    n, r = P.n, modes.r
    M = np.block([[P.A, P.B3], [P.C1[other], P.D13[other]]])
    rhs = np.vstack([np.zeros((n, r)), C1d[other] @ modes.W])
    sol = np.linalg.lstsq(M, rhs, rcond=None)[0]
    res = float(np.linalg.norm(M @ sol - rhs, 2) / max(np.linalg.norm(M, 2) * np.linalg.norm(sol, 2)
                                                        + np.linalg.norm(rhs, 2), np.finfo(float).tiny))
    if res > LEAK_TOL:
        raise AssumptionError(
            f"Remark 1 (free drive): no steady posture of the plant holds the tracking rows of z1 along the drift of "
            f"the desired model (relative residual {res:.2g}); the holding effort is not defined", "Remark 1")
    U = sol[n:]
    C1d[e] += P.D13[e] @ U @ modes.L
    return replace(problem, C1d=C1d)


@dataclass(frozen=True)
class GainMap:
    """The free feed-forward parameters ``theta`` and the gains they give: ``F_d = F_{d,s} Ls + (U - F X) L``.

    ``theta = [vec(F_{d,s}); vec(F_w2)]`` (row-major). Without free directions ``Ls = I`` and the
    fixed part is zero, so ``theta = [vec(F_d); vec(F_w2)]`` exactly; with them every ``theta``
    gives gains with a finite ``||T_z1w2||`` (the drift part fixed by the steady state).

    Attributes
    ----------
    m, q2 : int
        Numbers of controls and interaction forces.
    Ws, Ls : arrays
        The desired model's stable subspace and its coordinates (:class:`AxisModes`).
    fixed : (m, n_d) array
        ``(U - F X) L``, the forced gain on the drift.
    """

    m: int
    q2: int
    Ws: Matrix
    Ls: Matrix
    fixed: Matrix

    @property
    def npar(self) -> int:
        """Number of free parameters."""
        return self.m * self.Ls.shape[0] + self.m * self.q2

    def gains(self, theta: NDArray[np.float64]) -> tuple[Matrix, Matrix]:
        """``(F_d, F_w2)`` of ``theta``."""
        k = self.m * self.Ls.shape[0]
        Fds = np.asarray(theta[:k], dtype=float).reshape(self.m, self.Ls.shape[0])
        return Fds @ self.Ls + self.fixed, np.asarray(theta[k:], dtype=float).reshape(self.m, self.q2)

    def theta(self, Fd: ArrayLike, Fw2: ArrayLike) -> NDArray[np.float64]:
        """``theta`` of gains ``(F_d, F_w2)`` (their part on the stable subspace)."""
        return np.concatenate([(np.asarray(Fd, dtype=float) @ self.Ws).ravel(), np.asarray(Fw2, dtype=float).ravel()])


def gain_map(problem: AdmittanceProblem, F: ArrayLike) -> GainMap:
    """The :class:`GainMap` of ``problem`` with state feedback ``F`` (the identity layout without free drive).

    Parameters
    ----------
    problem
        The design problem.
    F : (m, n) array
        State feedback.
    """
    P = problem.plant
    modes = axis_modes(problem.desired)
    if modes.r == 0:
        return GainMap(P.m, P.q2, modes.Ws, modes.Ls, np.zeros((P.m, problem.nd)))
    steady = steady_state(problem, modes)
    fixed = (steady.U - np.asarray(F, dtype=float) @ steady.X) @ modes.L
    return GainMap(P.m, P.q2, modes.Ws, modes.Ls, fixed)


@dataclass(frozen=True)
class Drift:
    """The drift of a loop that carries the desired model's states (free drive): its eigenvectors.

    Attributes
    ----------
    V : (N, r) array
        ``A V = lam V`` (``lam`` 0 in continuous time, 1 sampled): the loop at rest in the drifted posture, the
        desired model's states ``W`` and the others ``X_R`` solved from their own rows.
    residual : float
        Relative residual ``||A V - lam V||`` (rounding when the drift is an exact mode of the loop; not when
        something acts on the drifted posture, e.g. a spring of the environment).
    """

    V: Matrix
    residual: float


def drift_basis(A: ArrayLike, idd: NDArray[np.intp], W: ArrayLike, at: float) -> Drift | None:
    """The drift's eigenvectors of a loop ``A`` whose states ``idd`` are the desired model's (module docstring).

    With ``x_d = W eta`` on the states ``idd`` the other states ``R`` follow from their rows of
    ``(A - at I) V = 0``: ``X_R = -(A_RR - at I)^{-1} A_Rd W``. The residual of every row is then a check, not a
    decision: it is rounding when the drift is an exact mode (structure: in a loop that reads the force, the
    drifted posture is at rest and the force vanishes unless a spring holds it).

    Parameters
    ----------
    A : (N, N) array
        The loop's state matrix (continuous, ``at = 0``) or transition matrix (sampled, ``at = 1``).
    idd
        Indices of the desired model's states (the controller's copy ``x_d``).
    W : (n_d, r) array
        The free directions (:attr:`AxisModes.W`).
    at
        The drift's eigenvalue: 0 or 1.

    Returns
    -------
    Drift or None
        ``None`` if ``A_RR - at I`` is singular (another mode at the drift's eigenvalue).
    """
    A = np.asarray(A, dtype=float)
    W = np.asarray(W, dtype=float)
    N, r = A.shape[0], W.shape[1]
    rest = np.setdiff1d(np.arange(N), idd)
    V = np.zeros((N, r))
    V[idd] = W
    ARR = A[np.ix_(rest, rest)] - at * np.eye(rest.size)
    if rest.size:
        if np.linalg.cond(ARR) > 1.0 / LEAK_TOL ** 1.5:
            return None
        V[rest] = -np.linalg.solve(ARR, A[np.ix_(rest, idd)] @ W)
    res = A @ V - at * V  # every row: the solve's accuracy is checked too, not only the rows of x_d
    scale = max(float(np.linalg.norm(A, 2)) + abs(at), np.finfo(float).tiny) * max(float(np.linalg.norm(V, 2)), 1.0)
    return Drift(V, float(np.linalg.norm(res, 2) / scale))


def quotient(A: ArrayLike, V: ArrayLike) -> tuple[Matrix, Matrix, Matrix]:
    """The map of ``A`` on the quotient by its invariant subspace ``span V``: ``(Y A E, Y, E)``.

    ``S = [V E]`` with ``E`` an orthonormal basis of ``V``'s orthogonal complement and ``[Z; Y] = S^{-1}``; where
    ``A V = V Lam`` exactly, ``S^{-1} A S = [[Lam, Z A E], [0, Y A E]]``, so the eigenvalues of ``A`` are those of
    ``Lam`` and of ``Y A E``; a system ``(A, B, C)`` with ``C V = 0`` has the transfer matrix of
    ``(Y A E, Y B, C E)``.

    Parameters
    ----------
    A : (N, N) array
        The matrix.
    V : (N, r) array
        A basis of the invariant subspace (full column rank).
    """
    A, V = np.asarray(A, dtype=float), np.asarray(V, dtype=float)
    N, r = V.shape
    Qf, _ = np.linalg.qr(V, mode="complete")
    E = Qf[:, r:]
    S = np.hstack([V, E])
    Y = np.linalg.solve(S, np.eye(N))[r:]
    return Y @ A @ E, Y, E
