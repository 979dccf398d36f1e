"""Frequency-sampled constraints of (14): norm and passivity blocks, the exact limits at 0 and infinity.

A :class:`Block` is an affine function of ``x = [t; phi]`` with values in a cone.
:func:`norm_block` and :func:`passivity_block` sample ``||T_z1w2(j w)|| <= t`` and
``T_z2w2(j w) + T_z2w2(j w)^H >= 0``; :func:`asymptotic_blocks` and
:func:`dc_blocks` are the exact necessary conditions of passivity at
``omega -> inf`` and ``omega -> 0``; :func:`solve_sampled` solves ``min t`` over a
set of blocks (the cutting-plane iterates and the certificate's relaxation).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._conic import SOLVER_TOL, conic_solve, make_cone
from ..tolerances import CONSTANT_BLOCK_TOL
from .channels import Channel, SplitChannel, dc_null, hermitian_min_curve, local_extrema

__all__ = ["Block", "norm_block", "frobenius_block", "passivity_block", "asymptotic_blocks", "dc_blocks", "block_size", "cone_slack",
           "PreparedPassivity", "prepare_passivity", "independent_equalities", "SampledSolution", "solve_sampled", "passivity_violations"]


def _embed(M: NDArray[Any], real: bool) -> NDArray[np.float64]:
    """Real representation of complex matrices ``(..., r, c)``: ``[[Re, -Im], [Im, Re]]`` (``Re`` at a real point)."""
    if real:
        return np.array(M.real, dtype=float)
    r, c = M.shape[-2:]
    out = np.empty(M.shape[:-2] + (2 * r, 2 * c))
    out[..., :r, :c] = M.real
    out[..., :r, c:] = -M.imag
    out[..., r:, :c] = M.imag
    out[..., r:, c:] = M.real
    return out


def _bordered(E: NDArray[Any]) -> NDArray[Any]:
    """``[[0, E], [E^H, 0]]`` for matrices ``E`` of shape ``(..., r, c)``."""
    r, c = E.shape[-2:]
    out = np.zeros(E.shape[:-2] + (r + c, r + c), dtype=E.dtype)
    out[..., :r, r:] = E
    out[..., r:, :r] = np.conj(np.swapaxes(E, -1, -2))
    return out


@dataclass
class Block:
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


def norm_block(ch1: Channel, w: float, project: bool = True) -> Block:
    """``||T_z1w2(j w; phi)|| <= t``: a second-order cone for one input, else an LMI.

    With ``project`` the LMI is posed on the rows of ``T_z1w2`` in the column space
    of its data (the same constraint, a smaller cone); the certificate uses the
    full LMI, whose multipliers Clarabel returns more accurately.

    Parameters
    ----------
    ch1 : Channel
        The ``z1`` channel.
    w : float
        Frequency [rad/s] (``0`` and ``inf`` allowed).
    project : bool
        Pose the LMI on the column space of the data (the iterates) or in full (the certificate).
    """
    M0, Mt = ch1.response(w)
    real, p, tag = w == 0.0 or np.isinf(w), Mt.shape[0], f"norm@{w:.6g}"
    if M0.shape[1] == 1:
        def vec(M: NDArray[Any]) -> NDArray[np.float64]:
            return M.real.ravel() if real else np.r_[M.real.ravel(), M.imag.ravel()]
        v0 = np.r_[0.0, vec(M0)]
        vt = np.zeros_like(v0)
        vt[0] = 1.0
        return Block(v0, vt, _stack([np.r_[0.0, vec(M)] for M in Mt], p, v0.shape), "soc", tag)
    # T(phi) lies in the column space of [M0, Mt_1, ..., Mt_p] (at most q2 + m dimensions, fewer than the
    # q3 outputs of z1): with U an orthonormal basis of it, ||U^H T|| = ||T||, and ||U^H T|| <= ||T|| for
    # any orthonormal U, so the smaller LMI is the same constraint (a valid one for the certificate whatever
    # the rank decision). The interior-point cost grows as the cube of the cone's svec size.
    U, sv, _ = np.linalg.svd(np.concatenate([M0[None], Mt]).transpose(1, 0, 2).reshape(M0.shape[0], -1),
                             full_matrices=False)
    k = int(np.sum(sv > 1e-13 * sv[0])) if sv.size and sv[0] > 0 else 0
    if project and 0 < k < M0.shape[0]:
        Uh = U[:, :k].conj().T
        M0, Mt = Uh @ M0, np.einsum("ar,irq->iaq", Uh, Mt)
    # The real embedding of the Hermitian [[0, M], [M^H, 0]] (equal, up to a permutation, to [[0, E], [E^T, 0]]
    # with E the embedding of M): the layout [[A, -B], [B, A]] that the dense solver treats as complex.
    def herm(M: NDArray[Any]) -> NDArray[np.float64]:
        return _bordered(M.real) if real else _embed(_bordered(M), False)

    S0 = herm(M0)
    return Block(S0, np.eye(S0.shape[0]), herm(Mt), "psd", tag)


def frobenius_block(ch1: Channel, w: float) -> Block:
    """``||T_z1w2(j w; phi)||_F <= sqrt(r) t``, ``r = min(q3, q2)``: implied by ``||T_z1w2(j w)||_2 <= t``.

    A valid (weaker) constraint of (14) as one second-order cone, far cheaper for
    the interior-point solver than the LMI of :func:`norm_block` (whose ``2 (q3 +
    q2)``-dimensional PSD cone fills the KKT system). Used at frequencies where
    the norm constraint is not active; where it would be, the exact test or the
    fine-grid screen puts the LMI in. For one input it is the exact constraint.

    Parameters
    ----------
    ch1 : Channel
        The ``z1`` channel.
    w : float
        Frequency [rad/s] (``0`` and ``inf`` allowed).
    """
    M0, Mt = ch1.response(w)
    if M0.shape[1] == 1:
        return norm_block(ch1, w)
    real, p = w == 0.0 or np.isinf(w), Mt.shape[0]

    def vec(M: NDArray[Any]) -> NDArray[np.float64]:  # (..., r, c) -> (..., 1 + r c [+ r c]) with a leading 0
        flat = M.reshape(M.shape[:-2] + (-1,))
        parts = [np.zeros(flat.shape[:-1] + (1,)), flat.real] + ([] if real else [flat.imag])
        return np.concatenate(parts, axis=-1)

    v0 = vec(M0)
    vt = np.zeros_like(v0)
    vt[0] = np.sqrt(min(M0.shape))
    return Block(v0, vt, vec(Mt).reshape((p,) + v0.shape), "soc", f"frobenius@{w:.6g}")


def _hermitian_part_blocks(H0: NDArray[Any], Ht: NDArray[Any], T0: NDArray[Any], Tt: NDArray[Any], real: bool,
                           osp: float, tag: str) -> Block:
    """``H >= 0`` (or ``H >= eps T T^H``, as ``[[H, T], [T^H, I/eps]] >= 0``) for Hermitian ``H(phi)``."""
    p, q = Ht.shape[0], H0.shape[0]
    if q == 1:
        def h(H: NDArray[Any]) -> NDArray[np.float64]:  # (..., 1, 1) -> real (..., 1, 1)
            return np.array(H[..., :1, :1].real, dtype=float)

        def tt(T: NDArray[Any]) -> NDArray[np.float64]:
            return np.array(T.real, dtype=float) if real else np.concatenate([T.real, T.imag], axis=-1)
    else:
        def h(H: NDArray[Any]) -> NDArray[np.float64]:
            return _embed(H, real)

        def tt(T: NDArray[Any]) -> NDArray[np.float64]:
            return _embed(T, real)
    if osp <= 0:
        if q == 1:
            return Block(h(H0).ravel(), np.zeros(1), h(Ht).reshape(p, 1), "nonneg", tag)
        S0 = h(H0)
        return Block(S0, np.zeros_like(S0), h(Ht).reshape((p,) + S0.shape), "psd", tag)
    # [[H, sqrt(eps) T], [sqrt(eps) T^H, I]] >= 0  <=>  H >= eps T T^H; H scaled to unit size. Posed as the real
    # embedding of the complex Hermitian matrix (the layout the dense solver treats as complex), or real at a
    # real frequency (and for one output, where the embedding of T is its real and imaginary parts).
    hs = max(float(np.abs(h(H0)).max(initial=0.0)), float(np.abs(Ht).max(initial=0.0)), np.finfo(float).tiny)
    g = np.sqrt(osp / hs)
    complex_form = not real and q > 1

    def bordered(A: NDArray[Any], B: NDArray[Any], corner: NDArray[Any]) -> NDArray[np.float64]:
        if complex_form:
            k, c = A.shape[-1], B.shape[-1]
            out = np.zeros(A.shape[:-2] + (k + c, k + c), dtype=complex)
            out[..., :k, :k] = A / hs
            out[..., :k, k:] = g * B
            out[..., k:, :k] = g * np.conj(np.swapaxes(B, -1, -2))
            out[..., k:, k:] = corner
            return _embed(out, False)
        a, b = h(A), tt(B)
        k, c = b.shape[-2:]
        out = np.zeros(a.shape[:-2] + (k + c, k + c))
        out[..., :k, :k] = a / hs
        out[..., :k, k:] = g * b
        out[..., k:, :k] = g * np.swapaxes(b, -1, -2)
        out[..., k:, k:] = corner
        return out

    c_t = T0.shape[-1] if complex_form else tt(T0).shape[-1]
    S0 = bordered(H0, T0, np.eye(c_t))
    Sphi = bordered(Ht, Tt, np.zeros((c_t, c_t))).reshape((p,) + S0.shape)
    return Block(S0, np.zeros_like(S0), Sphi, "psd", tag)


def passivity_block(ch2: Channel | SplitChannel, w: float, osp: float) -> Block:
    """``T_z2w2(j w) + T_z2w2(j w)^H >= 0`` (optionally output-strict, index ``osp``).

    Parameters
    ----------
    ch2 : Channel or SplitChannel
        The ``z2`` channel for passivity constraints.
    w : float
        Frequency [rad/s].
    osp : float
        Output-strict-passivity index (0: plain passivity).
    """
    M0, Mt = ch2.response(w)
    H0 = M0 + M0.conj().T
    Ht = Mt + np.conj(np.swapaxes(Mt, 1, 2))
    return _hermitian_part_blocks(H0, Ht, M0, Mt, w == 0.0, osp, f"passivity@{w:.6g}")


def asymptotic_blocks(ch2: Channel, osp: float) -> list[Block]:
    """Exact necessary conditions of passivity at omega -> infinity (``T`` strictly proper).

    ``omega He T(j omega) -> -j (CB - (CB)^T)`` forces ``CB`` symmetric; then
    ``omega^2 He T(j omega) -> -(CAB + (CAB)^T)`` must be positive semidefinite
    (with OSP tightening: ``-(CAB + (CAB)^T) >= eps CB (CB)^T``).

    Parameters
    ----------
    ch2 : Channel
        The ``z2`` channel (strictly proper).
    osp : float
        Output-strict-passivity index (0: plain passivity).
    """
    C, A = ch2.C, ch2.A
    q2, p = C.shape[0], ch2.Bt.shape[0]
    CB0, CBt = C @ ch2.B0, np.einsum("rj,ijq->irq", C, ch2.Bt)
    CAB0, CABt = C @ A @ ch2.B0, np.einsum("rj,ijq->irq", C @ A, ch2.Bt)
    blocks = []
    if q2 > 1:
        iu = np.triu_indices(q2, 1)
        sk0 = (CB0 - CB0.T)[iu]
        blocks.append(Block(sk0, np.zeros_like(sk0), _stack([(M - M.T)[iu] for M in CBt], p, sk0.shape), "eq",
                             "CB symmetric"))
    H0, Ht = -(CAB0 + CAB0.T), -(CABt + np.swapaxes(CABt, 1, 2))
    blocks.append(_hermitian_part_blocks(H0, Ht, CB0, CBt, True, osp, "passivity@inf"))
    return blocks


def block_size(block: Block) -> float:
    """The largest coefficient of ``block`` (its scale, for relative tests).

    Parameters
    ----------
    block : Block
        The constraint.
    """
    return max(float(np.abs(block.S0).max(initial=0.0)), float(np.abs(block.Sphi).max(initial=0.0)))


def cone_slack(kind: str, S: NDArray[np.float64]) -> float:
    """How far inside its cone ``S`` is (negative: outside).

    Parameters
    ----------
    kind : str
        ``"psd"``, ``"soc"``, ``"nonneg"`` or ``"eq"``.
    S : array
        The value of the constraint.
    """
    if kind == "psd":
        return float(np.linalg.eigvalsh((S + S.T) / 2)[0])
    if kind == "soc":
        return float(S[0] - np.linalg.norm(S[1:]))
    if kind == "nonneg":
        return float(S.min())
    return -float(np.abs(S).max(initial=0.0))


@dataclass(frozen=True)
class PreparedPassivity:
    """The passivity blocks that depend on the gains (scaled to unit size), and the worst constant one.

    ``worst`` is the smallest cone slack of a constant block (``inf`` if none), ``where`` its tag
    (``""`` if none) and ``ref`` the size of the largest block of the family.
    """

    kept: list[Block]
    worst: float
    where: str
    ref: float


def prepare_passivity(blocks: list[Block]) -> PreparedPassivity:
    """Drop the blocks that do not depend on the variables and scale the others to unit size.

    A block is constant when its variable part is at rounding level against the
    largest block of the family (``T_z2w2(0) = 0`` for every gain in the
    paper's example: velocity over force vanishes at DC). A constant block that
    is not in its cone makes (14) infeasible; the worst such slack and its tag
    are returned (``inf`` and ``""`` otherwise), with the reference size.

    Parameters
    ----------
    blocks : list of Block
        The passivity constraints.
    """
    ref = max((block_size(b) for b in blocks), default=0.0)
    kept, worst, where = [], np.inf, ""
    for b in blocks:
        if float(np.abs(b.Sphi).max(initial=0.0)) <= CONSTANT_BLOCK_TOL * ref:
            slack = cone_slack(b.kind, b.S0)
            if slack < worst:
                worst, where = slack, b.tag
            continue
        c = 1.0 / block_size(b)
        kept.append(Block(b.S0 * c, b.St * c, b.Sphi * c, b.kind, b.tag))
    return PreparedPassivity(kept, worst, where, ref)


def independent_equalities(blocks: list[Block]) -> tuple[list[Block], float]:
    """The equality blocks of ``blocks`` merged into one of linearly independent rows, and its constant residual.

    The exact equalities of several plants (``G1`` symmetric at DC, ``CB`` symmetric at infinity) repeat one
    another: plants that differ only in damping or inertia have the same ``G1`` rows, and the rows of
    neighbouring plants span nearly the same space. Stacked, they form a zero cone of low numerical rank whose
    right-hand side is inconsistent at rounding, and the interior point satisfies that inconsistency by moving far
    along the near-null directions (measured on a 7-joint cell: a force feed-through of ~1,500 instead of the nominal
    ~4). The rows are replaced by their projection on the directions with singular value above
    :data:`~admittance.tolerances.EQUALITY_RANK_RTOL` of the largest; what the dropped directions leave of the
    constant part is returned (relative to the rows' scale), to be judged as a constant block is.

    Parameters
    ----------
    blocks : list of Block
        Blocks scaled to unit size (:func:`prepare_passivity`); the equalities must not depend on ``t``.

    Returns
    -------
    blocks : list of Block
        The non-equality blocks, then the merged equality (if any).
    residual : float
        Largest entry of the constant part in the dropped directions (0 without equalities).
    """
    from ..tolerances import EQUALITY_RANK_RTOL

    eqs = [b for b in blocks if b.kind == "eq"]
    if len(eqs) < 2:
        return list(blocks), 0.0
    rest = [b for b in blocks if b.kind != "eq"]
    p = eqs[0].Sphi.shape[0]
    S0 = np.concatenate([b.S0.ravel() for b in eqs])
    St = np.concatenate([b.St.ravel() for b in eqs])
    if np.any(St != 0.0):
        raise ValueError("independent_equalities: an equality depends on t")
    Sp = np.concatenate([b.Sphi.reshape(p, -1) for b in eqs], axis=1)  # (p, rows)
    U, s, _ = np.linalg.svd(Sp.T, full_matrices=False)
    if s.size == 0 or s[0] == 0.0:
        return rest, float(np.abs(S0).max(initial=0.0))
    Ur = U[:, s > EQUALITY_RANK_RTOL * s[0]]
    residual = float(np.abs(S0 - Ur @ (Ur.T @ S0)).max(initial=0.0))
    c0 = Ur.T @ S0
    merged = Block(c0, np.zeros_like(c0), Sp @ Ur, "eq", f"{len(eqs)} equalities ({Ur.shape[1]} independent rows)")
    return rest + [merged], residual


@dataclass
class SampledSolution:
    """:func:`solve_sampled`: the status, ``t``, ``phi`` (``None`` on failure) and one multiplier per block."""

    status: str
    t: float
    phi: NDArray[np.float64] | None
    duals: list[NDArray[np.float64] | None]


def solve_sampled(blocks: list[Block], pphi: int, bound_t: bool = False, tol: float = SOLVER_TOL,
                  start: SampledSolution | None = None) -> SampledSolution:
    """min t over x = [t; phi] s.t. every block in its cone (``bound_t``: also ``t >= 0``).

    Parameters
    ----------
    blocks : list of Block
        The constraints, affine in ``[t; phi]``.
    pphi : int
        Number of variables ``phi``.
    bound_t : bool
        Also impose ``t >= 0``.
    tol : float
        Interior-point tolerance.
    start : SampledSolution, optional
        The solution of a program with fewer blocks (the previous cutting-plane program), to start from.
    """
    nvar = 1 + pphi
    cols = np.arange(nvar)
    cones = [make_cone(b.kind, b.S0, np.concatenate([b.St[None], b.Sphi]), cols, nvar) for b in blocks]
    if bound_t:
        cones.append(make_cone("nonneg", np.zeros(1), np.ones((1, 1)), [0], nvar))
    c = np.zeros(nvar)
    c[0] = 1.0
    x_start = None if start is None or start.phi is None else np.r_[start.t, start.phi]
    status, x, duals = conic_solve(c, cones, tol, x_start)
    if x is None:
        return SampledSolution(status, np.nan, None, [None] * len(blocks))
    return SampledSolution(status, float(x[0]), x[1:], list(duals[: len(blocks)]))


def dc_blocks(ch2: Channel) -> list[Block]:
    """Exact necessary conditions of passivity at omega -> 0 on the structural null space ``U``.

    With ``T(s) = G0 + G1 s + G2 s^2 + ...``, ``G_k = -C A^{-(k+1)} B`` and
    ``(G0 + G0^T) U = 0``: on ``U`` the Hermitian part is
    ``j omega U^T (G1 - G1^T) U - omega^2 U^T (G2 + G2^T) U + ...`` (the coupling to
    the complement only enters at order ``omega^2``, with the sign of a Schur
    complement), so ``U^T G1 U`` must be symmetric and ``-U^T (G2 + G2^T) U >= 0``.

    Parameters
    ----------
    ch2 : Channel
        The ``z2`` channel.
    """
    U = dc_null(ch2)
    if U is None:
        return []
    p = ch2.Bt.shape[0]
    X1 = np.linalg.solve(ch2.A.T, ch2.C.T).T  # C A^{-1}
    X2 = np.linalg.solve(ch2.A.T, X1.T).T     # C A^{-2}
    X3 = np.linalg.solve(ch2.A.T, X2.T).T     # C A^{-3}
    UX2, UX3 = U.T @ X2, U.T @ X3
    G1_0, G1_t = -UX2 @ ch2.B0 @ U, -(np.einsum("aj,ijq->iaq", UX2, ch2.Bt) @ U)
    G2_0, G2_t = -UX3 @ ch2.B0 @ U, -(np.einsum("aj,ijq->iaq", UX3, ch2.Bt) @ U)
    blocks = []
    k = U.shape[1]
    if k > 1:
        iu = np.triu_indices(k, 1)
        sk0 = (G1_0 - G1_0.T)[iu]
        blocks.append(Block(sk0, np.zeros_like(sk0), _stack([(M - M.T)[iu] for M in G1_t], p, sk0.shape), "eq",
                             "G1 symmetric at DC"))
    H0, Ht = -(G2_0 + G2_0.T), -(G2_t + np.swapaxes(G2_t, 1, 2))
    blocks.append(_hermitian_part_blocks(H0, Ht, H0, Ht, True, 0.0, "passivity@0+"))
    return blocks


def passivity_violations(ch2: Channel | SplitChannel, phi: NDArray[np.float64], grid: NDArray[np.float64], level: float
                ) -> list[float]:
    """Local minima of ``lambda_min(T + T^H)`` on ``grid`` below ``-level``, refined (extra cuts).

    Parameters
    ----------
    ch2 : Channel or SplitChannel
        The ``z2`` channel.
    phi : array
        Whitened gains.
    grid : array
        Frequencies [rad/s] to scan.
    level : float
        Violations smaller than this are ignored.
    """
    return local_extrema(hermitian_min_curve(ch2, phi), grid, False, lambda v: v < -level)
