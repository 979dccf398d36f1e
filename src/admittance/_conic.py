"""Clarabel, called directly: cones, ``svec`` storage, solver statuses and multipliers.

A small interface to the interior-point solver Clarabel for the semidefinite and
second-order cone programs of the feed-forward design (:mod:`admittance.feedforward`):
no modelling layer (it costs more than the solve on problems this size). A
program is ``min c'x`` subject to affine rows ``s = F0 + Fx x`` in a product of
cones (:class:`Cone`); :func:`conic_solve` returns the status (in the named groups
:data:`OK` and :data:`INFEASIBLE`), the solution and the multipliers, PSD ones as
symmetric matrices. Programs with few variables and many dense rows (the
frequency-sampled programs of coupled robots) go first to the dense
interior-point method of :mod:`admittance._ipm`, and to Clarabel when it does
not finish (:func:`dense_shaped`). Clarabel is imported lazily.
"""

from __future__ import annotations

import threading
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._svec import svec_index
from .tolerances import SOLVER_TOL

__all__ = ["SOLVER_TOL", "OK", "INFEASIBLE", "Cone", "make_cone", "conic_solve", "dense_shaped", "symmetric_basis",
           "solver_counts", "solvers_since", "DENSE_NAME", "CLARABEL_NAME"]


#: Nonzeros of the constraint matrix from which Clarabel's supernodal LDL (``faer``) replaces the default.
SUPERNODAL_MIN_NNZ = 200_000


OK = ("optimal", "optimal_inaccurate")
INFEASIBLE = ("infeasible", "infeasible_inaccurate")
_STATUS = {"Solved": "optimal", "AlmostSolved": "optimal_inaccurate", "PrimalInfeasible": "infeasible",
           "AlmostPrimalInfeasible": "infeasible_inaccurate", "DualInfeasible": "unbounded",
           "AlmostDualInfeasible": "unbounded_inaccurate"}


