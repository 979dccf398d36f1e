"""Exact decomposition of the feed-forward problem (14) into independent blocks.

Many robots decouple in some orthogonal coordinates: a chain of identical joints
with neighbour coupling (``M = m I``, ``B = b I + L``, ``K = k I + L``) is a set of
independent single-joint problems in the eigenvectors of ``L``. When orthogonal
matrices ``V_x`` (state, shared by ``x`` and ``x_d`` because ``z1`` weights
``x - x_d``), ``V_u``, ``V_w`` (``w2``, and ``z2``: passivity is about the square map
``w2 -> z2``, so both sides must turn together) and ``V_z`` (``z1``) make every
matrix of (15) block diagonal with one block pattern, (14) splits:

* **Optimum.** ``T_z1w2`` and ``T_z2w2`` of block-diagonal gains are block
  diagonal, so their H-infinity norm is the largest block norm and they are
  passive if and only if every block is: the best block-diagonal gains are the
  blocks' own optima, and their value is the largest block optimum.
* **Lower bound.** For *any* gains ``(F_d, F_w2)`` (coupled or not), block ``i`` of
  ``V_z^T T_z1w2 V_w`` depends only on block ``i`` of the transformed gains (the
  loop and the desired model are block diagonal), its norm is at most
  ``||T_z1w2||_inf``, and block ``i`` of ``V_w^T T_z2w2 V_w`` is passive whenever
  ``T_z2w2`` is (a congruence followed by a compression). So every block's
  certified lower bound is a lower bound of (14); the largest is returned, and
  together with the first point it certifies the assembled gains.

When the desired model has its own dimension (``n_d != n``, (9')) its state is a
space of its own, ``V_d``, with ``C1d`` and ``Cdd`` among the matrices; with
``n_d = n`` (the paper's (9), and (9') with ``C1d != C1`` on the same states) the
state coordinates ``V_x`` are shared by ``x`` and ``x_d``, which is one valid
choice of coordinates (a wrong one would only merge blocks).

The coordinates are found, not assumed. For each space a symmetric matrix that
any such decomposition would make block diagonal is formed from the data (sums
of ``X X^T`` over the loop's responses at a few real frequencies, which breaks
the ties a single matrix product would leave); its eigenvectors are aligned with
the blocks when its eigenvalues are distinct. The blocks are then the connected
components of the graph whose edges are the entries of the transformed matrices
above rounding level, so a wrong guess only merges blocks; it never splits a
coupled problem. The original coordinates (blocks up to a permutation) are
tried as well, and the finer of the two splits is used. The assembled gains are
verified on the complete closed loop by the caller.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .problem import AdmittanceProblem, DesiredAdmittance, GeneralizedPlant
from .tolerances import COUPLING_TOL

__all__ = ["Block", "Split", "split_feedforward"]

Matrix = NDArray[np.float64]


@dataclass(frozen=True)
class Block:
    """One independent sub-problem: index sets in the transformed coordinates, and the sub-problem itself."""

    x: NDArray[np.intp]
    d: NDArray[np.intp]
    u: NDArray[np.intp]
    w: NDArray[np.intp]
    z: NDArray[np.intp]
    problem: AdmittanceProblem
    F: Matrix


@dataclass(frozen=True)
class Split:
    """Orthogonal coordinates ``V_x, V_u, V_w, V_z`` and the blocks of (14) in them."""

    Vx: Matrix
    Vd: Matrix
    Vu: Matrix
    Vw: Matrix
    Vz: Matrix
    blocks: tuple[Block, ...]
    coupling: float
    """Largest dropped entry, relative to its matrix (rounding level)."""

    def assemble(self, parts: list[tuple[Matrix, Matrix]]) -> tuple[Matrix, Matrix]:
        """``(F_d, F_w2)`` in the original coordinates from each block's ``(F_d, F_w2)``."""
        nd, m, q2 = self.Vd.shape[0], self.Vu.shape[0], self.Vw.shape[0]
        Fd, Fw2 = np.zeros((m, nd)), np.zeros((m, q2))
        for b, (fd, fw) in zip(self.blocks, parts):
            Fd[np.ix_(b.u, b.d)] = fd
            Fw2[np.ix_(b.u, b.w)] = fw
        return self.Vu @ Fd @ self.Vd.T, self.Vu @ Fw2 @ self.Vw.T


