"""Feed-forward gains ``(F_d, F_w2)`` of problem (14), solved to the global optimum with a certificate.

With the nominal gains ``(F, L)`` fixed, the paper chooses the feed-forward gains by

.. math::

    \\min_{F_d, F_{w_2}} \\|T_{z_1 w_2}\\|_\\infty \\quad\\text{s.t.}\\quad
    T_{z_2 w_2}(j\\omega) + T_{z_2 w_2}(j\\omega)^H \\succeq 0 \\;\\; \\forall \\omega   \\qquad (14)

with ``T_z1w2`` and ``T_z2w2`` the maps (15). The paper solves (14) with MATLAB
``systune`` (a local, nonsmooth method). This module solves it globally.

**Convexity.** Write ``A_f = A + B3 F``, ``C_f = C1 + D13 F``. Equation (15) is
the series connection of the feed-forward ``V(s) = F_d (sI - A_d)^{-1} B_d + F_w2``
and the fixed loop, so

.. math::

    T_{z_1 w_2} = \\underbrace{C_f (sI-A_f)^{-1} B_2 - C_1 (sI-A_d)^{-1} B_d}_{G_1}
                  + \\underbrace{(C_f (sI-A_f)^{-1} B_3 + D_{13})}_{H_1} V, \\qquad
    T_{z_2 w_2} = C_d (sI-A_f)^{-1} B_2 + C_d (sI-A_f)^{-1} B_3 V,

affine in ``theta = (F_d, F_w2)``. In the realization (15) the gain ``F_d`` sits
in the state matrix (``B3 F_d``), where a KYP inequality would be bilinear in it
and in the Lyapunov variable.

**A realization with the gains in B and D only.** Column ``j`` of ``V`` is
``F_d psi_j + F_w2 e_j`` with ``psi_j = (sI - A_d)^{-1} b_{d,j}``, and
``F_d psi_j = (psi_j^T kron I_m) vec(F_d)``. The row ``psi_j^T kron I_m`` has the
realization ``(A_d^T kron I_m, I, b_{d,j}^T kron I_m, 0)``, so with the states
``[x; x_g; zeta_1; ...; zeta_q2]`` (``x_g`` the desired model inside ``G1``)

.. math::

    \\dot x = A_f x + B_3 \\textstyle\\sum_j (b_{d,j}^T \\otimes I_m) \\zeta_j + (B_2 + B_3 F_{w_2}) w_2,
    \\quad \\dot x_g = A_d x_g + B_d w_2,
    \\quad \\dot\\zeta_j = (A_d^T \\otimes I_m) \\zeta_j + \\mathrm{vec}(F_d)\\, w_{2,j},

and ``z1 = C_f x - C1 x_g + D13 sum_j (b_{d,j}^T kron I_m) zeta_j + D13 F_w2 w2``,
``z2 = Cd x``. The state and output matrices are fixed; ``theta`` enters the
input and feed-through matrices only, affinely. (Checked against
:func:`admittance.closedloop.nominal_maps` in the tests.)

**The dual KYP lemma is exact here.** With ``(C, A)`` fixed, the dual bounded-real
and positive-real inequalities (those of the transposed systems, Lyapunov
variables ``Q1``, ``Q2``)

.. math::

    \\begin{bmatrix} AQ_1 + Q_1A^T & B(\\theta) & Q_1C^T \\\\ B(\\theta)^T & -\\gamma I & D(\\theta)^T \\\\
    CQ_1 & D(\\theta) & -\\gamma I\\end{bmatrix} \\preceq 0, \\qquad
    AQ_2 + Q_2A^T \\preceq 0,\\;\\; Q_2 C^T = B(\\theta)

are jointly linear in ``(Q1, Q2, theta, gamma)``. By the non-strict KYP lemma
(Rantzer 1996, Theorem 1, applied to the transposed systems) each is
*equivalent* to its frequency-domain inequality whenever ``(C, A)`` is
observable, for every ``theta`` (``A`` is Hurwitz, so ``Q1, Q2 >= 0`` follow).
Each channel is therefore reduced to its observable part (an orthogonal block
Krylov staircase, which keeps ``B(theta)`` affine), and the semidefinite program
has the optimal value of (14): its optimum is the global optimum, not a
conservative bound. Three numerical points, each a departure from the textbook
LMI with its reason:

* ``T_z2w2`` is strictly proper, so the positive-real LMI has a zero ``(2,2)``
  block and its off-diagonal block must vanish: it is imposed as the equality
  ``Q2 C^T = B(theta)`` (the textbook form has no interior). For that pair
  ``T + T^H = C X (-(AQ_2+Q_2A^T)) X^H C^T`` with ``X = (j omega I - A)^{-1}``.
* The velocity admittance of a joint vanishes at DC for every gain
  (``T_z2w2(0) = 0``); by the identity above ``(AQ_2 + Q_2A^T) X(0)^T C^T = 0``
  at every feasible point, so that face is imposed as an equality and the
  inequality on its complement (facial reduction); without it the solver
  returns gains that violate passivity near DC.
* The program is posed in coordinates balanced for the whole input family
  ``[B0, Bt_1, ..., Bt_p]`` (``B(phi) = B0 + sum phi_i Bt_i``), and states with
  Hankel singular value below ``KYP_TRUNCATION`` times the largest are dropped
  (an H-infinity change of at most ``2 sum(dropped) sqrt(1 + |phi|^2)``): weakly
  observable directions otherwise make the KYP variables unbounded and the
  solver fail. The gains are scaled (whitened) by their effect on the maps.

The program is handed to Clarabel directly (no modelling layer: it costs more
than the solve on problems this size).

**Certificate.** The returned ``hinf_z1w2`` is the exact norm
(:func:`admittance.analysis.hinf_norm`) of the closed loop (15) built with the
returned gains, and passivity is the exact positive-real test
(:func:`admittance.analysis.passivity`), never the solver's claim; the norm is
also checked against the sampled gain on a frequency grid. The lower bound is
the larger of two bounds, each the value of a *relaxation* of (14), valid for
any gains:

* the unstructured model-matching bound ``max_omega ||(I - P(omega)) G1(j omega)||``,
  ``P`` the orthogonal projector onto the range of ``H1(j omega)``: it drops
  passivity and lets ``V(j omega)`` be any complex matrix, and is solved exactly
  (an SVD) on a frequency grid. For the paper's example it is attained at DC and
  equals the optimum, ``4 / sqrt(1 + 1e-4)``;
* the frequency-sampled relaxation: norm and positive-real constraints at the
  frequencies where the returned gains are active (and their neighbours), on a
  coarse grid, and the exact necessary conditions of passivity in the limits
  ``omega -> inf`` (``C B`` symmetric, ``-(C A B + (C A B)^T) >= 0``) and, when
  ``T_z2w2(0) = 0``, ``omega -> 0``. It is bounded through weak duality: the
  solver's multipliers are projected onto their cones, and the residual of the
  dual equations is charged against a proven bound on the distance from the
  returned gains to any optimum, so the bound is valid whatever the solver's
  accuracy. The sampled constraints themselves carry rounding errors, which
  near DC (where ``T_z2w2 + T_z2w2^H`` vanishes to second order while its terms
  do not) can be as large as the constraint: every constraint is evaluated at
  the returned, exactly feasible gains, those that fail there by more than
  ``NOISY_BLOCK`` of their size are dropped and the others loosened by twice
  their measured error (:func:`_rounding_safe`). Below a crossover frequency the
  passivity constraints are imposed on ``T_z2w2 / omega^2``, computed without
  that cancellation (:class:`_Split`).

**Passivity restoration.** When the actuators can impose the desired dynamics
exactly (``B3 (F + F_d) = A_d - A``, ``B3 F_w2 = B_d - B_2``: every mechanical
plant with a desired model of its own order), those model-matching gains are
exactly passive (``T_z2w2`` is then the desired admittance) and serve as an
anchor: gains that fail the exact test are moved the smallest fraction of the
way towards it that passes (:func:`_restore`; the passive set is convex, so
this succeeds, and the norm grows by at most that fraction of the difference).
Otherwise, if the solver's gains fail the exact test (the
equality ``Q2 C^T = B`` holds only to solver tolerance, which leaves a small
non-symmetric ``C B``: a high-frequency violation for several inputs), the pair
``(Q2, theta)`` is projected onto the equality exactly; if that is not enough,
the constraint is tightened to output-strict passivity ``T + T^H >= eps T T^H``
(a Schur-complement LMI, compatible with ``T_z2w2(0) = 0``) and the problem
re-solved. The result records it (``tightened``, ``note``). When the only
passive choice is ``T_z2w2 = 0`` (the feed-forward cancels ``w2`` in ``z2``:
``Cd`` not colocated with ``B2``) a numerically zero admittance cannot be
certified and :class:`~admittance.exceptions.VerificationError` says so.

**Remark 2 (H2 objective).** ``||T_z1w2||_2`` is finite only if ``T_z1w2`` is
strictly proper, that is ``D13 F_w2 = 0``; with ``D13`` of full column rank
(``R1 > 0``) this forces ``F_w2 = 0`` and removes the direct force feed-forward
that (14) is meant to tune (in the paper's example the optimum is decided at
DC, where perfect tracking needs ``u = 4 tau``). No H2 variant is offered.

**Scale.** A problem that decouples in some orthogonal coordinates (a chain of
joints) is solved block by block (:mod:`admittance.decomposition`, ``split``):
each block is certified, and the assembly is verified on the whole loop.
Otherwise the lifted realization has ``2n + q2 n m`` states before reduction;
the KYP program has ``O(N^2)`` variables, which is slow and less accurate beyond
a few tens of states. ``method="cutting-plane"`` solves a growing
frequency-sampled program instead (only ``theta`` and ``t`` as variables): each
iterate is screened on a fine grid, then checked with the exact norm and
passivity test, whose worst frequencies become cuts; ``method="auto"`` picks by
size (``AUTO_KYP_MAX_STATES``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from ._lti import SS
from .closedloop import nominal_maps
from .exceptions import AssumptionError, InfeasibleError, InvalidInputError, NumericalError, VerificationError
from .problem import AdmittanceProblem, as_matrix

__all__ = ["FeedforwardDesign", "feedforward_design", "METHODS"]

Matrix = NDArray[np.float64]

#: Accepted values of ``method``.
METHODS = ("kyp", "cutting-plane", "auto")

#: Interior-point tolerance (Clarabel gap and feasibility) of the main solves.
SOLVER_TOL = 1e-10
#: Relative tolerance of the certificate check ``lower_bound <= hinf_z1w2``.
CERTIFICATE_TOL = 1e-8
#: Relative rank tolerance of the observability staircase.
RANK_TOL = 1e-10
#: Relative Hankel singular value below which a state is dropped from the KYP program.
KYP_TRUNCATION = 1e-12
#: Largest reduced order (sum over both channels) that ``method="auto"`` gives to the KYP program.
AUTO_KYP_MAX_STATES = 40
#: Output-strict-passivity indices (relative to ``||T_z2w2||``) tried when passivity must be restored.
OSP_LADDER = (1e-6, 1e-4, 1e-2)


@dataclass(frozen=True)
class FeedforwardDesign:
    """The feed-forward design (14) and its certificate.

    Attributes
    ----------
    Fd : (m, n) array
        Feed-forward gain on the desired state ``x_d``.
    Fw2 : (m, q2) array
        Feed-forward gain on the interaction force ``w2``.
    hinf_z1w2 : float
        Exact ``||T_z1w2||_inf`` of the closed loop (15) with these gains.
    peak_frequency : float
        Frequency (rad/s) where the norm is attained (``inf`` for the feed-through).
    lower_bound : float
        Certified lower bound on the optimal value of (14).
    lower_bound_source : str
        Which relaxation gave ``lower_bound`` (``"model matching"`` or
        ``"sampled relaxation (dual)"``).
    passive : bool
        Verdict of the exact positive-real test of ``T_z2w2`` (always true).
    passivity_margin : float
        ``min_omega lambda_min(T_z2w2 + T_z2w2^H)`` from the exact test (zero
        for a strictly proper admittance, which vanishes at infinity).
    passivity_frequency : float
        Frequency of that minimum.
    solver : str
        The solver and formulation, e.g. ``"clarabel (KYP LMI)"``.
    method : str
        ``"kyp"`` or ``"cutting-plane"`` (the resolved method for ``"auto"``).
    solver_objective : float
        The solver's optimal value (for comparison only; ``hinf_z1w2`` is exact).
    tightened : bool
        Whether passivity had to be restored after the first solve.
    note : str
        What was done to restore passivity, or ``""``.
    iterations : int
        Number of convex programs solved.
    """

    Fd: Matrix
    Fw2: Matrix
    hinf_z1w2: float
    peak_frequency: float
    lower_bound: float
    lower_bound_source: str
    passive: bool
    passivity_margin: float
    passivity_frequency: float
    solver: str
    method: str
    solver_objective: float
    tightened: bool
    note: str
    iterations: int

    def __post_init__(self) -> None:
        for name in ("Fd", "Fw2"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def gap(self) -> float:
        """Relative certificate gap ``(hinf_z1w2 - lower_bound) / hinf_z1w2``."""
        return float((self.hinf_z1w2 - self.lower_bound) / max(self.hinf_z1w2, np.finfo(float).tiny))

    def maps(self, problem: AdmittanceProblem, F: ArrayLike) -> tuple[SS, SS]:
        """``(T_z1w2, T_z2w2)`` of (15) with these gains (see :func:`~admittance.closedloop.nominal_maps`)."""
        return nominal_maps(problem, F, self.Fd, self.Fw2)


# --------------------------------------------------------------------------------------------
# The lifted realization: fixed (A, C), theta only in (B, D).
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Channel:
    """``C (sI - A)^{-1} (B0 + sum_i phi_i Bt[i]) + D0 + sum_i phi_i Dt[i]`` with ``(C, A)`` observable."""

    A: Matrix
    C: Matrix
    B0: Matrix
    Bt: NDArray[np.float64]  # (p, N, q2)
    D0: Matrix
    Dt: NDArray[np.float64]  # (p, r, q2)

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def reparametrize(self, M: Matrix) -> "_Channel":
        """The same channel in new variables ``theta = M phi``."""
        return _Channel(self.A, self.C, self.B0, np.einsum("pi,pjk->ijk", M, self.Bt), self.D0,
                        np.einsum("pi,pjk->ijk", M, self.Dt))

    def response(self, w: float) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        """``(M0, Mt)`` with ``T(j w; phi) = M0 + sum_i phi_i Mt[i]`` (``w = inf``: the feed-through)."""
        if np.isinf(w):
            return self.D0.astype(complex), self.Dt.astype(complex)
        N = self.order
        CX = np.linalg.solve((1j * w * np.eye(N) - self.A).T, self.C.T).T
        return CX @ self.B0 + self.D0, np.einsum("rj,ijq->irq", CX, self.Bt) + self.Dt

    def values(self, ws: NDArray[np.float64], phi: NDArray[np.float64]) -> NDArray[np.complex128]:
        """``T(j w; phi)`` at the finite frequencies ``ws``: an array ``(len(ws), r, q)``."""
        ws = np.asarray(ws, dtype=float)
        B = self.B0 + np.tensordot(phi, self.Bt, 1)
        D = self.D0 + np.tensordot(phi, self.Dt, 1)
        N = self.order
        if N == 0:
            return np.broadcast_to(D.astype(complex), (ws.size,) + D.shape).copy()
        Mw = 1j * ws[:, None, None] * np.eye(N) - self.A
        X = np.linalg.solve(Mw, np.broadcast_to(B.astype(complex), (ws.size,) + B.shape))
        return self.C @ X + D


def _lift(problem: AdmittanceProblem, F: Matrix) -> tuple[_Channel, _Channel]:
    """Channels ``z1`` and ``z2`` of the lifted realization, variables ``theta = [vec(Fd); vec(Fw2)]``.

    ``vec`` stacks columns (Fortran order), as in ``vec(F_d c) = (c^T kron I_m) vec(F_d)``.
    """
    P, Dm = problem.plant, problem.desired
    n, m, q2, q3, nd = P.n, P.m, P.q2, P.q3, problem.nd
    Af, Cf = P.A + P.B3 @ F, P.C1 + P.D13 @ F
    nz = nd * m
    N = n + nd + q2 * nz
    p = nz + m * q2
    A = np.zeros((N, N))
    A[:n, :n] = Af
    A[n:n + nd, n:n + nd] = Dm.Ad
    C1 = np.zeros((q3, N))
    C1[:, :n] = Cf
    C1[:, n:n + nd] = -problem.C1d  # (9'): z1 = C1 x - C1d x_d + D13 u
    C2 = np.zeros((q2, N))
    C2[:, :n] = P.Cd
    AdTm = np.kron(Dm.Ad.T, np.eye(m))
    for j in range(q2):
        K = np.kron(Dm.Bd[:, j][None, :], np.eye(m))
        zj = slice(n + nd + j * nz, n + nd + (j + 1) * nz)
        A[:n, zj] = P.B3 @ K
        A[zj, zj] = AdTm
        C1[:, zj] = P.D13 @ K
    B0 = np.zeros((N, q2))
    B0[:n] = P.B2
    B0[n:n + nd] = Dm.Bd
    Bt = np.zeros((p, N, q2))
    Dt = np.zeros((p, q3, q2))
    for i in range(nz):
        for j in range(q2):
            Bt[i, n + nd + j * nz + i, j] = 1.0
    for r in range(m):
        for j in range(q2):
            i = nz + r + m * j
            Bt[i, :n, j] = P.B3[:, r]
            Dt[i, :, j] = P.D13[:, r]
    ch1 = _reduce(A, C1, B0, Bt, np.zeros((q3, q2)), Dt)
    ch2 = _reduce(A, C2, B0, Bt, np.zeros((q2, q2)), np.zeros((p, q2, q2)))
    return ch1, ch2


def _observable_basis(A: Matrix, C: Matrix) -> Matrix:
    """Orthonormal basis of the observable subspace of ``(C, A)`` (block Krylov staircase on ``A^T``)."""
    N = A.shape[0]
    scale = max(float(np.linalg.norm(A, 2)), np.finfo(float).tiny)
    cn = float(np.linalg.norm(C, 2))
    U = np.zeros((N, 0))
    if cn == 0.0:
        return U
    W = C.T / cn
    while U.shape[1] < N:
        for _ in range(2):  # classical Gram-Schmidt, twice
            W = W - U @ (U.T @ W)
        u, s, _ = np.linalg.svd(W, full_matrices=False)
        k = int(np.sum(s > RANK_TOL))
        if k == 0:
            break
        Un = u[:, :k]
        U = np.hstack([U, Un])
        W = A.T @ Un / scale
    return U


def _reduce(A: Matrix, C: Matrix, B0: Matrix, Bt: NDArray[np.float64], D0: Matrix,
            Dt: NDArray[np.float64]) -> _Channel:
    """Observable part of ``(C, A)`` in orthonormal coordinates: the same transfer matrix for every ``phi``."""
    U = _observable_basis(A, C)
    return _Channel(U.T @ A @ U, C @ U, U.T @ B0, np.einsum("ji,pjk->pik", U, Bt), D0, Dt)


def _psd_sqrt(W: Matrix) -> Matrix:
    """A factor ``L`` with ``W = L L^T`` for a symmetric positive semidefinite ``W`` (eigenvalues clipped at 0)."""
    ev, V = np.linalg.eigh((W + W.T) / 2)
    return V * np.sqrt(np.maximum(ev, 0.0))


def _gramians(ch: _Channel) -> tuple[Matrix, Matrix]:
    """Controllability Gramian of the whole input family ``[B0, Bt_1, ..., Bt_p]`` and observability Gramian."""
    Bs = np.hstack([ch.B0, *ch.Bt])
    Wc = sla.solve_continuous_lyapunov(ch.A, -Bs @ Bs.T)
    Wo = sla.solve_continuous_lyapunov(ch.A.T, -ch.C.T @ ch.C)
    return Wc, Wo


def _kyp_channel(ch: _Channel) -> _Channel:
    """The channel for the KYP program: balanced coordinates of the input family, negligible states dropped.

    The realization is balanced for the stacked inputs ``[B0, Bt_1, ..., Bt_p]``
    (``T(phi) = C (sI - A)^{-1} [B0, Bt] [I; phi kron I] + D(phi)``), so the KYP
    variables are well scaled; states with Hankel singular value below
    ``KYP_TRUNCATION`` times the largest are dropped, which changes ``T(phi)`` by
    at most ``2 sum(dropped) sqrt(1 + |phi|^2)`` in the H-infinity norm
    (balanced truncation). Such directions are observable or controllable in
    exact arithmetic but so weakly that the KYP variables are unbounded along
    them and the interior-point solver fails. Only the KYP solve uses this
    channel: the gains are verified, and the lower bound computed, on the exact one.
    """
    if ch.order == 0:
        return ch
    Wc, Wo = _gramians(ch)
    Lc, Lo = _psd_sqrt(Wc), _psd_sqrt(Wo)
    U, sv, Vt = np.linalg.svd(Lo.T @ Lc)
    r = int(np.sum(sv > KYP_TRUNCATION * sv[0])) if sv[0] > 0 else 0
    S = 1.0 / np.sqrt(sv[:r])
    T = (S[:, None] * U[:, :r].T) @ Lo.T  # z = T x
    Ti = Lc @ Vt[:r].T * S                 # x = Ti z
    return _Channel(T @ ch.A @ Ti, ch.C @ Ti, T @ ch.B0, np.einsum("ij,pjk->pik", T, ch.Bt), ch.D0, ch.Dt)


def _whitening(ch1: _Channel, ch2: _Channel) -> Matrix:
    """``M`` with ``theta = M phi``: the directions that change ``T_z1w2`` or ``T_z2w2``, whitened.

    The sensitivity of channel ``j`` to ``theta_i`` is measured by
    ``[Wo^{1/2} Bt_i; Dt_i]`` (``||C (sI-A)^{-1} b||_2 = ||Wo^{1/2} b||``). Directions
    of ``theta`` that change neither map (gains on uncontrollable modes of
    ``(Ad, Bd)``) are dropped; the others are scaled so that a unit step of ``phi``
    is a unit change of the weighted input data, which keeps the programs well
    conditioned whatever the size of the gains.
    """
    p = ch1.Bt.shape[0]
    R1 = _psd_sqrt(_gramians(ch1)[1]).T
    R2 = _psd_sqrt(_gramians(ch2)[1]).T
    S1 = np.hstack([np.einsum("ij,pjk->pik", R1, ch1.Bt).reshape(p, -1), ch1.Dt.reshape(p, -1)]).T
    S2 = np.einsum("ij,pjk->pik", R2, ch2.Bt).reshape(p, -1).T
    blocks = [S / np.linalg.norm(S) for S in (S1, S2) if np.linalg.norm(S) > 0]
    if not blocks:
        return np.zeros((p, 0))
    _, s, Vt = np.linalg.svd(np.vstack(blocks), full_matrices=False)
    k = int(np.sum(s > 1e-10 * s[0]))
    return Vt[:k].T / s[:k]


def _gains(theta: NDArray[np.float64], n: int, m: int, q2: int) -> tuple[Matrix, Matrix]:
    Fd = theta[: n * m].reshape((m, n), order="F")
    Fw2 = theta[n * m:].reshape((m, q2), order="F")
    return Fd, Fw2


# --------------------------------------------------------------------------------------------
# Convex programs: Clarabel, called directly (imported lazily; no modelling layer).
# --------------------------------------------------------------------------------------------

_OK = ("optimal", "optimal_inaccurate")
_INFEASIBLE = ("infeasible", "infeasible_inaccurate")
_STATUS = {"Solved": "optimal", "AlmostSolved": "optimal_inaccurate", "PrimalInfeasible": "infeasible",
           "AlmostPrimalInfeasible": "infeasible_inaccurate", "DualInfeasible": "unbounded",
           "AlmostDualInfeasible": "unbounded_inaccurate"}


@functools.lru_cache(maxsize=64)
def _triu(k: int) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Clarabel's ``PSDTriangleConeT`` order: upper triangle by columns, off-diagonals scaled by sqrt(2)."""
    I = np.array([i for j in range(k) for i in range(j + 1)], dtype=np.intp)
    J = np.array([j for j in range(k) for i in range(j + 1)], dtype=np.intp)
    return I, J, np.where(I == J, 1.0, np.sqrt(2.0))