def _svec(S: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(..., k, k)`` symmetric -> ``(..., k(k+1)/2)``."""
    I, J, sc = svec_index(S.shape[-1])
    return S[..., I, J] * sc


def _smat(v: NDArray[np.float64], k: int) -> NDArray[np.float64]:
    I, J, sc = svec_index(k)
    Z = np.zeros((k, k))
    Z[I, J] = v / sc
    Z[J, I] = v / sc
    return Z


def symmetric_basis(N: int) -> NDArray[np.float64]:
    """Basis ``E_k`` of the symmetric ``N x N`` matrices, one per upper-triangle entry."""
    I, J = np.triu_indices(N)
    E = np.zeros((I.size, N, N))
    E[np.arange(I.size), I, J] = 1.0
    E[np.arange(I.size), J, I] = 1.0
    return E


@dataclass
class Cone:
    """Rows ``s = F0 + Fx x`` in one cone (Clarabel's ``A x + s = b`` with ``A = -Fx``, ``b = F0``).

    ``kind`` is ``"eq"`` (zero cone), ``"nonneg"``, ``"soc"`` or ``"psd"`` (``k x k``, svec form).
    """

    kind: str
    F0: NDArray[np.float64]
    Fx: Any  # scipy.sparse (len, nvar), or a dense array when the rows involve every variable
    k: int


def make_cone(kind: str, S0: NDArray[np.float64], Sx: NDArray[np.float64], cols: Any, nvar: int) -> Cone:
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
    if cols.size == nvar and np.array_equal(cols, np.arange(nvar)):
        return Cone(kind, F0, np.ascontiguousarray(G), k)  # every variable: kept dense
    G = sp.coo_matrix(G)
    Fx = sp.csc_matrix((G.data, (G.row, cols[G.col])), shape=(F0.size, nvar))
    return Cone(kind, F0, Fx, k)


#: Names of the two solvers counted by :func:`solver_counts`.
DENSE_NAME = "dense interior point"
CLARABEL_NAME = "clarabel"
_TALLY = threading.local()


def solver_counts() -> Counter[str]:
    """How many programs each solver has answered in this thread so far (a copy; subtract two to compare)."""
    return Counter(getattr(_TALLY, "counter", Counter()))


def solvers_since(before: Counter[str]) -> str:
    """The solvers that answered programs since ``before`` (:func:`solver_counts`), e.g. ``"dense interior point"``.

    Parameters
    ----------
    before : Counter
        An earlier :func:`solver_counts`.
    """
    used = solver_counts() - before
    return " + ".join(name for name in (DENSE_NAME, CLARABEL_NAME) if used[name]) or CLARABEL_NAME


def _count(name: str) -> None:
    if not hasattr(_TALLY, "counter"):
        _TALLY.counter = Counter()
    _TALLY.counter[name] += 1


def conic_solve(c: NDArray[np.float64], cones: list[Cone], tol: float = SOLVER_TOL,
                start: NDArray[np.float64] | None = None
                ) -> tuple[str, NDArray[np.float64] | None, list[NDArray[np.float64]]]:
    """``min c'x`` s.t. every cone; returns the status, ``x`` and the multipliers.

    The multipliers ``Z_j`` (matrices for PSD cones) satisfy ``c = sum_j Fx_j^T z_j`` at
    optimality, so ``c'x - sum_j <Z_j, S_j(x)>`` is a constant: the Lagrangian used
    by the certificate. The tight tolerance is loosened if the solver stalls.
    ``start``: a primal point to start from (the dense method uses it, for example the
    solution of a program with fewer rows; Clarabel starts on its own).
    """
    import clarabel
    import scipy.sparse as sp

    nvar = c.size
    b = np.concatenate([k.F0 for k in cones])
    A = Fd = None  # the rows for Clarabel (sparse) and for the dense method, each built when needed
    if all(isinstance(k.Fx, np.ndarray) for k in cones):
        Fd = np.vstack([k.Fx for k in cones])
        nnz = int(np.count_nonzero(Fd))
    else:
        A = -sp.vstack([sp.csc_matrix(k.Fx) if isinstance(k.Fx, np.ndarray) else k.Fx for k in cones]).tocsc()
        nnz = A.nnz
    if dense_shaped(nvar, b.size, nnz):
        Fdense = Fd if Fd is not None else -A.toarray()
        status, x, z = _dense(c, b, Fdense, cones, tol, start)
        if start is not None and not (status in OK and x is not None):  # the start did not help: once cold
            status, x, z = _dense(c, b, Fdense, cones, tol, None)
        if status in OK and x is not None and z is not None:
            _count(DENSE_NAME)
            return status, x, _split_duals(z, cones)
    if A is None:
        A = -sp.csc_matrix(Fd)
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
        if A.nnz >= SUPERNODAL_MIN_NNZ:
            # Programs whose constraint rows all depend on all variables (the frequency-sampled programs of
            # coupled robots): the supernodal LDL does the dense part of the KKT factorization with blocked
            # kernels, about twice as fast here as the default scalar one; one thread, so results do not
            # depend on the machine's load.
            st.direct_solve_method = "faer"
            st.max_threads = 1
        st.max_iter = 300
        sol = clarabel.DefaultSolver(P, np.asarray(c, dtype=float), A, b, kcones, st).solve()
        status = _STATUS.get(str(sol.status), "solver_error")
        if status in OK or status in INFEASIBLE:
            break
    _count(CLARABEL_NAME)
    if status not in OK or sol is None:
        return status, None, []
    return status, np.asarray(sol.x, dtype=float), _split_duals(np.asarray(sol.z, dtype=float), cones)


def dense_shaped(nvar: int, rows: int, nnz: int) -> bool:
    """Whether a program goes to the dense interior-point method of :mod:`admittance._ipm`.

    Few variables, many rows per variable, and rows that depend on most variables:
    the frequency-sampled programs of (14) (:mod:`admittance.feedforward.blocks`).

    Parameters
    ----------
    nvar : int
        Number of variables.
    rows : int
        Number of cone rows.
    nnz : int
        Nonzeros of the constraint matrix.
    """
    from ._ipm import DENSE_MAX_VARS, DENSE_MIN_DENSITY, DENSE_MIN_ROWS_PER_VAR

    return (0 < nvar <= DENSE_MAX_VARS and rows >= DENSE_MIN_ROWS_PER_VAR * nvar
            and nnz >= DENSE_MIN_DENSITY * rows * nvar)


def _dense(c: NDArray[np.float64], F0: NDArray[np.float64], Fx: NDArray[np.float64], cones: list[Cone],
           tol: float, start: NDArray[np.float64] | None
           ) -> tuple[str, NDArray[np.float64] | None, NDArray[np.float64] | None]:
    from ._ipm import DenseCones, dense_solve

    spec = DenseCones(tuple(k.kind for k in cones), tuple(k.F0.size for k in cones), tuple(k.k for k in cones))
    return dense_solve(np.asarray(c, dtype=float), F0, Fx, spec, tol, start)


def _split_duals(z: NDArray[np.float64], cones: list[Cone]) -> list[NDArray[np.float64]]:
    """The stacked multipliers, one per cone (PSD ones as symmetric matrices)."""
    duals, off = [], 0
    for k in cones:
        zk = z[off: off + k.F0.size]
        off += k.F0.size
        duals.append(_smat(zk, k.k) if k.kind == "psd" else zk)
    return duals