def _dspace(problem: AdmittanceProblem) -> str:
    """The space of ``x_d``: ``"x"`` (shared with the plant's state) when ``n_d = n``, else its own ``"d"``."""
    return "x" if problem.nd == problem.plant.n else "d"


def _data(problem: AdmittanceProblem, F: Matrix) -> dict[str, tuple[Matrix, str, str]]:
    """The matrices of (15) with their (row, column) spaces."""
    P, Dm = problem.plant, problem.desired
    d = _dspace(problem)
    return {
        "A": (P.A, "x", "x"), "F": (F, "u", "x"), "B2": (P.B2, "x", "w"), "B3": (P.B3, "x", "u"),
        "C1": (P.C1, "z", "x"), "D13": (P.D13, "z", "u"), "Cd": (P.Cd, "w", "x"),
        "Ad": (Dm.Ad, d, d), "Bd": (Dm.Bd, d, "w"), "C1d": (problem.C1d, "z", d), "Cdd": (Dm.Cd, "w", d),
    }


def _commutant_elements(problem: AdmittanceProblem, F: Matrix) -> dict[str, Matrix]:
    """Symmetric matrices, one per space, that every orthogonal block decomposition makes block diagonal."""
    P, Dm = problem.plant, problem.desired
    n, nd, d = P.n, problem.nd, _dspace(problem)
    Af, Cf = P.A + P.B3 @ F, P.C1 + P.D13 @ F
    mag = np.abs(np.linalg.eigvals(Af))
    mag = mag[mag > 0]
    lo, hi = (float(mag.min()), float(mag.max())) if mag.size else (1.0, 1.0)
    # Irrational, spread-out real frequencies: responses at several of them separate blocks that one
    # product of the matrices would not (equal inertias, say).
    shifts = np.sqrt(lo * hi) * np.array([0.3183, 1.0, 2.718]) + np.array([0.0, 0.577, 0.0])
    terms: dict[str, list[Matrix]] = {k: [] for k in "xuwz" + ("" if d == "x" else "d")}
    for s in shifts:
        X = np.linalg.solve(s * np.eye(n) - Af, np.hstack([P.B2, P.B3]))
        Xd = np.linalg.solve(s * np.eye(nd) - Dm.Ad, Dm.Bd)
        O = np.linalg.solve((s * np.eye(n) - Af).T, np.vstack([Cf, P.Cd]).T).T
        Od = np.linalg.solve((s * np.eye(nd) - Dm.Ad).T, problem.C1d.T).T
        Xw, Xu = X[:, : P.q2], X[:, P.q2:]
        if d == "x":
            terms["x"] += [Xw @ Xw.T, Xu @ Xu.T, Xd @ Xd.T, O.T @ O, Od.T @ Od]
        else:
            terms["x"] += [Xw @ Xw.T, Xu @ Xu.T, O.T @ O]
            terms["d"] += [Xd @ Xd.T, Od.T @ Od]
        Gw = Cf @ Xw - problem.C1d @ Xd
        Gu = Cf @ Xu + P.D13
        terms["w"] += [Xw.T @ Xw, Xd.T @ Xd, Gw.T @ Gw, (P.Cd @ Xw) @ (P.Cd @ Xw).T]
        terms["u"] += [Xu.T @ Xu, Gu.T @ Gu, (F @ Xu) @ (F @ Xu).T]
        terms["z"] += [Gw @ Gw.T, Gu @ Gu.T]
    # Each term scaled to unit norm and weighted by a fixed pseudo-random factor: no single large term
    # (a weight of 1e3, say) then compresses the spectrum of the others, whose gaps set the accuracy of
    # the eigenvectors.
    W = {}
    for k, ts in terms.items():
        wts = 1.0 + (np.arange(len(ts)) * 0.6180339887) % 1.0
        W[k] = sum(c * T / max(np.linalg.norm(T, 2), np.finfo(float).tiny) for c, T in zip(wts, ts))
    return W