def _svec(S: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(..., k, k)`` symmetric -> ``(..., k(k+1)/2)``."""
    I, J, sc = _triu(S.shape[-1])
    return S[..., I, J] * sc


def _smat(v: NDArray[np.float64], k: int) -> NDArray[np.float64]:
    I, J, sc = _triu(k)
    Z = np.zeros((k, k))
    Z[I, J] = v / sc
    Z[J, I] = v / sc
    return Z


def _symmetric_basis(N: int) -> NDArray[np.float64]:
    """Basis ``E_k`` of the symmetric ``N x N`` matrices, one per upper-triangle entry."""
    I, J = np.triu_indices(N)
    E = np.zeros((I.size, N, N))
    E[np.arange(I.size), I, J] = 1.0
    E[np.arange(I.size), J, I] = 1.0
    return E


@dataclass
class _Cone:
    """Rows ``s = F0 + Fx x`` in one cone (Clarabel's ``A x + s = b`` with ``A = -Fx``, ``b = F0``).

    ``kind`` is ``"eq"`` (zero cone), ``"nonneg"``, ``"soc"`` or ``"psd"`` (``k x k``, svec form).
    """

    kind: str
    F0: NDArray[np.float64]
    Fx: Any  # scipy.sparse (len, nvar)
    k: int


def _cone(kind: str, S0: NDArray[np.float64], Sx: NDArray[np.float64], cols: Any, nvar: int) -> _Cone:
    """The cone rows of ``S0 + sum_i x[cols[i]] Sx[i]`` (a symmetric matrix for ``"psd"``, else a vector)."""
    import scipy.sparse as sp

    cols = np.asarray(cols, dtype=int)
    if kind == "psd":
        k = S0.shape[0]
        F0 = _svec((S0 + S0.T) / 2)
        G = _svec((Sx + np.swapaxes(Sx, 1, 2)) / 2).reshape(len(cols), -1).T
    else:
        k = S0.size
        F0 = S0.ravel().astype(float)
        G = Sx.reshape(len(cols), -1).T
    G = sp.coo_matrix(G)
    Fx = sp.csc_matrix((G.data, (G.row, cols[G.col])), shape=(F0.size, nvar))
    return _Cone(kind, F0, Fx, k)


def _conic_solve(c: NDArray[np.float64], cones: list[_Cone], tol: float = SOLVER_TOL
                 ) -> tuple[str, NDArray[np.float64] | None, list[NDArray[np.float64]]]:
    """``min c'x`` s.t. every cone; returns the status, ``x`` and the multipliers.

    The multipliers ``Z_j`` (matrices for PSD cones) satisfy ``c = sum_j Fx_j^T z_j`` at
    optimality, so ``c'x - sum_j <Z_j, S_j(x)>`` is a constant: the Lagrangian used
    by the certificate. The tight tolerance is loosened if the solver stalls.
    """
    import clarabel
    import scipy.sparse as sp

    nvar = c.size
    A = -sp.vstack([k.Fx for k in cones]).tocsc()
    b = np.concatenate([k.F0 for k in cones])
    make = {"eq": clarabel.ZeroConeT, "nonneg": clarabel.NonnegativeConeT, "soc": clarabel.SecondOrderConeT,
            "psd": clarabel.PSDTriangleConeT}
    kcones = [make[k.kind](k.k if k.kind == "psd" else k.F0.size) for k in cones]
    P = sp.csc_matrix((nvar, nvar))
    status, sol = "solver_error", None
    for t in (tol, 1e-8, 1e-7):
        st = clarabel.DefaultSettings()
        st.verbose = False
        st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = t
        st.tol_ktratio = min(1e-6, t)
        st.max_iter = 300
        sol = clarabel.DefaultSolver(P, np.asarray(c, dtype=float), A, b, kcones, st).solve()
        status = _STATUS.get(str(sol.status), "solver_error")
        if status in _OK or status in _INFEASIBLE:
            break
    if status not in _OK or sol is None:
        return status, None, []
    z = np.asarray(sol.z, dtype=float)
    duals, off = [], 0
    for k in cones:
        zk = z[off: off + k.F0.size]
        off += k.F0.size
        duals.append(_smat(zk, k.k) if k.kind == "psd" else zk)
    return status, np.asarray(sol.x, dtype=float), duals


@dataclass
class _KYPSolution:
    status: str
    phi: NDArray[np.float64] | None
    gamma: float
    Q2: Matrix | None


def _lyapunov_terms(A: Matrix, E: NDArray[np.float64]) -> NDArray[np.float64]:
    """``A E_k + E_k A^T`` for a stack of symmetric ``E_k``."""
    AE = np.einsum("ij,kjl->kil", A, E)
    return AE + np.swapaxes(AE, 1, 2)


def _solve_kyp(ch1: _Channel, ch2: _Channel, osp: float = 0.0) -> _KYPSolution:
    """min gamma s.t. the dual bounded-real LMI (z1) and the dual positive-real LMI (z2).

    Variables ``x = [gamma; phi; Q1 (upper triangle); Q2 (upper triangle)]``. With
    ``osp > 0`` the positive-real part is tightened to output-strict passivity,
    ``[[A Q2 + Q2 A^T, B2], [B2^T, -I/osp]] <= 0`` (``T + T^H >= osp T T^H``).
    """
    p = ch1.Bt.shape[0]
    q2, q3 = ch1.B0.shape[1], ch1.C.shape[0]
    N1, N2 = ch1.order, ch2.order
    E1, E2 = _symmetric_basis(N1), _symmetric_basis(N2)
    o1 = 1 + p
    o2 = o1 + E1.shape[0]
    nvar = o2 + E2.shape[0]
    gcol, pcols = [0], np.arange(1, 1 + p)
    c1cols, c2cols = np.arange(o1, o2), np.arange(o2, nvar)
    cones = []
    # -L1 >= 0, L1 = [[A Q1 + Q1 A^T, B1, Q1 C^T], [B1^T, -g I, D1^T], [C Q1, D1, -g I]].
    K = N1 + q2 + q3
    sb, sd = slice(N1, N1 + q2), slice(N1 + q2, K)

    def frame(n: int) -> NDArray[np.float64]:
        return np.zeros((n, K, K))

    S0 = np.zeros((K, K))
    S0[:N1, sb], S0[sb, :N1] = ch1.B0, ch1.B0.T
    S0[sd, sb], S0[sb, sd] = ch1.D0, ch1.D0.T
    Sg = frame(1)
    Sg[0, sb, sb] = -np.eye(q2)
    Sg[0, sd, sd] = -np.eye(q3)
    Sp = frame(p)
    Sp[:, :N1, sb], Sp[:, sb, :N1] = ch1.Bt, np.swapaxes(ch1.Bt, 1, 2)
    Sp[:, sd, sb], Sp[:, sb, sd] = ch1.Dt, np.swapaxes(ch1.Dt, 1, 2)
    Sq = frame(E1.shape[0])
    Sq[:, :N1, :N1] = _lyapunov_terms(ch1.A, E1)
    ECt = E1 @ ch1.C.T
    Sq[:, :N1, sd], Sq[:, sd, :N1] = ECt, np.swapaxes(ECt, 1, 2)
    cones.append(_cone("psd", -S0, -np.concatenate([Sg, Sp, Sq]), np.r_[gcol, pcols, c1cols], nvar))
    if N2:
        # Q2 C^T - B2(phi) = 0  (the positive-real LMI with D + D^T = 0).
        cones.append(_cone("eq", -ch2.B0, np.concatenate([-ch2.Bt, E2 @ ch2.C.T]), np.r_[pcols, c2cols], nvar))
        L2 = _lyapunov_terms(ch2.A, E2)
        V = _dc_face(ch2)
        W = np.eye(N2) if V is None else sla.null_space(V.T)
        if V is not None:
            cones.append(_cone("eq", np.zeros((N2, V.shape[1])), L2 @ V, c2cols, nvar))
        if W.shape[1]:
            L2w = np.einsum("ia,kij,jb->kab", W, L2, W)
            if osp > 0:
                kw = W.shape[1]
                WB0, WBt = W.T @ ch2.B0, np.einsum("ia,kiq->kaq", W, ch2.Bt)
                T0 = np.block([[np.zeros((kw, kw)), WB0], [WB0.T, -np.eye(q2) / osp]])
                Tp = np.zeros((p, kw + q2, kw + q2))
                Tp[:, :kw, kw:], Tp[:, kw:, :kw] = WBt, np.swapaxes(WBt, 1, 2)
                Tq = np.zeros((E2.shape[0], kw + q2, kw + q2))
                Tq[:, :kw, :kw] = L2w
                cones.append(_cone("psd", -T0, -np.concatenate([Tp, Tq]), np.r_[pcols, c2cols], nvar))
            else:
                cones.append(_cone("psd", np.zeros(L2w.shape[1:]), -L2w, c2cols, nvar))
    c = np.zeros(nvar)
    c[0] = 1.0
    status, x, _ = _conic_solve(c, cones)
    if x is None:
        return _KYPSolution(status, None, np.nan, None)
    Q2 = np.tensordot(x[o2:], E2, 1) if N2 else None
    return _KYPSolution(status, x[1:1 + p], float(x[0]), Q2)


def _dc_null(ch2: _Channel) -> Matrix | None:
    """Orthonormal ``U`` with ``(T(0) + T(0)^T) U = 0`` for every gain, or ``None``.

    The velocity admittance of a mechanical joint vanishes at DC whatever the
    feed-forward: ``T_z2w2(0) = 0``. The test is relative to the size of the
    Hermitian part elsewhere on the axis.
    """
    M0, Mt = ch2.response(0.0)
    H = np.vstack([(M0 + M0.T).real] + [(M + M.T).real for M in Mt])
    ref = 0.0
    for w in _frequency_grid(ch2, ch2, 9):
        N0, Nt = ch2.response(w)
        ref = max(ref, float(np.abs(N0 + N0.conj().T).max()),
                  float(np.abs(Nt + np.conj(np.swapaxes(Nt, 1, 2))).max(initial=0.0)))
    if ref == 0.0:
        return None
    # Rounding in -C A^{-1} B scales with its factors, not with the result (dense coordinates: 1e-10 of them).
    AiB = np.linalg.solve(ch2.A, np.concatenate([ch2.B0[None], ch2.Bt]).transpose(1, 0, 2).reshape(ch2.order, -1))
    ref = max(ref, float(np.linalg.norm(ch2.C, 2) * np.abs(AiB).max(initial=0.0)))
    _, s, Vt = np.linalg.svd(H)
    U = Vt[int(np.sum(s > 1e-9 * ref)):].T
    return U if U.shape[1] else None


def _dc_face(ch2: _Channel) -> Matrix | None:
    """Directions ``V`` with ``(A Q2 + Q2 A^T) V = 0`` at every feasible point, or ``None``.

    If ``(T(0) + T(0)^T) u = 0`` for every gain (:func:`_dc_null`), the identity
    ``T + T^H = C X (-(A Q2 + Q2 A^T)) X^H C^T`` at ``omega = 0`` and
    ``-(A Q2 + Q2 A^T) >= 0`` force ``(A Q2 + Q2 A^T) X(0)^T C^T u = 0``. The LMI
    then has no interior, which interior-point solvers do not tolerate (they
    return gains that violate passivity near DC); imposing the face as an
    equality and the inequality on its complement (facial reduction) restores
    an interior without changing the feasible set.
    """
    U = _dc_null(ch2)
    if U is None:
        return None
    return sla.orth(-np.linalg.solve(ch2.A.T, ch2.C.T) @ U)


def _dc_blocks(ch2: _Channel) -> list[_Block]:
    """Exact necessary conditions of passivity at omega -> 0 on the structural null space ``U``.

    With ``T(s) = G0 + G1 s + G2 s^2 + ...``, ``G_k = -C A^{-(k+1)} B`` and
    ``(G0 + G0^T) U = 0``: on ``U`` the Hermitian part is
    ``j omega U^T (G1 - G1^T) U - omega^2 U^T (G2 + G2^T) U + ...`` (the coupling to
    the complement only enters at order ``omega^2``, with the sign of a Schur
    complement), so ``U^T G1 U`` must be symmetric and ``-U^T (G2 + G2^T) U >= 0``.
    """
    U = _dc_null(ch2)
    if U is None:
        return []
    p = ch2.Bt.shape[0]
    X1 = np.linalg.solve(ch2.A.T, ch2.C.T).T  # C A^{-1}
    X2 = np.linalg.solve(ch2.A.T, X1.T).T     # C A^{-2}
    X3 = np.linalg.solve(ch2.A.T, X2.T).T     # C A^{-3}
    G1_0, G1_t = -U.T @ X2 @ ch2.B0 @ U, -np.einsum("ar,rj,ijq,qb->iab", U.T, X2, ch2.Bt, U)
    G2_0, G2_t = -U.T @ X3 @ ch2.B0 @ U, -np.einsum("ar,rj,ijq,qb->iab", U.T, X3, ch2.Bt, U)
    blocks = []
    k = U.shape[1]
    if k > 1:
        iu = np.triu_indices(k, 1)
        sk0 = (G1_0 - G1_0.T)[iu]
        blocks.append(_Block(sk0, np.zeros_like(sk0), _stack([(M - M.T)[iu] for M in G1_t], p, sk0.shape), "eq",
                             "G1 symmetric at DC"))
    H0, Ht = -(G2_0 + G2_0.T), -(G2_t + np.swapaxes(G2_t, 1, 2))
    blocks.append(_hermitian_part_blocks(H0, Ht, H0, Ht, True, 0.0, "passivity@0+"))
    return blocks


@dataclass(frozen=True)
class _Split:
    """``T_z2w2`` for the passivity constraints: below ``wc`` through ``-wc^2 S(s)``, above it ``T`` itself.

    With ``T(s) = T(0) + s G1 + s^2 S(s)``, ``G1 = -C A^{-2} B``,
    ``S(s) = C A^{-2} (sI - A)^{-1} B``: if ``T(0) + T(0)^T = 0`` for every gain
    (the velocity admittance vanishes at DC) and ``G1`` is symmetric (an equality
    of :func:`_dc_blocks`), then ``T + T^H = -omega^2 (S + S^H)`` exactly. Below
    the crossover ``wc`` (the geometric mean of the pole magnitudes) the
    constraint is imposed on ``-(wc^2) S``: near DC the terms of ``T + T^H`` are of
    order one and their sum of order ``omega^2`` (the sampled constraint is then
    rounding noise, and cuts accumulate towards ``omega = 0``), while those of
    ``S + S^H`` do not cancel. Above ``wc`` the original is better conditioned
    (there ``S + S^H`` cancels to order ``omega^{-4}``). The factor ``wc^2`` makes
    the Hermitian part continuous at ``wc``.
    """

    plain: _Channel
    low: _Channel
    wc: float

    @property
    def A(self) -> Matrix:
        return self.plain.A

    def _pick(self, w: float) -> _Channel:
        return self.low if w < self.wc else self.plain

    def response(self, w: float) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        return self._pick(w).response(w)

    def values(self, ws: NDArray[np.float64], phi: NDArray[np.float64]) -> NDArray[np.complex128]:
        ws = np.asarray(ws, dtype=float)
        out = self.plain.values(ws, phi)
        lo = ws < self.wc
        if lo.any():
            out[lo] = self.low.values(ws[lo], phi)
        return out


def _reduced(ch2: _Channel) -> _Channel | _Split:
    """The channel for passivity constraints (:class:`_Split`), or ``ch2`` when ``T_z2w2(0) = 0`` is not structural."""
    U = _dc_null(ch2)
    if U is None or U.shape[1] < ch2.C.shape[0]:
        return ch2
    mag = np.abs(np.linalg.eigvals(ch2.A))
    mag = mag[mag > 0]
    wc = float(np.sqrt(mag.min() * mag.max())) if mag.size else 1.0
    X = np.linalg.solve(ch2.A.T, np.linalg.solve(ch2.A.T, ch2.C.T)).T  # C A^{-2}
    low = _Channel(ch2.A, -wc**2 * X, ch2.B0, ch2.Bt, np.zeros_like(ch2.D0), np.zeros_like(ch2.Dt))
    return _Split(ch2, low, wc)


def _best_margin_kyp(ch2: _Channel) -> tuple[float, NDArray[np.float64] | None]:
    """``max_phi min_omega lambda_min(T + T^H)`` by the exact (dual) KYP lemma.

    ``T - (mu/2) I`` is positive real iff
    ``[[AQ + QA^T, B - QC^T], [B^T - CQ, mu I]] <= 0``; ``mu <= 0`` because ``T`` is strictly proper.
    Variables ``x = [mu; phi; Q (upper triangle)]``.
    """
    p = ch2.Bt.shape[0]
    q2, N2 = ch2.B0.shape[1], ch2.order
    E = _symmetric_basis(N2)
    nvar = 1 + p + E.shape[0]
    K = N2 + q2
    S0 = np.zeros((K, K))
    S0[:N2, N2:], S0[N2:, :N2] = ch2.B0, ch2.B0.T
    Sm = np.zeros((1, K, K))
    Sm[0, N2:, N2:] = np.eye(q2)
    Sp = np.zeros((p, K, K))
    Sp[:, :N2, N2:], Sp[:, N2:, :N2] = ch2.Bt, np.swapaxes(ch2.Bt, 1, 2)
    Sq = np.zeros((E.shape[0], K, K))
    Sq[:, :N2, :N2] = _lyapunov_terms(ch2.A, E)
    ECt = E @ ch2.C.T
    Sq[:, :N2, N2:], Sq[:, N2:, :N2] = -ECt, -np.swapaxes(ECt, 1, 2)
    cone = _cone("psd", -S0, -np.concatenate([Sm, Sp, Sq]), np.arange(nvar), nvar)
    c = np.zeros(nvar)
    c[0] = -1.0
    status, x, _ = _conic_solve(c, [cone], 1e-9)
    if x is None:
        return -np.inf, None
    return float(x[0]), x[1:1 + p]


def _project_equality(ch2: _Channel, phi: NDArray[np.float64], Q2: Matrix) -> NDArray[np.float64]:
    """Smallest change of ``(Q2, phi)`` that makes ``Q2 C^T = B(phi)`` hold exactly; returns the new ``phi``."""
    N = ch2.order
    Q2 = (Q2 + Q2.T) / 2
    r = Q2 @ ch2.C.T - ch2.B0 - np.tensordot(phi, ch2.Bt, 1)
    iu = np.triu_indices(N)
    cols = []
    for a, b in zip(*iu):
        E = np.zeros((N, N))
        E[a, b] = E[b, a] = 1.0
        cols.append((E @ ch2.C.T).ravel())
    cols.extend((-ch2.Bt[i]).ravel() for i in range(ch2.Bt.shape[0]))
    J = np.array(cols).T
    delta = -np.linalg.lstsq(J, r.ravel(), rcond=None)[0]
    return phi + delta[len(iu[0]):]


# --------------------------------------------------------------------------------------------
# Frequency-sampled programs: cutting-plane iterates and the dual certificate.
# --------------------------------------------------------------------------------------------


def _embed(M: NDArray[Any], real: bool) -> NDArray[np.float64]:
    """Real representation of a complex matrix: ``[[Re, -Im], [Im, Re]]`` (or ``Re`` at a real point)."""
    if real:
        return M.real
    return np.block([[M.real, -M.imag], [M.imag, M.real]])


@dataclass
class _Block:
    """An affine function of ``x = [t; phi]`` with values in a cone: ``S0 + t St + sum_i phi_i Sphi[i]``.

    ``kind`` is ``"psd"`` (symmetric matrix >= 0), ``"soc"`` (vector ``[s0; s]``
    with ``s0 >= ||s||``), ``"nonneg"`` (vector >= 0) or ``"eq"`` (vector = 0).
    """

    S0: NDArray[np.float64]
    St: NDArray[np.float64]
    Sphi: NDArray[np.float64]  # (p,) + S0.shape
    kind: str
    tag: str
    #: For an equality: the rounding error allowed in it by the certificate (``|S| <= allowance``).
    allowance: float = 0.0


def _stack(arrs: list[NDArray[np.float64]], p: int, shape: tuple[int, ...]) -> NDArray[np.float64]:
    return np.array(arrs, dtype=float).reshape((p,) + shape)


def _norm_block(ch1: _Channel, w: float) -> _Block:
    """``||T_z1w2(j w; phi)|| <= t``: a second-order cone for one input, else an LMI."""
    M0, Mt = ch1.response(w)
    real, p, tag = w == 0.0 or np.isinf(w), Mt.shape[0], f"norm@{w:.6g}"
    if M0.shape[1] == 1:
        def vec(M: NDArray[Any]) -> NDArray[np.float64]:
            return M.real.ravel() if real else np.r_[M.real.ravel(), M.imag.ravel()]
        v0 = np.r_[0.0, vec(M0)]
        vt = np.zeros_like(v0)
        vt[0] = 1.0
        return _Block(v0, vt, _stack([np.r_[0.0, vec(M)] for M in Mt], p, v0.shape), "soc", tag)
    E0 = _embed(M0, real)
    r, c = E0.shape
    Z = np.zeros

    def blk(E: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.block([[Z((r, r)), E], [E.T, Z((c, c))]])

    return _Block(blk(E0), np.eye(r + c), _stack([blk(_embed(M, real)) for M in Mt], p, (r + c, r + c)), "psd", tag)


def _hermitian_part_blocks(H0: NDArray[Any], Ht: NDArray[Any], T0: NDArray[Any], Tt: NDArray[Any], real: bool,
                           osp: float, tag: str) -> _Block:
    """``H >= 0`` (or ``H >= eps T T^H``, as ``[[H, T], [T^H, I/eps]] >= 0``) for Hermitian ``H(phi)``."""
    p, q = Ht.shape[0], H0.shape[0]
    if q == 1:
        h = lambda H: np.array([[H[0, 0].real]])  # noqa: E731
        tt = lambda T: T.real if real else np.hstack([T.real, T.imag])  # noqa: E731
    else:
        h = lambda H: _embed(H, real)  # noqa: E731
        tt = lambda T: _embed(T, real)  # noqa: E731
    if osp <= 0:
        if q == 1:
            return _Block(h(H0).ravel(), np.zeros(1), _stack([h(H).ravel() for H in Ht], p, (1,)), "nonneg", tag)
        S0 = h(H0)
        return _Block(S0, np.zeros_like(S0), _stack([h(H) for H in Ht], p, S0.shape), "psd", tag)
    # [[H, sqrt(eps) T], [sqrt(eps) T^H, I]] >= 0  <=>  H >= eps T T^H; H scaled to unit size.
    a0, b0 = h(H0), tt(T0)
    hs = max(float(np.abs(a0).max(initial=0.0)), float(np.abs(Ht).max(initial=0.0)), np.finfo(float).tiny)
    g = np.sqrt(osp / hs)
    k, c = b0.shape
    S0 = np.block([[a0 / hs, g * b0], [g * b0.T, np.eye(c)]])
    Sphi = _stack([np.block([[h(H) / hs, g * tt(T)], [g * tt(T).T, np.zeros((c, c))]]) for H, T in zip(Ht, Tt)],
                  p, S0.shape)
    return _Block(S0, np.zeros_like(S0), Sphi, "psd", tag)


def _passivity_block(ch2: _Channel | _Split, w: float, osp: float) -> _Block:
    """``T_z2w2(j w) + T_z2w2(j w)^H >= 0`` (optionally output-strict, index ``osp``)."""
    M0, Mt = ch2.response(w)
    H0 = M0 + M0.conj().T
    Ht = Mt + np.conj(np.swapaxes(Mt, 1, 2))
    return _hermitian_part_blocks(H0, Ht, M0, Mt, w == 0.0, osp, f"passivity@{w:.6g}")


def _asymptotic_blocks(ch2: _Channel, osp: float) -> list[_Block]:
    """Exact necessary conditions of passivity at omega -> infinity (``T`` strictly proper).

    ``omega He T(j omega) -> -j (CB - (CB)^T)`` forces ``CB`` symmetric; then
    ``omega^2 He T(j omega) -> -(CAB + (CAB)^T)`` must be positive semidefinite
    (with OSP tightening: ``-(CAB + (CAB)^T) >= eps CB (CB)^T``).
    """
    C, A = ch2.C, ch2.A
    q2, p = C.shape[0], ch2.Bt.shape[0]
    CB0, CBt = C @ ch2.B0, np.einsum("rj,ijq->irq", C, ch2.Bt)
    CAB0, CABt = C @ A @ ch2.B0, np.einsum("rj,ijq->irq", C @ A, ch2.Bt)
    blocks = []
    if q2 > 1:
        iu = np.triu_indices(q2, 1)
        sk0 = (CB0 - CB0.T)[iu]
        blocks.append(_Block(sk0, np.zeros_like(sk0), _stack([(M - M.T)[iu] for M in CBt], p, sk0.shape), "eq",
                             "CB symmetric"))
    H0, Ht = -(CAB0 + CAB0.T), -(CABt + np.swapaxes(CABt, 1, 2))
    blocks.append(_hermitian_part_blocks(H0, Ht, CB0, CBt, True, osp, "passivity@inf"))
    return blocks


def _size(block: _Block) -> float:
    return max(float(np.abs(block.S0).max(initial=0.0)), float(np.abs(block.Sphi).max(initial=0.0)))


def _cone_slack(kind: str, S: NDArray[np.float64]) -> float:
    """How far inside its cone ``S`` is (negative: outside)."""
    if kind == "psd":
        return float(np.linalg.eigvalsh((S + S.T) / 2)[0])
    if kind == "soc":
        return float(S[0] - np.linalg.norm(S[1:]))
    if kind == "nonneg":
        return float(S.min())
    return -float(np.abs(S).max(initial=0.0))


def _prepare_passivity(blocks: list[_Block]) -> tuple[list[_Block], float, str, float]:
    """Drop the blocks that do not depend on the variables and scale the others to unit size.

    A block is constant when its variable part is at rounding level against the
    largest block of the family (``T_z2w2(0) = 0`` for every gain in the
    paper's example: velocity over force vanishes at DC). A constant block that
    is not in its cone makes (14) infeasible; the worst such slack and its tag
    are returned (``inf`` and ``""`` otherwise), with the reference size.
    """
    ref = max((_size(b) for b in blocks), default=0.0)
    kept, worst, where = [], np.inf, ""
    for b in blocks:
        if float(np.abs(b.Sphi).max(initial=0.0)) <= 1e-12 * ref:
            slack = _cone_slack(b.kind, b.S0)
            if slack < worst:
                worst, where = slack, b.tag
            continue
        c = 1.0 / _size(b)
        kept.append(_Block(b.S0 * c, b.St * c, b.Sphi * c, b.kind, b.tag))
    return kept, worst, where, ref


@dataclass
class _SampledSolution:
    status: str
    t: float
    phi: NDArray[np.float64] | None
    duals: list[NDArray[np.float64] | None]


def _solve_sampled(blocks: list[_Block], pphi: int, bound_t: bool = False, tol: float = SOLVER_TOL
                   ) -> _SampledSolution:
    """min t over x = [t; phi] s.t. every block in its cone (``bound_t``: also ``t >= 0``)."""
    nvar = 1 + pphi
    cols = np.arange(nvar)
    cones = [_cone(b.kind, b.S0, np.concatenate([b.St[None], b.Sphi]), cols, nvar) for b in blocks]
    if bound_t:
        cones.append(_cone("nonneg", np.zeros(1), np.ones((1, 1)), [0], nvar))
    c = np.zeros(nvar)
    c[0] = 1.0
    status, x, duals = _conic_solve(c, cones, tol)
    if x is None:
        return _SampledSolution(status, np.nan, None, [None] * len(blocks))
    return _SampledSolution(status, float(x[0]), x[1:], list(duals[: len(blocks)]))


def _project_cone(kind: str, Z: NDArray[np.float64]) -> NDArray[np.float64]:
    """Euclidean projection onto the (self-dual) cone of ``kind``."""
    if kind == "psd":
        Z = (Z + Z.T) / 2
        ev, V = np.linalg.eigh(Z)
        return (V * np.maximum(ev, 0.0)) @ V.T
    if kind == "soc":
        z0, z = Z[0], Z[1:]
        nz = float(np.linalg.norm(z))
        if nz <= z0:
            return Z.copy()
        if nz <= -z0:
            return np.zeros_like(Z)
        a = (z0 + nz) / 2
        return np.r_[a, a * z / nz]
    if kind == "nonneg":
        return np.maximum(Z, 0.0)
    return np.asarray(Z, dtype=float)


def _correction_directions(kind: str, Z: NDArray[np.float64], tiny: float) -> list[NDArray[np.float64]]:
    """Directions in which a multiplier may move and (for a small step) stay in its cone."""
    if kind == "psd":
        ev, V = np.linalg.eigh(Z)
        Vk = V[:, ev > tiny]
        out = []
        for a in range(Vk.shape[1]):
            for c in range(a, Vk.shape[1]):
                E = np.outer(Vk[:, a], Vk[:, c])
                out.append(E + E.T if a != c else E)
        return out
    if kind == "nonneg":
        idx = np.flatnonzero(Z > tiny)
    elif kind == "soc":
        idx = np.arange(Z.size) if Z[0] > tiny else np.zeros(0, dtype=int)
    else:
        idx = np.arange(Z.size)
    out = []
    for i in idx:
        E = np.zeros(Z.shape)
        E.flat[i] = 1.0
        out.append(E)
    return out


def _dual_residual(blocks: list[_Block], Zs: list[NDArray[np.float64]], pphi: int) -> NDArray[np.float64]:
    """``[l_t; l_phi]``: the coefficients of ``t`` and ``phi`` in the Lagrangian (zero at dual feasibility)."""
    res = np.zeros(1 + pphi)
    res[0] = 1.0
    for b, Z in zip(blocks, Zs):
        res[0] -= float(np.sum(Z * b.St))
        res[1:] -= np.tensordot(b.Sphi, Z, Z.ndim)
    return res


def _refine_duals(blocks: list[_Block], duals: list[Any], pphi: int, weights: NDArray[np.float64],
                  rounds: int = 3) -> list[NDArray[np.float64]]:
    """Multipliers with (nearly) zero residual in the dual equations, still exactly in their cones.

    The solver's multipliers satisfy the dual equations (``l_t = 0``,
    ``l_phi = 0``) only to its tolerance. The least-norm correction that zeroes
    the residual is sought along directions that keep each multiplier in its
    cone for a small step (the range of a PSD multiplier, the positive entries of
    a nonnegative one, anything for an equality), then the result is projected
    onto the cones again. Any multipliers in the cones give a valid bound in
    :func:`_dual_bound`; this only tightens it. ``weights`` scale the residual
    entries by what they cost in the bound.
    """
    Zs = [_project_cone(b.kind, np.asarray(Z, dtype=float)) for b, Z in zip(blocks, duals)]
    lam = max((float(np.abs(Z).max(initial=0.0)) for b, Z in zip(blocks, Zs) if b.kind != "eq"), default=0.0)
    for _ in range(rounds):
        res = weights * _dual_residual(blocks, Zs, pphi)
        cols, where = [], []
        for j, (b, Z) in enumerate(zip(blocks, Zs)):
            for E in _correction_directions(b.kind, Z, 1e-9 * max(lam, 1e-300)):
                cols.append(-np.r_[np.sum(E * b.St), np.tensordot(b.Sphi, E, E.ndim)])
                where.append((j, E))
        if not cols:
            break
        delta = -np.linalg.lstsq(weights[:, None] * np.array(cols).T, res, rcond=None)[0]
        new = [Z.copy() for Z in Zs]
        for d, (j, E) in zip(delta, where):
            new[j] += d * E
        new = [_project_cone(b.kind, Z) for b, Z in zip(blocks, new)]
        if np.linalg.norm(weights * _dual_residual(blocks, new, pphi)) >= np.linalg.norm(res):
            break
        Zs = new
    return Zs


def _dual_bound(blocks: list[_Block], duals: list[Any], phi_hat: NDArray[np.float64], gamma_hat: float,
                norm_freqs: list[float], ch1: _Channel) -> float:
    """A valid lower bound on (14) from any multipliers of the sampled relaxation (weak duality).

    With ``Z_j`` the multipliers, in their (self-dual) cones or free for the
    equalities, ``L(t, phi) = t - sum_j <Z_j, S_j(t, phi)>`` is an affine minorant of
    ``t`` on the feasible set of (14) (each term is >= 0 there, or = 0):
    ``p* >= l0 + l_t t* + l_phi . phi*``. The optimum ``(t*, phi*)`` satisfies
    ``0 <= t* <= gamma_hat`` and ``||T1(j w_k; phi*) - T1(j w_k; phi_hat)||_F <= 2 sqrt(r) gamma_hat``
    at every sampled frequency, which bounds ``||phi* - phi_hat||`` through the
    smallest singular value of the sampled map; the residual ``l_phi`` is charged
    against that radius.
    """
    pphi = phi_hat.size
    if any(Z is None for Z in duals):
        return -np.inf
    radius = 0.0
    if pphi:
        rows = []
        for w in norm_freqs:
            _, Mt = ch1.response(w)
            flat = Mt.reshape(pphi, -1)
            rows.extend([flat.real.T] if w == 0.0 or np.isinf(w) else [flat.real.T, flat.imag.T])
        if not rows:
            return -np.inf
        s = np.linalg.svd(np.vstack(rows), compute_uv=False)
        if s.size < pphi or s[-1] <= 1e-12 * max(s[0], 1e-300):
            return -np.inf  # the sampled map does not pin down phi: no finite radius
        r = min(ch1.C.shape[0], ch1.B0.shape[1])
        radius = 2.0 * gamma_hat * np.sqrt(r * len(norm_freqs)) / s[-1]
    weights = np.r_[gamma_hat, np.full(pphi, max(radius, 1.0))]
    Zs = _refine_duals(blocks, duals, pphi, weights)
    # An equality may be off by its allowance at the optimum: |<Z, S>| <= allowance * |Z|_1.
    l0 = -sum(float(np.sum(Z * b.S0)) + b.allowance * float(np.abs(Z).sum()) for b, Z in zip(blocks, Zs))
    res = _dual_residual(blocks, Zs, pphi)
    lt, lphi = float(res[0]), res[1:]
    return float(l0 + min(0.0, lt * gamma_hat) + lphi @ phi_hat - np.linalg.norm(lphi) * radius)


# --------------------------------------------------------------------------------------------
# Frequencies, exact evaluation, certificate.
# --------------------------------------------------------------------------------------------


def _frequency_grid(ch1: _Channel | _Split, ch2: _Channel | _Split, num: int) -> NDArray[np.float64]:
    ev = np.concatenate([np.linalg.eigvals(ch1.A), np.linalg.eigvals(ch2.A)])
    mag = np.abs(ev[np.abs(ev) > 0]) if ev.size else np.ones(1)
    if mag.size == 0:
        mag = np.ones(1)
    return np.logspace(np.log10(mag.min()) - 2, np.log10(mag.max()) + 2, num)


def _local_extrema(f: Any, grid: NDArray[np.float64], maximize: bool, keep: Any) -> list[float]:
    """Grid local extrema of ``f`` (vectorized over frequencies) that pass ``keep``, refined by zooming.

    Each extremum is bracketed by its grid neighbours and refined by three rounds
    of a 17-point log-spaced sub-grid around the best point (the bracket shrinks
    eightfold per round).
    """
    vals = f(grid)
    sgn = 1.0 if maximize else -1.0
    out = []
    for i in range(len(grid)):
        left = vals[i - 1] if i > 0 else -np.inf * sgn
        right = vals[i + 1] if i + 1 < len(grid) else -np.inf * sgn
        if not (sgn * vals[i] >= sgn * left and sgn * vals[i] >= sgn * right and keep(vals[i])):
            continue
        lo, hi = np.log(grid[max(i - 1, 0)]), np.log(grid[min(i + 1, len(grid) - 1)])
        best = np.log(grid[i])
        for _ in range(3):
            u = np.linspace(lo, hi, 17)
            v = sgn * f(np.exp(u))
            k = int(np.argmax(v))
            best = u[k]
            step = u[1] - u[0]
            lo, hi = u[max(k - 1, 0)], u[min(k + 1, 16)]
            if step == 0:
                break
        out.append(float(np.exp(best)))
    return out


def _distinct(freqs: list[float], rtol: float = 1e-9) -> list[float]:
    """Sorted nonnegative frequencies (``inf`` allowed), merging those equal to ``rtol``."""
    out: list[float] = []
    for w in sorted(abs(float(w)) for w in freqs if not np.isnan(w)):
        if not out or (np.isinf(w) and not np.isinf(out[-1])) or w - out[-1] > rtol * w:
            out.append(w)
    return out


@dataclass
class _Evaluation:
    theta: NDArray[np.float64]
    Fd: Matrix
    Fw2: Matrix
    hinf: float
    peak: float
    passivity: Any


def _evaluate(problem: AdmittanceProblem, F: Matrix, theta: NDArray[np.float64]) -> _Evaluation:
    from .analysis import hinf_norm, passivity  # local: analysis imports nothing from here

    P = problem.plant
    Fd, Fw2 = _gains(theta, problem.nd, P.m, P.q2)
    T1, T2 = nominal_maps(problem, F, Fd, Fw2)
    h, wpk = hinf_norm(T1)
    return _Evaluation(theta, Fd, Fw2, float(h), float(wpk), passivity(T2))


def _model_matching_bound(problem: AdmittanceProblem, F: Matrix, freqs: list[float]) -> float:
    """``max_w ||(I - P_H1(jw)) G1(jw)||_2``: exact optimum of the relaxation with V(jw) unstructured."""
    P, Dm = problem.plant, problem.desired
    n, m, q2 = P.n, P.m, P.q2
    ws = np.array([w for w in freqs if np.isfinite(w)], dtype=float)
    if ws.size == 0:
        return 0.0
    Af, Cf = P.A + P.B3 @ F, P.C1 + P.D13 @ F
    s = 1j * ws[:, None, None] * np.eye(n)
    X = np.linalg.solve(s - Af, np.broadcast_to(np.hstack([P.B2, P.B3]).astype(complex), (ws.size, n, q2 + m)))
    sd = 1j * ws[:, None, None] * np.eye(problem.nd)
    Xd = np.linalg.solve(sd - Dm.Ad, np.broadcast_to(Dm.Bd.astype(complex), (ws.size, problem.nd, q2)))
    G1 = Cf @ X[:, :, :q2] - problem.C1d @ Xd
    H1 = Cf @ X[:, :, q2:] + P.D13
    U = np.linalg.svd(H1, full_matrices=False)[0][:, :, :m]
    R = G1 - U @ (np.conj(np.swapaxes(U, 1, 2)) @ G1)
    return float(np.linalg.svd(R, compute_uv=False)[:, 0].max())


def _gain(ch: _Channel | _Split, phi: NDArray[np.float64]) -> Any:
    """``w -> sigma_max(T(j w))``, vectorized."""
    return lambda ws: np.linalg.svd(ch.values(ws, phi), compute_uv=False)[:, 0]


def _hermitian_min(ch: _Channel | _Split, phi: NDArray[np.float64]) -> Any:
    """``w -> lambda_min(T(j w) + T(j w)^H)``, vectorized."""
    def f(ws: NDArray[np.float64]) -> NDArray[np.float64]:
        T = ch.values(ws, phi)
        return np.linalg.eigvalsh(T + np.conj(np.swapaxes(T, 1, 2)))[:, 0]
    return f


#: A sampled constraint whose computed value at the returned (exactly feasible) gains is outside its cone by
#: more than this, relative to the size of its terms, is rounding noise (e.g. ``T + T^H`` near DC, where it
#: vanishes to second order and the terms cancel) and is left out of the relaxation.
NOISY_BLOCK = 1e-6
#: Every constraint kept in the certificate's relaxation is loosened by at least this, relative to its terms.
BLOCK_SLACK = 1e-10


def _rounding_safe(blocks: list[_Block], t_hat: float, phi_hat: NDArray[np.float64]) -> list[_Block]:
    """The certificate's constraints, made valid in floating point.

    Each block is a constraint that the optimum of (14) satisfies *in exact
    arithmetic*; its computed coefficients carry rounding errors, which near a
    structural zero of ``T_z2w2 + T_z2w2^H`` (DC) can be as large as the block
    itself. The returned gains ``(t_hat, phi_hat)`` are exactly feasible (exact
    norm and passivity tests), so the computed slack there measures that error:
    blocks that fail by more than ``NOISY_BLOCK`` of their size are dropped, and
    every other block is loosened by twice its measured violation (at least
    ``BLOCK_SLACK`` of its size). Equalities become two-sided inequalities of
    that width (charged in :func:`_dual_bound`). Dropping or loosening
    constraints only lowers the relaxation's value, so the bound stays valid.
    """
    out = []
    for b in blocks:
        S = b.S0 + t_hat * b.St + np.tensordot(phi_hat, b.Sphi, 1)
        mag = float(np.abs(b.S0).max(initial=0.0) + abs(t_hat) * np.abs(b.St).max(initial=0.0)
                    + np.abs(phi_hat) @ np.abs(b.Sphi).reshape(phi_hat.size, -1).max(axis=1, initial=0.0))
        if mag == 0.0:
            continue
        if b.kind == "eq":
            err = float(np.abs(S).max(initial=0.0))
            if err > NOISY_BLOCK * mag:
                continue
            # Kept as an equality (a thin two-sided slab is hard for interior-point solvers); its error
            # allowance is charged in the dual bound instead.
            out.append(_Block(b.S0, b.St, b.Sphi, "eq", b.tag, max(2.0 * err, BLOCK_SLACK * mag)))
            continue
        slack = _cone_slack(b.kind, S)
        if slack < -NOISY_BLOCK * mag:
            continue
        d = max(-2.0 * slack, BLOCK_SLACK * mag)
        if b.kind == "psd":
            S0 = b.S0 + d * np.eye(b.S0.shape[0])
        elif b.kind == "soc":
            S0 = b.S0 + d * np.eye(b.S0.size)[0]
        else:
            S0 = b.S0 + d
        out.append(_Block(S0, b.St, b.Sphi, b.kind, b.tag))
    return out


def _certify(problem: AdmittanceProblem, F: Matrix, ch1: _Channel, ch2: _Channel,
             phi_hat: NDArray[np.float64], ev: _Evaluation, extra_norm: list[float],
             extra_pass: list[float]) -> tuple[float, str]:
    """Certified lower bound on (14) and its source."""
    grid = _frequency_grid(ch1, ch2, 160)
    gamma_hat = ev.hinf
    pch = _reduced(ch2)
    l2 = _hermitian_min(pch, phi_hat)
    g1 = _gain(ch1, phi_hat)
    peaks = _local_extrema(g1, grid, True, lambda v: v >= (1 - 1e-2) * gamma_hat)
    # Cross-check of the exact norm: no sampled gain may exceed it.
    wk = np.array([*grid, *peaks])
    gk = g1(wk)
    if gk.max() > gamma_hat * (1 + 1e-7):
        k = int(np.argmax(gk))
        raise VerificationError(
            f"hinf_norm returned {gamma_hat:.12g} for T_z1w2 but sigma_max(T_z1w2(jw)) = {gk[k]:.12g} at "
            f"w = {wk[k]:.6g} rad/s: the exact norm missed the peak, so the design cannot be certified")
    scale2 = float(np.abs(l2(grid[::8])).max()) or 1.0
    valleys = _local_extrema(l2, grid, False, lambda v: v <= 1e-3 * scale2)
    coarse = list(np.logspace(np.log10(grid[0]), np.log10(grid[-1]), 12))
    # Neighbours of each active frequency make the relaxation insensitive to where exactly the
    # returned gains touch their constraints (flat extrema move with the gains).
    halo = [w * f for w in (*peaks, *valleys) for f in (1 - 1e-2, 1 - 1e-3, 1 + 1e-3, 1 + 1e-2)]
    norm_freqs = _distinct([0.0, np.inf, *peaks, *coarse, *extra_norm, ev.peak,
                            *[w * f for w in peaks for f in (1 - 1e-2, 1 - 1e-3, 1 + 1e-3, 1 + 1e-2)]])
    pass_freqs = [w for w in _distinct([0.0, *valleys, *coarse[::2], *extra_pass, ev.passivity.frequency, *halo])
                  if np.isfinite(w)]

    lb_mm = _model_matching_bound(problem, F, norm_freqs + list(grid))
    if lb_mm >= gamma_hat * (1 - 1e-10):
        return lb_mm, "model matching"  # already tight to rounding: the sampled relaxation cannot improve it
    blocks = [_norm_block(ch1, w) for w in norm_freqs]
    # On a split channel, omega = 0 duplicates the exact DC block (identical rows upset the solver).
    pblocks = ([_passivity_block(pch, w, 0.0) for w in pass_freqs if w > 0 or not isinstance(pch, _Split)]
               + _asymptotic_blocks(ch2, 0.0) + _dc_blocks(ch2))
    blocks = _rounding_safe(blocks + _prepare_passivity(pblocks)[0], gamma_hat, phi_hat)
    sol = _solve_sampled(blocks, phi_hat.size)
    lb_dual = -np.inf
    if sol.status in _OK:
        lb_dual = _dual_bound(blocks, sol.duals, phi_hat, gamma_hat, norm_freqs, ch1)
    if lb_dual > lb_mm:
        return lb_dual, "sampled relaxation (dual)"
    return lb_mm, "model matching"


# --------------------------------------------------------------------------------------------
# Public entry point.
# --------------------------------------------------------------------------------------------


def _validate(problem: AdmittanceProblem, F: ArrayLike, method: str) -> Matrix:
    if not isinstance(problem, AdmittanceProblem):
        raise InvalidInputError(f"problem must be an AdmittanceProblem; found {type(problem).__name__}")
    if method not in METHODS:
        raise InvalidInputError(f"method must be one of {', '.join(map(repr, METHODS))}; found {method!r}")
    P, Dm = problem.plant, problem.desired
    F = as_matrix("F", F, (P.m, P.n))
    ev = np.linalg.eigvals(P.A + P.B3 @ F)
    if ev.real.max() >= -1e-10 * max(1.0, float(np.abs(ev).max())):
        raise InvalidInputError(
            f"F must stabilize A + B3 F; its eigenvalue {ev[np.argmax(ev.real)]:.6g} is not in the open "
            "left half-plane. Pass the state-feedback gain of h2_design(problem).F")
    evd = np.linalg.eigvals(Dm.Ad)
    if evd.real.max() >= -1e-10 * max(1.0, float(np.abs(evd).max())):
        raise AssumptionError(
            f"Assumption 2 fails: Ad is not Hurwitz (eigenvalue {evd[np.argmax(evd.real)]:.6g}); (14) "
            "needs a stable desired admittance", "Assumption 2")
    return F


def _infeasible(margin: float, Fd: Matrix | None, Fw2: Matrix | None, detail: str) -> InfeasibleError:
    """The error for an infeasible passivity constraint, with ``margin``, ``Fd`` and ``Fw2`` attached.

    ``margin`` is ``min_w lambda_min(T_z2w2 + T_z2w2^H)`` of the best gains found
    (``Fd``, ``Fw2``; ``None`` when no gains were computed).
    """
    exc = InfeasibleError(
        f"no feed-forward gains (Fd, Fw2) make T_z2w2 passive: {detail}. The feed-forward acts only through "
        "B3; change the passivity output Cd, the actuation B3 or the feedback gain F")
    exc.margin = margin  # type: ignore[attr-defined]
    exc.Fd, exc.Fw2 = Fd, Fw2  # type: ignore[attr-defined]
    return exc


def feedforward_design(
    problem: AdmittanceProblem,
    F: ArrayLike,
    *,
    method: Literal["kyp", "cutting-plane", "auto"] = "auto",
    tol: float = 1e-7,
    max_iter: int = 60,
    split: bool = True,
) -> FeedforwardDesign:
    """Globally optimal feed-forward gains ``(F_d, F_w2)`` of problem (14), certified.

    Parameters
    ----------
    problem
        The design problem.
    F : (m, n) array
        Stabilizing state-feedback gain, normally ``h2_design(problem).F`` (13).
    method
        ``"kyp"``: one semidefinite program from the dual KYP lemma (exact, for
        small lifted orders); ``"cutting-plane"``: frequency-sampled programs with
        exact-test cuts (for large orders); ``"auto"`` (default) picks ``"kyp"``
        when the reduced lifted order is at most ``AUTO_KYP_MAX_STATES``.
    tol
        Relative optimality tolerance of the cutting-plane iteration.
    max_iter
        Largest number of cutting-plane iterations.
    split
        Solve independent blocks separately when the problem decouples in some
        orthogonal coordinates (:mod:`admittance.decomposition`; a chain of
        joints, for example). The assembled gains are verified on the complete
        loop, and the largest block lower bound certifies them.

    Returns
    -------
    FeedforwardDesign
        Gains, exact ``||T_z1w2||_inf``, certified lower bound, exact passivity verdict.

    Raises
    ------
    InvalidInputError
        ``F`` of the wrong shape or not stabilizing, unknown ``method``.
    AssumptionError
        ``Ad`` not Hurwitz (Assumption 2).
    InfeasibleError
        No gains make ``T_z2w2`` passive; ``exc.margin`` is the best achievable
        ``min_w lambda_min(T_z2w2 + T_z2w2^H)``.
    NumericalError
        The solver failed and the problem is not provably infeasible.
    VerificationError
        The returned gains fail the exact passivity test after restoration, or the
        certified lower bound exceeds the achieved norm beyond tolerance.

    Examples
    --------
    >>> from admittance.examples import paper
    >>> from admittance.nominal import h2_design
    >>> p = paper()
    >>> d = feedforward_design(p, h2_design(p).F)
    >>> round(d.hinf_z1w2, 6), d.passive, d.gap < 1e-5
    (3.9998, True, True)
    """
    from .freedrive import free_directions

    if isinstance(problem, AdmittanceProblem) and free_directions(problem.desired.Ad):
        # Remark 1, free drive: (14) on the problem with the desired model's drift removed.
        from .freedrive import free_drive_feedforward

        F = as_matrix("F", F, (problem.plant.m, problem.plant.n))
        return free_drive_feedforward(problem, F, method=method, tol=tol, max_iter=max_iter, split=split)
    F = _validate(problem, F, method)
    if split:
        from .decomposition import split_feedforward

        parts = split_feedforward(problem, F)
        if parts is not None:
            return _design_split(problem, F, parts, method, tol, max_iter)
    ch1, ch2 = _lift(problem, F)
    M = _whitening(ch1, ch2)
    ch1, ch2 = ch1.reparametrize(M), ch2.reparametrize(M)
    k1, k2 = _kyp_channel(ch1), _kyp_channel(ch2)
    auto = method == "auto"
    fallback = ""
    if auto:
        method = "kyp" if k1.order + k2.order <= AUTO_KYP_MAX_STATES else "cutting-plane"
    if method == "kyp":
        try:
            ev, phi, objective, tightened, note, iters = _design_kyp(problem, F, k1, k2, ch2, M)
        except NumericalError as exc:
            if not auto:
                raise
            # The conic solver failed on a feasible program (seen on URDF robots in mixed units, metres and
            # radians): the cutting-plane method needs no KYP certificate of its own and still certifies.
            fallback = f"{exc}; fell back to the cutting-plane method"
            method = "cutting-plane"
        extra_norm, extra_pass = [], []
        solver = "clarabel (KYP LMI)"
        if method == "kyp" and auto and not ev.passivity.passive:
            # The KYP optimum sits on the passivity boundary; where the solver's tolerance leaves it
            # marginally outside (seen near a zero of T_z2w2 at s = 0 in badly scaled coordinates) and
            # the restoration fails, the cutting-plane method, whose cuts are the exact test's own
            # violating frequencies, still reaches a certified, exactly passive answer.
            fallback = f"the KYP answer was not exactly passive ({note}); fell back to the cutting-plane method"
            method = "cutting-plane"
    if method == "cutting-plane":
        ev, phi, objective, tightened, note, iters, extra_norm, extra_pass = _design_cutting_plane(
            problem, F, ch1, ch2, M, tol, max_iter)
        solver = "clarabel (frequency cutting-plane)"
        if fallback:
            note = f"{fallback}; {note}" if note else fallback
    if not ev.passivity.passive:
        raise VerificationError(
            "the feed-forward gains fail the exact passivity test after restoration (margin "
            f"{ev.passivity.margin:.3g} at w = {ev.passivity.frequency:.6g} rad/s); {note}")
    lb, source = _certify(problem, F, ch1, ch2, phi, ev, extra_norm, extra_pass)
    if lb > ev.hinf * (1 + CERTIFICATE_TOL) + 1e-300:
        raise VerificationError(
            f"certificate inconsistent: lower bound {lb:.12g} ({source}) exceeds the achieved exact "
            f"norm {ev.hinf:.12g}; the problem is too badly conditioned for a reliable certificate")
    return FeedforwardDesign(
        Fd=ev.Fd, Fw2=ev.Fw2, hinf_z1w2=ev.hinf, peak_frequency=ev.peak, lower_bound=float(lb),
        lower_bound_source=source, passive=bool(ev.passivity.passive),
        passivity_margin=float(ev.passivity.margin), passivity_frequency=float(ev.passivity.frequency),
        solver=solver, method=method, solver_objective=float(objective), tightened=tightened, note=note,
        iterations=iters)


@dataclass(frozen=True)
class _Anchor:
    """Exactly passive gains to restore passivity towards: exact model matching, ``x = x_d``."""

    phi: NDArray[np.float64]
    ev: _Evaluation


def _anchor(problem: AdmittanceProblem, F: Matrix, M: Matrix) -> _Anchor | None:
    """The model-matching gains, if the actuators can impose the desired dynamics exactly.

    With ``B3 (F + F_d) = A_d - A`` and ``B3 F_w2 = B_d - B_2`` the tracking error
    ``e = x - x_d`` of (15) obeys ``e' = (A + B3 F) e``, so ``T_z2w2`` is the desired
    admittance ``C_d (sI - A_d)^{-1} B_d``: passive with the structural zeros every
    admittance of the plant has (a mechanical plant with a desired model of the
    same order always admits it). Returns ``None`` when the equations have no exact
    solution or the result fails the exact passivity test.
    """
    P, Dm = problem.plant, problem.desired
    if Dm.Ad.shape != P.A.shape:  # x_d in coordinates of its own (9'): no x = x_d to match
        return None
    rhs = np.hstack([Dm.Ad - P.A, Dm.Bd - P.B2])
    X = np.linalg.lstsq(P.B3, rhs, rcond=None)[0]
    if np.linalg.norm(P.B3 @ X - rhs) > 1e-10 * max(np.linalg.norm(rhs), np.linalg.norm(P.B3) * np.linalg.norm(X)):
        return None
    Fd, Fw2 = X[:, : P.n] - F, X[:, P.n:]
    theta = np.r_[Fd.ravel(order="F"), Fw2.ravel(order="F")]
    phi = np.linalg.lstsq(M, theta, rcond=None)[0]
    ev = _evaluate(problem, F, M @ phi)
    return _Anchor(phi, ev) if ev.passivity.passive else None


def _restore(problem: AdmittanceProblem, F: Matrix, M: Matrix, phi: NDArray[np.float64], anchor: _Anchor
             ) -> tuple[_Evaluation, NDArray[np.float64], float] | None:
    """Exactly passive gains ``(1 - lam) phi + lam phi_anchor`` with (nearly) the smallest ``lam``.

    The passive set is convex and contains the anchor, so the segment enters it
    and stays; ``||T_z1w2||`` is convex along it, so the cost of restoring is at
    most ``lam (||T_z1w2(anchor)|| - ||T_z1w2(phi)||)``. ``lam`` is found by a
    decade search from ``1e-12`` then bisection to 1 % (exact passivity tests only).
    """
    from .analysis import passivity

    P = problem.plant

    def passive(lam: float) -> bool:
        Fd, Fw2 = _gains(M @ ((1 - lam) * phi + lam * anchor.phi), problem.nd, P.m, P.q2)
        return bool(passivity(nominal_maps(problem, F, Fd, Fw2)[1], indices=False).passive)

    lo, hi = 0.0, None
    for k in range(-12, 1):
        lam = 10.0 ** k
        if passive(lam):
            hi = lam
            break
        lo = lam
    if hi is None:
        return None
    while lo > 0 and hi - lo > 1e-2 * hi:  # lo = 0: the first trial (1e-12) passed, small enough
        mid = np.sqrt(lo * hi)
        if passive(mid):
            hi = mid
        else:
            lo = mid
    new = (1 - hi) * phi + hi * anchor.phi
    ev = _evaluate(problem, F, M @ new)
    return (ev, new, hi) if ev.passivity.passive else None


def _design_split(problem: AdmittanceProblem, F: Matrix, parts: Any, method: str, tol: float,
                  max_iter: int) -> FeedforwardDesign:
    """(14) block by block (:mod:`admittance.decomposition`), assembled and verified on the whole loop."""
    designs = []
    for i, b in enumerate(parts.blocks):
        try:
            designs.append(feedforward_design(b.problem, b.F, method=method, tol=tol, max_iter=max_iter,
                                              split=False))
        except InfeasibleError as exc:
            # Compression: if no gains make block i passive, none make the whole admittance passive.
            exc.args = (f"block {i + 1} of {len(parts.blocks)} of the decoupled problem: {exc.args[0]}",)
            raise
    Fd, Fw2 = parts.assemble([(d.Fd, d.Fw2) for d in designs])
    theta = np.r_[Fd.ravel(order="F"), Fw2.ravel(order="F")]
    ev = _evaluate(problem, F, theta)
    if not ev.passivity.passive:
        raise VerificationError(
            f"the assembled feed-forward gains of {len(designs)} decoupled blocks fail the exact passivity test "
            f"(margin {ev.passivity.margin:.3g} at w = {ev.passivity.frequency:.6g} rad/s) although every block "
            "passes it; retry with split=False")
    best = max(range(len(designs)), key=lambda i: designs[i].lower_bound)
    lb = designs[best].lower_bound
    worst = max(d.hinf_z1w2 for d in designs)
    if lb > ev.hinf * (1 + CERTIFICATE_TOL) or abs(ev.hinf - worst) > 1e-7 * max(worst, 1e-300):
        raise VerificationError(
            f"the decoupled blocks do not add up: the assembled ||T_z1w2||_inf is {ev.hinf:.12g}, the largest "
            f"block norm {worst:.12g} and the largest block lower bound {lb:.12g}; retry with split=False")
    methods = sorted({d.method for d in designs})
    notes = [f"{len(designs)} independent blocks in orthogonal coordinates (largest coupling dropped: "
             f"{parts.coupling:.1e} relative)"]
    notes += [f"block {i + 1}: {d.note}" for i, d in enumerate(designs) if d.note]
    return FeedforwardDesign(
        Fd=ev.Fd, Fw2=ev.Fw2, hinf_z1w2=ev.hinf, peak_frequency=ev.peak, lower_bound=float(lb),
        lower_bound_source=f"{designs[best].lower_bound_source}, block {best + 1} of {len(designs)}",
        passive=True, passivity_margin=float(ev.passivity.margin),
        passivity_frequency=float(ev.passivity.frequency),
        solver=f"{designs[best].solver}, {len(designs)} decoupled blocks", method="+".join(methods),
        solver_objective=float(max(d.solver_objective for d in designs)),
        tightened=any(d.tightened for d in designs), note="; ".join(notes),
        iterations=sum(d.iterations for d in designs))


def _scale2(ch2: _Channel | _Split, phi: NDArray[np.float64]) -> float:
    """A size of ``T_z2w2``: the largest sampled gain."""
    return float(max(_gain(ch2, phi)(_frequency_grid(ch2, ch2, 24)).max(), np.finfo(float).tiny))


def _design_kyp(problem: AdmittanceProblem, F: Matrix, ch1: _Channel, ch2: _Channel, exact2: _Channel,
                M: Matrix) -> tuple[_Evaluation, NDArray[np.float64], float, bool, str, int]:
    """The KYP program on the KYP channels, passivity restoration, infeasibility; ``exact2`` is the exact z2."""
    sol = _solve_kyp(ch1, ch2)
    iters = 1
    if sol.status not in _OK:
        mu, phi_mu = _best_margin_kyp(ch2)
        iters += 1
        if phi_mu is not None:
            ev = _evaluate(problem, F, M @ phi_mu)
            scale = _scale2(exact2, phi_mu)
            if mu < -1e-7 * scale:
                raise _infeasible(mu, ev.Fd, ev.Fw2,
                                  f"the best achievable min_w lambda_min(T_z2w2 + T_z2w2^H) is {mu:.6g} < 0 "
                                  f"(exact, by the KYP lemma; the exact test of the best gains gives "
                                  f"{ev.passivity.margin:.6g})")
        raise NumericalError(
            f"the KYP program for (14) failed (solver status {sol.status!r}) although passivity is "
            "feasible; the problem is badly conditioned, try method='cutting-plane'")
    assert sol.phi is not None
    ev = _evaluate(problem, F, M @ sol.phi)
    if ev.passivity.passive:
        return ev, sol.phi, sol.gamma, False, "", iters
    notes = [f"the solver's gains failed the exact passivity test (margin {ev.passivity.margin:.3g} at "
             f"w = {ev.passivity.frequency:.4g} rad/s)"]
    # Restoration 0: move towards the exactly passive model-matching gains (convexity bounds the cost).
    anchor = _anchor(problem, F, M)
    restored = _restore(problem, F, M, sol.phi, anchor) if anchor is not None else None
    if restored is not None and restored[0].hinf <= ev.hinf * (1 + 1e-6):
        ev2, phi, lam = restored
        notes.append(_restored_note(lam, ev2.hinf - ev.hinf))
        return ev2, phi, sol.gamma, True, "; ".join(notes), iters
    # Restoration 1: make the KYP equality Q2 C^T = B(theta) exact.
    if sol.Q2 is not None:
        phi = _project_equality(ch2, sol.phi, sol.Q2)
        ev2 = _evaluate(problem, F, M @ phi)
        if ev2.passivity.passive:
            notes.append("restored by projecting (Q2, theta) onto the KYP equality Q2 C^T = B(theta)")
            return ev2, phi, sol.gamma, True, "; ".join(notes), iters
    # Restoration 2: tighten to output-strict passivity and re-solve.
    scale = _scale2(exact2, sol.phi)
    for kappa in OSP_LADDER:
        eps = kappa / scale
        s2 = _solve_kyp(ch1, ch2, osp=eps)
        iters += 1
        if s2.status not in _OK or s2.phi is None:
            continue
        phi = s2.phi if s2.Q2 is None else _project_equality(ch2, s2.phi, s2.Q2)
        ev2 = _evaluate(problem, F, M @ phi)
        if ev2.passivity.passive:
            notes.append(f"restored by tightening to output-strict passivity T + T^H >= eps T T^H with "
                         f"eps = {eps:.3g} (cost {ev2.hinf - ev.hinf:+.3g} in the norm)")
            return ev2, phi, s2.gamma, True, "; ".join(notes), iters
    if _vanishing(exact2, sol.phi):
        raise VerificationError(_VANISHING)
    notes.append("tightening did not restore it")
    return ev, sol.phi, sol.gamma, True, "; ".join(notes), iters


def _restored_note(lam: float, cost: float) -> str:
    return (f"restored by moving a fraction {lam:.3g} of the way to the exactly passive model-matching gains "
            f"(cost {cost:+.3g} in the norm)")


_VANISHING = (
    "the only passive choices make T_z2w2 vanish identically (the feed-forward cancels w2 in z2 "
    "completely, Q2 = 0 in the KYP certificate), and a numerically zero admittance cannot be certified "
    "passive by the exact test; this happens when the passivity output Cd is not colocated with the "
    "interaction input B2 - check Cd")


def _vanishing(ch2: _Channel, phi: NDArray[np.float64]) -> bool:
    """True if ``T_z2w2`` is zero to the solver's accuracy: its input matrix is tiny next to its parts."""
    b = ch2.B0 + np.tensordot(phi, ch2.Bt, 1)
    ref = float(np.linalg.norm(ch2.B0)) + sum(abs(float(f)) * float(np.linalg.norm(B)) for f, B in zip(phi, ch2.Bt))
    return float(np.linalg.norm(b)) <= 1e-5 * max(ref, np.finfo(float).tiny)


def _violations(ch2: _Channel | _Split, phi: NDArray[np.float64], grid: NDArray[np.float64], level: float
                ) -> list[float]:
    """Local minima of ``lambda_min(T + T^H)`` on ``grid`` below ``-level``, refined (extra cuts)."""
    return _local_extrema(_hermitian_min(ch2, phi), grid, False, lambda v: v < -level)


def _sampled_margin(ch2: _Channel, freqs: list[float]
                    ) -> tuple[float, float, NDArray[np.float64] | None]:
    """Upper bound on ``max_theta min_w lambda_min(T + T^H)`` from the sampled frequencies (a relaxation).

    Returns the bound, the size of the sampled Hermitian parts (for a relative
    test) and the maximizing variables.
    """
    blocks = []
    for w in freqs:
        b = _passivity_block(ch2, w, 0.0)
        St = np.eye(b.S0.shape[0]) if b.kind == "psd" else np.ones_like(b.S0)
        blocks.append(_Block(b.S0, St, b.Sphi, b.kind, b.tag))
    ref = max((_size(b) for b in blocks), default=0.0)
    sol = _solve_sampled(blocks, ch2.Bt.shape[0], bound_t=True)
    return (-sol.t if sol.status in _OK else -np.inf), ref, sol.phi


def _design_cutting_plane(problem: AdmittanceProblem, F: Matrix, ch1: _Channel, ch2: _Channel, M: Matrix,
                          tol: float, max_iter: int) -> tuple[_Evaluation, NDArray[np.float64], float, bool,
                                                              str, int, list[float], list[float]]:
    """Exchange method: sampled programs, exact-test cuts, output-strict tightening once converged.

    Each iterate solves ``min t`` subject to ``||T_z1w2(j w)|| <= t`` on the norm
    cuts, ``T_z2w2 + T_z2w2^H >= 0`` on the passivity cuts and the exact
    conditions at ``w -> 0`` and ``w -> inf``; the exact norm and passivity test of
    its gains supply the next cuts (peak frequency, worst passivity frequency);
    an iterate whose violations already show on a fine frequency grid gets those
    as cuts without the (expensive) exact tests. Iterates approach the optimum from outside the passive set, so once the
    objective has converged the passivity cuts are tightened to output-strict
    passivity ``T + T^H >= eps T T^H`` (small ``eps``), which makes later iterates
    exactly passive after finitely many cuts. The best exactly passive iterate is
    returned.
    """
    pphi = ch1.Bt.shape[0]
    grid = _frequency_grid(ch1, ch2, 16)
    fine = _frequency_grid(ch1, ch2, 240)
    norm_freqs = _distinct([0.0, np.inf, *grid[1::2]])
    pass_freqs = _distinct([0.0, *grid])
    scale = None
    osp, ladder = 0.0, list(OSP_LADDER)
    best: tuple[_Evaluation, NDArray[np.float64], float, str] | None = None
    iters, last_t, stall = 0, np.nan, 0
    notes: list[str] = []
    anchor = _anchor(problem, F, M)
    pch = _reduced(ch2)
    if anchor is not None:
        ladder = []  # restoration towards the anchor replaces output-strict tightening
    while iters < max_iter:
        pblocks = ([_passivity_block(pch, w, osp) for w in pass_freqs if w > 0 or not isinstance(pch, _Split) or osp > 0]
                   + _asymptotic_blocks(ch2, osp))
        # The equality "G1 symmetric" stays in every program: the split channel is exact only under it
        # (without it the low-frequency cuts cannot see the skew term j w (G1 - G1^T)).
        pblocks += [b for b in _dc_blocks(ch2) if osp == 0.0 or b.kind == "eq"]
        kept, worst, where, ref = _prepare_passivity(pblocks)
        if worst < -1e-9 * ref:
            # At a finite frequency the slack is lambda_min(T + T^H) itself; the limits at 0 and inf only
            # say that the margin is negative.
            finite = where.startswith("passivity@") and where not in ("passivity@inf", "passivity@0+")
            raise _infeasible(worst if finite else -0.0, None, None,
                              f"the constraint {where} does not depend on the gains and fails (slack "
                              f"{worst:.6g})")
        blocks = [_norm_block(ch1, w) for w in norm_freqs] + kept
        # Iterates need the relaxation only to a fraction of the optimality tolerance (the exact tests judge
        # them, and the certificate solves its own program tightly).
        sol = _solve_sampled(blocks, pphi, tol=max(SOLVER_TOL, 0.1 * tol))
        iters += 1
        if sol.status not in _OK or sol.phi is None:
            if osp > 0.0 and sol.status in _INFEASIBLE:
                osp = 0.0  # the tightening is too strong: fall back to the plain cuts
                ladder = []
                continue
            mu, ref, phi_mu = _sampled_margin(ch2, pass_freqs)
            if mu < -1e-7 * ref:
                if phi_mu is None:
                    raise _infeasible(mu, None, None, f"min_w lambda_min(T_z2w2 + T_z2w2^H) <= {mu:.6g} < 0 "
                                      "for all gains (sampled passivity constraints, a relaxation)")
                ev = _evaluate(problem, F, M @ phi_mu)
                raise _infeasible(ev.passivity.margin, ev.Fd, ev.Fw2,
                                  f"min_w lambda_min(T_z2w2 + T_z2w2^H) <= {mu:.6g} < 0 for all gains (sampled "
                                  f"passivity constraints, a relaxation); the best gains found reach "
                                  f"{ev.passivity.margin:.6g} (exact test)")
            raise NumericalError(f"the sampled program for (14) failed (solver status {sol.status!r}) although "
                                 "the sampled passivity constraints are feasible; try method='kyp'")
        last_t = sol.t
        if scale is None:
            scale = _scale2(pch, sol.phi)
        # A cheap screen on a fine grid first: its violations become cuts directly, and the exact tests
        # (far more expensive) run on the iterates the grid cannot fault.
        peaks = _local_extrema(_gain(ch1, sol.phi), fine, True, lambda v: v > sol.t * (1 + 0.1 * tol))
        dips = _violations(pch, sol.phi, fine, 1e-9 * scale)
        n0 = len(norm_freqs) + len(pass_freqs)
        norm_freqs = _distinct([*norm_freqs, *peaks])
        pass_freqs = _distinct([*pass_freqs, *dips], rtol=1e-7)
        if len(norm_freqs) + len(pass_freqs) > n0:
            continue
        ev = _evaluate(problem, F, M @ sol.phi)
        if ev.passivity.passive and (best is None or ev.hinf < best[0].hinf):
            best = (ev, sol.phi, sol.t, "")
        elif not ev.passivity.passive and anchor is not None and osp == 0.0:
            restored = _restore(problem, F, M, sol.phi, anchor)
            if restored is not None and (best is None or restored[0].hinf < best[0].hinf):
                best = (restored[0], restored[1], sol.t, _restored_note(restored[2], restored[0].hinf - ev.hinf))
        if best is not None and best[0].hinf <= sol.t * (1 + tol):
            break
        added = False
        if ev.hinf > sol.t * (1 + 0.1 * tol):
            n0 = len(norm_freqs)
            norm_freqs = _distinct([*norm_freqs, ev.peak])
            added |= len(norm_freqs) > n0
        if not ev.passivity.passive:
            n0 = len(pass_freqs)
            new = _violations(pch, sol.phi, fine, 1e-9 * scale)
            if np.isfinite(ev.passivity.frequency):
                new.append(ev.passivity.frequency)
            pass_freqs = _distinct([*pass_freqs, *new], rtol=1e-7)
            added |= len(pass_freqs) > n0
        if not ev.passivity.passive:
            stall = stall + 1 if ev.passivity.margin >= -1e-6 * scale else 0
            if stall >= 3 or not added:
                if not ladder:
                    if not added:
                        break
                else:
                    # Tiny violations between cuts: tighten so that later iterates are strictly inside.
                    osp, stall = ladder.pop(0) / scale, 0
                    notes.append(f"passivity cuts tightened to output-strict passivity (eps = {osp:.3g})")
        elif not added:
            break
    if best is None:
        if sol.phi is not None and _vanishing(ch2, sol.phi):
            raise VerificationError(_VANISHING)
        raise NumericalError(
            f"the cutting-plane iteration found no exactly passive gains in {iters} programs (last "
            f"relaxation value {last_t:.6g}); try method='kyp'")
    ev, phi, t, how = best
    if how:
        notes.append(how)
    note = "; ".join(notes)
    return ev, phi, t, bool(notes), note, iters, norm_freqs, pass_freqs
