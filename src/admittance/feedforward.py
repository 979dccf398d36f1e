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
variable ``Q``)

.. math::

    \\begin{bmatrix} AQ + QA^T & B(\\theta) & QC^T \\\\ B(\\theta)^T & -\\gamma I & D(\\theta)^T \\\\
    CQ & D(\\theta) & -\\gamma I\\end{bmatrix} \\preceq 0, \\qquad
    AQ_2 + Q_2A^T \\preceq 0,\\;\\; Q_2 C_d'^T = B_2(\\theta)

are jointly linear in ``(Q, Q_2, theta, gamma)``. By the non-strict KYP lemma
(Rantzer 1996, Theorem 1) each is *equivalent* to its frequency-domain
inequality whenever ``(C, A)`` is observable, for every ``theta``; so each
channel is first reduced to its observable part (an orthogonal staircase that
keeps ``B(theta)`` affine) and brought to output-normal coordinates. The
semidefinite program therefore has the same optimal value as (14): its optimum
is the global optimum of (14), not a conservative bound. ``T_z2w2`` is strictly
proper, so the positive-real inequality has a zero ``(2,2)`` block and its
off-diagonal block must vanish: it is imposed as the equality
``Q2 C^T = B(theta)`` next to ``AQ2 + Q2A^T <= 0`` (the printed textbook form with
``D + D' = 0`` has no interior, which interior-point solvers do not tolerate).
For that pair ``T + T^H = C X (-(AQ_2+Q_2A^T)) X^H C^T``, ``X = (j omega I - A)^{-1}``,
an identity used again to restore passivity (below).

**Certificate.** The returned ``hinf_z1w2`` is the exact norm
(:func:`admittance.analysis.hinf_norm`) of the closed loop (15) built with the
returned gains, and passivity is the exact positive-real test
(:func:`admittance.analysis.passivity`), never the solver's claim. The lower
bound is the larger of two bounds, each the value of a *relaxation* of (14):

* the unstructured model-matching bound ``max_omega ||(I - P_{H1(j omega)}) G1(j omega)||``,
  ``P`` the orthogonal projector onto the range of ``H1(j omega)``: it drops
  passivity and lets ``V(j omega)`` be any complex matrix, and is solved exactly
  (an SVD) at each sampled frequency;
* the frequency-sampled relaxation (norm and positive-real constraints at the
  frequencies where the solution is active, plus the exact high-frequency
  conditions ``C B(theta)`` symmetric and ``-(C A B + (C A B)^T) >= 0``), bounded
  through weak duality: the solver's dual matrices are projected onto the PSD
  cone, and the residual of the dual equations is charged against a proven
  bound on the distance from the returned gains to any optimum. The result is a
  valid lower bound whatever the solver's accuracy.

**Passivity restoration.** If the solver's gains fail the exact test (the
equality ``Q2 C^T = B`` holds only to solver tolerance, which leaves a small
non-symmetric ``C B``: a high-frequency violation for several inputs), the pair
``(Q2, theta)`` is projected onto the equality exactly; if that is not enough,
the constraint is tightened to output-strict passivity
``T + T^H >= eps T T^H`` (a Schur-complement LMI, compatible with the
structural zero of ``T_z2w2`` at ``s = 0``) and the problem re-solved. The result
records it (``tightened``, ``note``).

**Remark 2 (H2 objective).** ``||T_z1w2||_2`` is finite only if ``T_z1w2`` is
strictly proper, that is ``D13 F_w2 = 0``; with ``D13`` of full column rank
(``R1 > 0``) this forces ``F_w2 = 0`` and removes the direct force feed-forward
that (14) is meant to tune. No H2 variant is offered.