def _components(data: dict[str, tuple[Matrix, str, str]], sizes: dict[str, int]) -> tuple[list[dict[str, NDArray[np.intp]]], float]:
    """Connected components of the coupling graph, and the largest entry treated as zero."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    offset, total = {}, 0
    for k in "xduwz":
        offset[k] = total
        total += sizes[k]
    rows, cols, dropped = [], [], 0.0
    for M, r, c in data.values():
        scale = float(np.abs(M).max(initial=0.0))
        if scale == 0.0:
            continue
        big = np.abs(M) > COUPLING_TOL * scale
        small = np.abs(M[~big])
        dropped = max(dropped, float(small.max(initial=0.0)) / scale)
        i, j = np.nonzero(big)
        rows.append(i + offset[r])
        cols.append(j + offset[c])
    i = np.concatenate(rows) if rows else np.zeros(0, dtype=int)
    j = np.concatenate(cols) if cols else np.zeros(0, dtype=int)
    g = coo_matrix((np.ones(i.size), (i, j)), shape=(total, total))
    count, label = connected_components(g, directed=False)
    comps = []
    for c in range(count):
        members = np.flatnonzero(label == c)
        comps.append({k: members[(members >= offset[k]) & (members < offset[k] + sizes[k])] - offset[k] for k in "xduwz"})
    return comps, dropped


def _try(problem: AdmittanceProblem, F: Matrix, V: dict[str, Matrix]) -> Split | None:
    P = problem.plant
    data = {k: (V[r].T @ M @ V[c], r, c) for k, (M, r, c) in _data(problem, F).items()}
    shared = _dspace(problem) == "x"
    sizes = {"x": P.n, "d": 0 if shared else problem.nd, "u": P.m, "w": P.q2, "z": P.q3}
    comps, dropped = _components(data, sizes)
    if shared:
        for c in comps:
            c["d"] = c["x"]
    # A block needs an interaction input to matter; components without one (or without states or
    # inputs) would make the sub-problem ill-posed, so they are merged into the first real block.
    real = [c for c in comps if c["w"].size and c["x"].size and c["u"].size]
    if len(real) < 2:
        return None
    rest = [c for c in comps if not (c["w"].size and c["x"].size and c["u"].size)]
    for c in rest:
        for k in "xduwz":
            real[0][k] = np.sort(np.r_[real[0][k], c[k]])
    blocks = []
    for c in real:
        if not c["z"].size:
            return None
        def sub(name: str) -> Matrix:
            M, r, cc = data[name]
            return M[np.ix_(c[r], c[cc])]
        B2 = sub("B2")
        Cd = sub("Cd")
        plant = GeneralizedPlant(
            A=sub("A"), B1=B2, B2=B2, B3=sub("B3"), C1=sub("C1"), D13=sub("D13"), C3=Cd,
            D31=np.eye(Cd.shape[0]), Cd=Cd)
        if not c["d"].size:
            return None
        desired = DesiredAdmittance(Ad=sub("Ad"), Bd=sub("Bd"), Cd=sub("Cdd"))
        blocks.append(Block(c["x"], c["d"], c["u"], c["w"], c["z"],
                            AdmittanceProblem(plant, desired, description="block of a decoupled problem",
                                              C1d=sub("C1d")),
                            sub("F")))
    return Split(V["x"], V["x"] if shared else V["d"], V["u"], V["w"], V["z"], tuple(blocks), dropped)


def split_feedforward(problem: AdmittanceProblem, F: Matrix) -> Split | None:
    """Independent blocks of (14) for ``problem`` with state feedback ``F``, or ``None`` if it does not split.

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    F : (m, n) array
        The stabilizing state-feedback gain (13).

    Examples
    --------
    >>> from admittance.examples import chain, paper
    >>> from admittance.nominal import h2_design
    >>> p = chain(4)
    >>> len(split_feedforward(p, h2_design(p).F).blocks)
    4
    >>> split_feedforward(paper(), h2_design(paper()).F) is None
    True
    """
    P = problem.plant
    identity = {"x": np.eye(P.n), "d": np.eye(problem.nd), "u": np.eye(P.m), "w": np.eye(P.q2), "z": np.eye(P.q3)}
    best = _try(problem, F, identity)
    W = _commutant_elements(problem, F)
    V = {k: np.linalg.eigh((M + M.T) / 2)[1] for k, M in W.items()}
    V.setdefault("d", V["x"])  # x_d shares the plant's coordinates (n_d = n)
    rotated = _try(problem, F, V)
    if rotated is not None and (best is None or len(rotated.blocks) > len(best.blocks)):
        best = rotated
    return best