**Scale.** The lifted realization has ``2n + q2 n m`` states before reduction;
the KYP program has ``O(N^2)`` variables, which is slow beyond a few tens of
states. ``method="cutting-plane"`` solves a growing frequency-sampled program
instead (only ``theta`` and ``t`` as variables), checks each iterate with the
exact norm and passivity test and adds their worst frequencies as cuts;
``method="auto"`` picks by size.
"""

from __future__ import annotations

import warnings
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

    def at(self, phi: NDArray[np.float64]) -> SS:
        """The realization for the given variables."""
        return SS(self.A, self.B0 + np.tensordot(phi, self.Bt, 1), self.C, self.D0 + np.tensordot(phi, self.Dt, 1))


def _lift(problem: AdmittanceProblem, F: Matrix) -> tuple[_Channel, _Channel]:
    """Channels ``z1`` and ``z2`` of the lifted realization, variables ``theta = [vec(Fd); vec(Fw2)]``.

    ``vec`` stacks columns (Fortran order), as in ``vec(F_d c) = (c^T kron I_m) vec(F_d)``.
    """
    P, Dm = problem.plant, problem.desired
    n, m, q2, q3 = P.n, P.m, P.q2, P.q3
    Af, Cf = P.A + P.B3 @ F, P.C1 + P.D13 @ F
    nz = n * m
    N = 2 * n + q2 * nz
    p = nz + m * q2
    A = np.zeros((N, N))
    A[:n, :n] = Af
    A[n:2 * n, n:2 * n] = Dm.Ad
    C1 = np.zeros((q3, N))
    C1[:, :n] = Cf
    C1[:, n:2 * n] = -P.C1
    C2 = np.zeros((q2, N))
    C2[:, :n] = P.Cd
    AdTm = np.kron(Dm.Ad.T, np.eye(m))
    for j in range(q2):
        K = np.kron(Dm.Bd[:, j][None, :], np.eye(m))
        zj = slice(2 * n + j * nz, 2 * n + (j + 1) * nz)
        A[:n, zj] = P.B3 @ K
        A[zj, zj] = AdTm
        C1[:, zj] = P.D13 @ K
    B0 = np.zeros((N, q2))
    B0[:n] = P.B2
    B0[n:2 * n] = Dm.Bd
    Bt = np.zeros((p, N, q2))
    Dt = np.zeros((p, q3, q2))
    for i in range(nz):
        for j in range(q2):
            Bt[i, 2 * n + j * nz + i, j] = 1.0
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
    """Observable part of ``(C, A)``, in output-normal coordinates (observability Gramian = I)."""
    U = _observable_basis(A, C)
    a, c = U.T @ A @ U, C @ U
    T, Ti = U.T, U
    if a.shape[0]:
        Wo = sla.solve_continuous_lyapunov(a.T, -c.T @ c)
        Wo = (Wo + Wo.T) / 2
        ev = np.linalg.eigvalsh(Wo)
        if ev[0] > 1e-12 * ev[-1]:
            R = np.linalg.cholesky(Wo).T  # Wo = R^T R
            Ri = sla.solve_triangular(R, np.eye(R.shape[0]))
            a, c, T, Ti = R @ a @ Ri, c @ Ri, R @ T, Ti @ Ri
    return _Channel(a, c, T @ B0, np.einsum("ij,pjk->pik", T, Bt), D0, Dt)


def _whitening(ch1: _Channel, ch2: _Channel) -> Matrix:
    """``M`` with ``theta = M phi``: the directions that change ``T_z1w2`` or ``T_z2w2``, whitened.

    Directions of ``theta`` that change neither map (gains on uncontrollable modes
    of ``(Ad, Bd)``) are dropped; the others are scaled so that a unit step of
    ``phi`` is a unit change of the (output-normal) input data, which keeps the
    program well conditioned whatever the size of the gains.
    """
    p = ch1.Bt.shape[0]
    S1 = np.hstack([ch1.Bt.reshape(p, -1), ch1.Dt.reshape(p, -1)]).T
    S2 = ch2.Bt.reshape(p, -1).T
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
# Convex programs (cvxpy + Clarabel, imported lazily).
# --------------------------------------------------------------------------------------------

_OK = ("optimal", "optimal_inaccurate")
_INFEASIBLE = ("infeasible", "infeasible_inaccurate")


def _affine(cp: Any, M0: NDArray[Any], Mt: NDArray[Any], x: Any, offset: int = 0) -> Any:
    """cvxpy expression ``M0 + sum_i x[offset + i] Mt[i]`` (real arrays)."""
    if Mt.shape[0] == 0:
        return cp.Constant(M0)
    flat = Mt.reshape(Mt.shape[0], -1).T
    xs = x[offset: offset + Mt.shape[0]] if offset or Mt.shape[0] != x.shape[0] else x
    return M0 + cp.reshape(flat @ xs, M0.shape, order="C")


def _sym(E: Any) -> Any:
    return (E + E.T) / 2


def _solve(cp: Any, prob: Any, tol: float = SOLVER_TOL) -> str:
    """Solve with Clarabel; loosen the tolerance if the tight solve fails numerically."""
    for t in (tol, 1e-8, 1e-7):
        try:
            with warnings.catch_warnings():
                # "Solution may be inaccurate": the status says so and every result is verified.
                warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
                prob.solve(solver="CLARABEL", tol_gap_abs=t, tol_gap_rel=t, tol_feas=t,
                           tol_ktratio=min(1e-6, t), max_iter=300)
        except cp.error.SolverError:
            continue
        if prob.status in _OK or prob.status in _INFEASIBLE:
            return prob.status
    return prob.status or "solver_error"


@dataclass
class _KYPSolution:
    status: str
    phi: NDArray[np.float64] | None
    gamma: float
    Q2: Matrix | None


def _solve_kyp(ch1: _Channel, ch2: _Channel, osp: float = 0.0) -> _KYPSolution:
    """min gamma s.t. dual bounded-real LMI (z1) and dual positive-real LMI (z2), optionally OSP-tightened."""
    import cvxpy as cp

    pphi = ch1.Bt.shape[0]
    q2, q3 = ch1.B0.shape[1], ch1.C.shape[0]
    N1, N2 = ch1.order, ch2.order
    phi = cp.Variable(pphi)
    g = cp.Variable()
    cons = []
    if N1:
        Q1 = cp.Variable((N1, N1), symmetric=True)
        b1 = _affine(cp, ch1.B0, ch1.Bt, phi)
        d1 = _affine(cp, ch1.D0, ch1.Dt, phi)
        L1 = cp.bmat([
            [ch1.A @ Q1 + Q1 @ ch1.A.T, b1, Q1 @ ch1.C.T],
            [b1.T, -g * np.eye(q2), d1.T],
            [ch1.C @ Q1, d1, -g * np.eye(q3)],
        ])
        cons.append(_sym(L1) << 0)
    else:
        d1 = _affine(cp, ch1.D0, ch1.Dt, phi)
        cons.append(cp.sigma_max(d1) <= g)
    Q2v = None
    if N2:
        Q2v = cp.Variable((N2, N2), symmetric=True)
        b2 = _affine(cp, ch2.B0, ch2.Bt, phi)
        L2 = ch2.A @ Q2v + Q2v @ ch2.A.T
        cons.append(Q2v @ ch2.C.T == b2)
        V = _dc_face(ch2)
        W = np.eye(N2) if V is None else sla.null_space(V.T)
        if V is not None:
            cons.append(L2 @ V == 0)
        if W.shape[1]:
            L2w = W.T @ L2 @ W
            if osp > 0:
                cons.append(_sym(cp.bmat([[L2w, W.T @ b2], [b2.T @ W, -(1.0 / osp) * np.eye(q2)]])) << 0)
            else:
                cons.append(_sym(L2w) << 0)
    prob = cp.Problem(cp.Minimize(g), cons)
    status = _solve(cp, prob)
    if status not in _OK:
        return _KYPSolution(status, None, np.nan, None)
    return _KYPSolution(status, np.asarray(phi.value, dtype=float).ravel(), float(g.value),
                        None if Q2v is None else np.asarray(Q2v.value, dtype=float))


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


def _best_margin_kyp(ch2: _Channel) -> tuple[float, NDArray[np.float64] | None]:
    """``max_phi min_omega lambda_min(T + T^H)`` by the exact (dual) KYP lemma.

    ``T - (mu/2) I`` is positive real iff
    ``[[AQ + QA^T, B - QC^T], [B^T - CQ, mu I]] <= 0``; ``mu <= 0`` because ``T`` is strictly proper.
    """
    import cvxpy as cp

    pphi = ch2.Bt.shape[0]
    q2, N2 = ch2.B0.shape[1], ch2.order
    phi = cp.Variable(pphi)
    mu = cp.Variable()
    Q = cp.Variable((N2, N2), symmetric=True)
    b2 = _affine(cp, ch2.B0, ch2.Bt, phi)
    L = cp.bmat([[ch2.A @ Q + Q @ ch2.A.T, b2 - Q @ ch2.C.T], [b2.T - ch2.C @ Q, mu * np.eye(q2)]])
    prob = cp.Problem(cp.Maximize(mu), [_sym(L) << 0])
    status = _solve(cp, prob, 1e-9)
    if status not in _OK:
        return -np.inf, None
    return float(mu.value), np.asarray(phi.value, dtype=float).ravel()


def _project_equality(ch2: _Channel, phi: NDArray[np.float64], Q2: Matrix) -> NDArray[np.float64]:
    """Smallest change of ``(Q2, phi)`` that makes ``Q2 C^T = B(phi)`` hold exactly; returns the new ``phi``."""
    N, q2 = ch2.order, ch2.B0.shape[1]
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


def _passivity_block(ch2: _Channel, w: float, osp: float) -> _Block:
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


def _prepare_passivity(blocks: list[_Block]) -> tuple[list[_Block], float, str]:
    """Drop the blocks that do not depend on the variables and scale the others to unit size.

    A block is constant when its variable part is at rounding level against the
    largest block of the family (``T_z2w2(0) = 0`` for every gain in the
    paper's example: velocity over force vanishes at DC). A constant block that
    is not in its cone makes (14) infeasible; its slack and tag are returned
    (``inf`` and ``""`` otherwise).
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
    return kept, worst, where


@dataclass
class _SampledSolution:
    status: str
    t: float
    phi: NDArray[np.float64] | None
    duals: list[NDArray[np.float64] | None]


def _solve_sampled(blocks: list[_Block], pphi: int, bound_t: bool = False) -> _SampledSolution:
    """min t over x = [t; phi] s.t. every block in its cone."""
    import cvxpy as cp

    x = cp.Variable(1 + pphi)
    cons = []
    for b in blocks:
        E = b.S0 + x[0] * b.St + _affine(cp, np.zeros_like(b.S0), b.Sphi, x, offset=1)
        if b.kind == "psd":
            cons.append(_sym(E) >> 0)
        elif b.kind == "soc":
            cons.append(cp.SOC(E[0], E[1:]))
        elif b.kind == "nonneg":
            cons.append(E >= 0)
        else:
            cons.append(E == 0)
    if bound_t:  # a feasibility problem (no norm block): keep t bounded
        cons.append(x[0] >= 0)
    prob = cp.Problem(cp.Minimize(x[0]), cons)
    status = _solve(cp, prob)
    if status not in _OK:
        return _SampledSolution(status, np.nan, None, [None] * len(blocks))
    duals: list[NDArray[np.float64] | None] = []
    for c, b in zip(cons, blocks):
        d = c.dual_value
        if d is None:
            duals.append(None)
        elif b.kind == "soc":
            duals.append(np.concatenate([np.ravel(np.asarray(v, dtype=float)) for v in d]))
        else:
            duals.append(np.asarray(d, dtype=float).reshape(b.S0.shape))
    xv = np.asarray(x.value, dtype=float).ravel()
    return _SampledSolution(status, float(xv[0]), xv[1:], duals)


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
        sgn = 1.0 if b.kind == "eq" else -1.0
        res[0] += sgn * float(np.sum(Z * b.St))
        res[1:] += sgn * np.tensordot(b.Sphi, Z, Z.ndim)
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
            sgn = 1.0 if b.kind == "eq" else -1.0
            for E in _correction_directions(b.kind, Z, 1e-9 * max(lam, 1e-300)):
                cols.append(sgn * np.r_[np.sum(E * b.St), np.tensordot(b.Sphi, E, E.ndim)])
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

    With ``Z_j`` the multipliers in their (self-dual) cones and ``Lambda`` those
    of the equalities, ``L(t, phi) = t - sum <Z_j, S_j> + sum <Lambda, E>`` is an
    affine minorant of ``t`` on the feasible set of (14):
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
    l0 = sum((1.0 if b.kind == "eq" else -1.0) * float(np.sum(Z * b.S0)) for b, Z in zip(blocks, Zs))
    res = _dual_residual(blocks, Zs, pphi)
    lt, lphi = float(res[0]), res[1:]
    return float(l0 + min(0.0, lt * gamma_hat) + lphi @ phi_hat - np.linalg.norm(lphi) * radius)


# --------------------------------------------------------------------------------------------
# Frequencies, exact evaluation, certificate.
# --------------------------------------------------------------------------------------------


def _frequency_grid(ch1: _Channel, ch2: _Channel, num: int) -> NDArray[np.float64]:
    ev = np.concatenate([np.linalg.eigvals(ch1.A), np.linalg.eigvals(ch2.A)])
    mag = np.abs(ev[np.abs(ev) > 0]) if ev.size else np.ones(1)
    if mag.size == 0:
        mag = np.ones(1)
    return np.logspace(np.log10(mag.min()) - 2, np.log10(mag.max()) + 2, num)


def _local_extrema(f: Any, grid: NDArray[np.float64], maximize: bool, keep: Any) -> list[float]:
    """Grid local extrema of ``f`` that pass ``keep(value)``, refined by golden-section search."""
    vals = np.array([f(w) for w in grid])
    sgn = 1.0 if maximize else -1.0
    out = []
    for i in range(len(grid)):
        left = vals[i - 1] if i > 0 else -np.inf * sgn
        right = vals[i + 1] if i + 1 < len(grid) else -np.inf * sgn
        if sgn * vals[i] >= sgn * left and sgn * vals[i] >= sgn * right and keep(vals[i]):
            lo, hi = np.log(grid[max(i - 1, 0)]), np.log(grid[min(i + 1, len(grid) - 1)])
            g = lambda u: -sgn * f(np.exp(u))  # noqa: E731
            golden = (np.sqrt(5) - 1) / 2
            a, b = lo, hi
            c, d = b - golden * (b - a), a + golden * (b - a)
            fc, fd = g(c), g(d)
            for _ in range(40):
                if fc < fd:
                    b, d, fd = d, c, fc
                    c = b - golden * (b - a)
                    fc = g(c)
                else:
                    a, c, fc = c, d, fd
                    d = a + golden * (b - a)
                    fd = g(d)
            out.append(float(np.exp((a + b) / 2)))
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
    Fd, Fw2 = _gains(theta, P.n, P.m, P.q2)
    T1, T2 = nominal_maps(problem, F, Fd, Fw2)
    h, wpk = hinf_norm(T1)
    return _Evaluation(theta, Fd, Fw2, float(h), float(wpk), passivity(T2))


def _model_matching_bound(problem: AdmittanceProblem, F: Matrix, freqs: list[float]) -> float:
    """``max_w ||(I - P_H1(jw)) G1(jw)||_2``: exact optimum of the relaxation with V(jw) unstructured."""
    P, Dm = problem.plant, problem.desired
    n, m = P.n, P.m
    Af, Cf = P.A + P.B3 @ F, P.C1 + P.D13 @ F
    best = 0.0
    for w in freqs:
        if not np.isfinite(w):
            continue
        s = 1j * w
        X = np.linalg.solve(s * np.eye(n) - Af, np.hstack([P.B2, P.B3]))
        Xd = np.linalg.solve(s * np.eye(n) - Dm.Ad, Dm.Bd)
        G1 = Cf @ X[:, : P.q2] - P.C1 @ Xd
        H1 = Cf @ X[:, P.q2:] + P.D13
        U = np.linalg.svd(H1, full_matrices=False)[0][:, :m]
        R = G1 - U @ (U.conj().T @ G1)
        best = max(best, float(np.linalg.norm(R, 2)))
    return best


def _certify(problem: AdmittanceProblem, F: Matrix, ch1: _Channel, ch2: _Channel,
             phi_hat: NDArray[np.float64], ev: _Evaluation, extra_norm: list[float],
             extra_pass: list[float]) -> tuple[float, str]:
    """Certified lower bound on (14) and its source."""
    grid = _frequency_grid(ch1, ch2, 160)
    gamma_hat = ev.hinf

    def n1(w: float) -> float:
        M0, Mt = ch1.response(w)
        return float(np.linalg.norm(M0 + np.tensordot(phi_hat, Mt, 1), 2))

    def l2(w: float) -> float:
        M0, Mt = ch2.response(w)
        M = M0 + np.tensordot(phi_hat, Mt, 1)
        return float(np.linalg.eigvalsh(M + M.conj().T)[0])

    peaks = _local_extrema(n1, grid, True, lambda v: v >= (1 - 1e-2) * gamma_hat)
    scale2 = max(abs(l2(w)) for w in grid[::8]) or 1.0
    valleys = _local_extrema(l2, grid, False, lambda v: v <= 1e-3 * scale2)
    coarse = list(np.logspace(np.log10(grid[0]), np.log10(grid[-1]), 12))
    norm_freqs = _distinct([0.0, np.inf, *peaks, *coarse, *extra_norm, ev.peak])
    pass_freqs = [w for w in _distinct([0.0, *valleys, *coarse[::2], *extra_pass, ev.passivity.frequency])
                  if np.isfinite(w)]

    lb_mm = _model_matching_bound(problem, F, norm_freqs + list(grid))
    blocks = [_norm_block(ch1, w) for w in norm_freqs]
    pblocks = ([_passivity_block(ch2, w, 0.0) for w in pass_freqs] + _asymptotic_blocks(ch2, 0.0)
               + _dc_blocks(ch2))
    blocks += _prepare_passivity(pblocks)[0]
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


def _infeasible(margin: float, Fd: Matrix | None, Fw2: Matrix | None, how: str) -> InfeasibleError:
    exc = InfeasibleError(
        "no feed-forward gains (Fd, Fw2) make T_z2w2 passive: the best achievable "
        f"min_w lambda_min(T_z2w2 + T_z2w2^H) is {margin:.6g} < 0 ({how}). The feed-forward acts "
        "only through B3; change the passivity output Cd, the actuation B3 or the feedback gain F")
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
    F = _validate(problem, F, method)
    P = problem.plant
    ch1, ch2 = _lift(problem, F)
    M = _whitening(ch1, ch2)
    ch1, ch2 = ch1.reparametrize(M), ch2.reparametrize(M)
    if method == "auto":
        method = "kyp" if ch1.order + ch2.order <= AUTO_KYP_MAX_STATES else "cutting-plane"
    if method == "kyp":
        ev, phi, objective, tightened, note, iters = _design_kyp(problem, F, ch1, ch2, M)
        extra_norm, extra_pass = [], []
        solver = "clarabel (KYP LMI)"
    else:
        ev, phi, objective, tightened, note, iters, extra_norm, extra_pass = _design_cutting_plane(
            problem, F, ch1, ch2, M, tol, max_iter)
        solver = "clarabel (frequency cutting-plane)"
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


def _scale2(ch2: _Channel, phi: NDArray[np.float64]) -> float:
    """A size of ``T_z2w2``: the largest sampled gain."""
    grid = _frequency_grid(ch2, ch2, 24)
    vals = []
    for w in grid:
        M0, Mt = ch2.response(w)
        vals.append(np.linalg.norm(M0 + np.tensordot(phi, Mt, 1), 2))
    return float(max(max(vals), np.finfo(float).tiny))


def _design_kyp(problem: AdmittanceProblem, F: Matrix, ch1: _Channel, ch2: _Channel,
                M: Matrix) -> tuple[_Evaluation, NDArray[np.float64], float, bool, str, int]:
    sol = _solve_kyp(ch1, ch2)
    iters = 1
    if sol.status not in _OK:
        mu, phi_mu = _best_margin_kyp(ch2)
        iters += 1
        if phi_mu is not None:
            ev = _evaluate(problem, F, M @ phi_mu)
            scale = _scale2(ch2, phi_mu)
            if mu < -1e-7 * scale:
                raise _infeasible(mu, ev.Fd, ev.Fw2, f"exact, by the KYP lemma; the exact test of the "
                                  f"best gains gives {ev.passivity.margin:.6g}")
        raise NumericalError(
            f"the KYP program for (14) failed (solver status {sol.status!r}) although passivity is "
            "feasible; the problem is badly conditioned, try method='cutting-plane'")
    assert sol.phi is not None
    ev = _evaluate(problem, F, M @ sol.phi)
    if ev.passivity.passive:
        return ev, sol.phi, sol.gamma, False, "", iters
    # Restoration 1: make the KYP equality Q2 C^T = B(theta) exact.
    notes = [f"the solver's gains failed the exact passivity test (margin {ev.passivity.margin:.3g} at "
             f"w = {ev.passivity.frequency:.4g} rad/s)"]
    if sol.Q2 is not None:
        phi = _project_equality(ch2, sol.phi, sol.Q2)
        ev2 = _evaluate(problem, F, M @ phi)
        if ev2.passivity.passive:
            notes.append("restored by projecting (Q2, theta) onto the KYP equality Q2 C^T = B(theta)")
            return ev2, phi, sol.gamma, True, "; ".join(notes), iters
    # Restoration 2: tighten to output-strict passivity and re-solve.
    scale = _scale2(ch2, sol.phi)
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
    if _vanishing(ch2, sol.phi):
        raise VerificationError(_VANISHING)
    notes.append("tightening did not restore it")
    return ev, sol.phi, sol.gamma, True, "; ".join(notes), iters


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


def _violations(ch2: _Channel, phi: NDArray[np.float64], grid: NDArray[np.float64], level: float) -> list[float]:
    """Local minima of ``lambda_min(T + T^H)`` on ``grid`` below ``-level``, refined (extra cuts)."""
    def lam(w: float) -> float:
        M0, Mt = ch2.response(w)
        M = M0 + np.tensordot(phi, Mt, 1)
        return float(np.linalg.eigvalsh(M + M.conj().T)[0])

    return _local_extrema(lam, grid, False, lambda v: v < -level)


def _sampled_margin(ch2: _Channel, freqs: list[float]) -> float:
    """Upper bound on ``max_theta min_w lambda_min(T + T^H)`` from the sampled frequencies (a relaxation)."""
    blocks = []
    for w in freqs:
        b = _passivity_block(ch2, w, 0.0)
        St = np.eye(b.S0.shape[0]) if b.kind == "psd" else np.ones_like(b.S0)
        blocks.append(_Block(b.S0, St, b.Sphi, b.kind, b.tag))
    kept = [b for b in blocks if float(np.abs(b.Sphi).max(initial=0.0)) > 0.0]
    sol = _solve_sampled(kept, ch2.Bt.shape[0], bound_t=True)
    return -sol.t if sol.status in _OK else -np.inf


def _design_cutting_plane(problem: AdmittanceProblem, F: Matrix, ch1: _Channel, ch2: _Channel, M: Matrix,
                          tol: float, max_iter: int) -> tuple[_Evaluation, NDArray[np.float64], float, bool,
                                                              str, int, list[float], list[float]]:
    """Exchange method: sampled programs, exact-test cuts, output-strict tightening once converged.

    Each iterate solves ``min t`` subject to ``||T_z1w2(j w)|| <= t`` on the norm
    cuts, ``T_z2w2 + T_z2w2^H >= 0`` on the passivity cuts and the exact
    conditions at ``w -> 0`` and ``w -> inf``; the exact norm and passivity test of
    its gains supply the next cuts (peak frequency, worst passivity frequency).
    Iterates approach the optimum from outside the passive set, so once the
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
    best: tuple[_Evaluation, NDArray[np.float64], float] | None = None
    iters, last_t, stall = 0, np.nan, 0
    notes: list[str] = []
    while iters < max_iter:
        pblocks = [_passivity_block(ch2, w, osp) for w in pass_freqs] + _asymptotic_blocks(ch2, osp)
        if osp == 0.0:
            pblocks += _dc_blocks(ch2)
        kept, worst, where = _prepare_passivity(pblocks)
        if worst < -1e-9:
            raise _infeasible(worst, None, None, f"the constraint at {where} does not depend on the gains")
        blocks = [_norm_block(ch1, w) for w in norm_freqs] + kept
        sol = _solve_sampled(blocks, pphi)
        iters += 1
        if sol.status in _INFEASIBLE:
            if osp > 0.0:
                osp = 0.0  # the tightening is too strong: fall back to the plain cuts
                ladder = []
                continue
            mu = _sampled_margin(ch2, pass_freqs)
            if mu < 0.0:
                raise _infeasible(mu, None, None, "an upper bound from the sampled passivity constraints")
            raise NumericalError(f"the sampled program for (14) failed (status {sol.status!r}) although the "
                                 "sampled passivity constraints are feasible; try method='kyp'")
        if sol.status not in _OK or sol.phi is None:
            raise NumericalError(f"the sampled program for (14) failed (solver status {sol.status!r}); "
                                 "try method='kyp'")
        last_t = sol.t
        ev = _evaluate(problem, F, M @ sol.phi)
        if scale is None:
            scale = _scale2(ch2, sol.phi)
        if ev.passivity.passive and (best is None or ev.hinf < best[0].hinf):
            best = (ev, sol.phi, sol.t)
        if best is not None and best[0].hinf <= sol.t * (1 + tol):
            break
        added = False
        if ev.hinf > sol.t * (1 + 0.1 * tol):
            n0 = len(norm_freqs)
            norm_freqs = _distinct([*norm_freqs, ev.peak])
            added |= len(norm_freqs) > n0
        if not ev.passivity.passive:
            n0 = len(pass_freqs)
            new = _violations(ch2, sol.phi, fine, 1e-9 * scale)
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
    ev, phi, t = best
    note = "; ".join(notes)
    return ev, phi, t, bool(notes), note, iters, norm_freqs, pass_freqs
