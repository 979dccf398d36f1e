"""The dense interior-point method (:mod:`admittance._ipm`) against Clarabel, and its cone algebra.

Reference: Clarabel (the package's general conic solver) on the same programs, to
the solvers' tolerance; the cone identities of Nesterov-Todd scaling
(Vandenberghe, *The CVXOPT linear and quadratic cone program solvers*, 2010,
section 4) to rounding.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from admittance import _conic
from admittance._conic import Cone, conic_solve, make_cone
from admittance._ipm import DenseCones, dense_solve
from admittance._ipm_cones import PSD as _PSD
from admittance._ipm_cones import SOC as _SOC
from admittance._ipm_cones import Nonneg as _Nonneg


def _clarabel(c, cones, tol=1e-10):
    """Clarabel alone (the dense route switched off)."""
    import clarabel

    A = -sp.vstack([sp.csr_matrix(k.Fx) for k in cones]).tocsc()
    b = np.concatenate([k.F0 for k in cones])
    make = {"eq": clarabel.ZeroConeT, "nonneg": clarabel.NonnegativeConeT, "soc": clarabel.SecondOrderConeT,
            "psd": clarabel.PSDTriangleConeT}
    st_ = clarabel.DefaultSettings()
    st_.verbose = False
    st_.tol_gap_abs = st_.tol_gap_rel = st_.tol_feas = tol
    sol = clarabel.DefaultSolver(sp.csc_matrix((c.size, c.size)), c, A, b,
                                 [make[k.kind](k.k if k.kind == "psd" else k.F0.size) for k in cones], st_).solve()
    return str(sol.status), np.asarray(sol.x), float(sol.obj_val)


def _random_program(seed: int, nvar: int = 12, with_eq: bool = True) -> tuple[np.ndarray, list[Cone]]:
    """A strictly feasible, bounded program: min t s.t. norm-like LMIs, SOCs and orthant rows at a known point.

    Every cone is centred at a random interior point ``x0`` (so the program is
    strictly feasible) and ``t`` enters every cone as its identity direction
    (so the objective ``t`` is bounded below by ``-max`` of the cones' margins).
    """
    rng = np.random.default_rng(seed)
    x0 = rng.normal(size=nvar)
    x0[0] = 0.0
    cols = np.arange(nvar)
    cones: list[Cone] = []
    for _ in range(int(rng.integers(2, 6))):
        k = int(rng.integers(2, 7))
        Sx = rng.normal(size=(nvar, k, k))
        Sx = Sx + np.swapaxes(Sx, 1, 2)
        Sx[0] = np.eye(k)
        B = rng.normal(size=(k, k))
        S0 = B @ B.T + 0.1 * np.eye(k) - np.tensordot(x0, Sx, 1)
        cones.append(make_cone("psd", S0, Sx, cols, nvar))
    for _ in range(int(rng.integers(1, 4))):
        d = int(rng.integers(3, 9))
        Sx = rng.normal(size=(nvar, d))
        Sx[0] = np.r_[1.0, np.zeros(d - 1)]
        v = rng.normal(size=d)
        v[0] = np.linalg.norm(v[1:]) + rng.uniform(0.1, 1.0)
        cones.append(make_cone("soc", v - x0 @ Sx, Sx, cols, nvar))
    d = int(rng.integers(1, 6))
    Sx = rng.normal(size=(nvar, d))
    Sx[0] = 1.0
    cones.append(make_cone("nonneg", rng.uniform(0.1, 1.0, d) - x0 @ Sx, Sx, cols, nvar))
    if with_eq:
        Sx = rng.normal(size=(nvar, 2))
        Sx[0] = 0.0
        cones.append(make_cone("eq", -(x0 @ Sx), Sx, cols, nvar))
    c = np.zeros(nvar)
    c[0] = 1.0
    c[1:] = 0.1 * rng.normal(size=nvar - 1)
    return c, cones


def _dense(c, cones, tol=1e-9):
    Fx = np.vstack([np.asarray(sp.csr_matrix(k.Fx).todense()) for k in cones])
    F0 = np.concatenate([k.F0 for k in cones])
    spec = DenseCones(tuple(k.kind for k in cones), tuple(k.F0.size for k in cones), tuple(k.k for k in cones))
    return dense_solve(c, F0, Fx, spec, tol), Fx, F0


def _in_cone(kind: str, v: np.ndarray, k: int, tol: float) -> bool:
    if kind == "eq":
        return True
    if kind == "nonneg":
        return bool(np.all(v >= -tol))
    if kind == "soc":
        return bool(v[0] >= np.linalg.norm(v[1:]) - tol)
    return bool(np.linalg.eigvalsh(_conic._smat(v, k))[0] >= -tol)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), with_eq=st.booleans())
def test_dense_method_matches_clarabel_and_returns_feasible_multipliers(seed: int, with_eq: bool) -> None:
    c, cones = _random_program(seed, with_eq=with_eq)
    (status, x, z), Fx, F0 = _dense(c, cones)
    cstatus, _, cobj = _clarabel(c, cones)
    if cstatus != "Solved":  # unbounded draws (a direction of recession): nothing to compare
        return
    assert status in ("optimal", "optimal_inaccurate")
    assert abs(c @ x - cobj) <= 1e-6 * max(1.0, abs(cobj))
    # Primal: F0 + Fx x in the cones; dual: Fx^T z = c, z in the cones; no duality gap.
    s, off = F0 + Fx @ x, 0
    for k in cones:
        d = k.F0.size
        assert _in_cone(k.kind, s[off:off + d], k.k, 1e-7)
        if k.kind == "eq":
            assert np.abs(s[off:off + d]).max() <= 1e-7
        assert _in_cone(k.kind, z[off:off + d], k.k, 1e-12)
        off += d
    assert np.linalg.norm(Fx.T @ z - c) <= 1e-7 * max(1.0, np.linalg.norm(c))
    assert abs(-F0 @ z - c @ x) <= 1e-6 * max(1.0, abs(cobj))


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), with_eq=st.booleans())
def test_a_warm_start_from_the_program_without_its_last_cones_reaches_the_same_optimum(seed: int,
                                                                                    with_eq: bool) -> None:
    # The cutting-plane use: the solution of the program with fewer cones (on their boundary, infeasible
    # for the added ones) starts the full program; the start changes the path, not the answer.
    c, cones = _random_program(seed, with_eq=with_eq)
    cstatus, _, cobj = _clarabel(c, cones)
    if cstatus != "Solved":
        return
    fewer = [k for k in cones if k.kind != "psd"] + [k for k in cones if k.kind == "psd"][:1]
    (st0, x0, _), _, _ = _dense(c, fewer)
    if x0 is None:  # the smaller program may be unbounded: no start to give
        return
    Fx = np.vstack([np.asarray(sp.csr_matrix(k.Fx).todense()) for k in cones])
    F0 = np.concatenate([k.F0 for k in cones])
    spec = DenseCones(tuple(k.kind for k in cones), tuple(k.F0.size for k in cones), tuple(k.k for k in cones))
    status, x, z = dense_solve(c, F0, Fx, spec, 1e-9, start=x0)
    assert status in ("optimal", "optimal_inaccurate")
    assert abs(c @ x - cobj) <= 1e-6 * max(1.0, abs(cobj))
    s, off = F0 + Fx @ x, 0
    for k in cones:
        d = k.F0.size
        assert _in_cone(k.kind, s[off:off + d], k.k, 1e-7)
        off += d


def test_conic_solve_routes_dense_programs_and_falls_back_to_clarabel_when_infeasible() -> None:
    nvar, cols = 3, np.arange(3)
    assert not _conic.dense_shaped(nvar, 10, 30)  # too few rows per variable
    # u >= 1 and u <= -1 for u = x1 + 1e-3 (x0 + x2), repeated over many rows (every row on every
    # variable: dense-shaped): infeasible. The dense method stops without a solution and Clarabel's
    # infeasibility verdict is what conic_solve reports.
    rows = 40
    Sx = np.zeros((nvar, rows))
    u = np.array([1e-3, 1.0, 1e-3])
    Sx[:, : rows // 2], Sx[:, rows // 2:] = u[:, None], -u[:, None]
    S0 = -np.ones(rows)
    cone = make_cone("nonneg", S0, Sx, cols, nvar)
    assert _conic.dense_shaped(nvar, rows, int(np.count_nonzero(cone.Fx)))
    (status, x, _), _, _ = _dense(np.array([1.0, 0.0, 0.0]), [cone])
    assert status == "solver_error" and x is None
    status, x, duals = conic_solve(np.array([1.0, 0.0, 0.0]), [cone])
    assert status in _conic.INFEASIBLE


def test_nesterov_todd_scaling_identities() -> None:
    rng = np.random.default_rng(3)
    b, d, k = 3, 6, 4

    def soc_point() -> np.ndarray:
        v = rng.normal(size=(b, d))
        v[:, 0] = np.linalg.norm(v[:, 1:], axis=1) + rng.uniform(0.1, 1.0, b)
        return v.ravel()

    g = _SOC(np.arange(b * d).reshape(b, d))
    s, z = soc_point(), soc_point()
    lam = g.scale(s, z)
    np.testing.assert_allclose(g.w_t(z), lam, atol=1e-13)  # W z = lambda (W symmetric)
    np.testing.assert_allclose(g.winv_t(s), lam, atol=1e-13)  # W^{-T} s = lambda
    r = rng.normal(size=b * d)
    np.testing.assert_allclose(g.jordan(lam, g.jordan_solve(lam, r)), r, atol=1e-12)
    dd = 3.0 * rng.normal(size=b * d)
    a = 1.0 / g.step(lam, dd)
    assert g.margin(lam + 0.999 * a * dd) > 0 > g.margin(lam + 1.001 * a * dd)

    p = _PSD(np.arange(b * k * (k + 1) // 2).reshape(b, -1), k)

    def psd_point() -> np.ndarray:
        A = rng.normal(size=(b, k, k))
        return p.vec(A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(k))

    s, z = psd_point(), psd_point()
    lam = p.scale(s, z)
    np.testing.assert_allclose(p.winv_t(s), lam, atol=1e-12)
    np.testing.assert_allclose(p._congruence(np.swapaxes(p.R, -1, -2), z), lam, atol=1e-12)  # R^T Z R
    r = p.vec(p.mat(rng.normal(size=lam.size)))
    np.testing.assert_allclose(p.jordan(lam, p.jordan_solve(lam, r)), r, atol=1e-12)
    dd = rng.normal(size=lam.size)
    a = 1.0 / p.step(lam, dd)
    assert p.margin(lam + 0.999 * a * dd) > 0 > p.margin(lam + 1.001 * a * dd)
    # Scaled columns: the Frobenius products of the full matrices are the svec products.
    G = rng.normal(size=(lam.size, 5))
    p.prepare(G)
    X = p.scaled()
    np.testing.assert_allclose(X @ X.T, p.winv_t(G).T @ p.winv_t(G), atol=1e-10)

    q = _Nonneg(np.arange(5))
    s, z = rng.uniform(0.1, 2, 5), rng.uniform(0.1, 2, 5)
    lam = q.scale(s, z)
    np.testing.assert_allclose(q.w_t(z), lam)
    np.testing.assert_allclose(q.winv_t(s), lam)


@pytest.mark.parametrize("seed", [0, 1])
def test_dense_route_and_clarabel_agree_inside_conic_solve(seed: int) -> None:
    """A sampled-program-shaped instance (many rows, every one on every variable) through conic_solve."""
    c, cones = _random_program(seed, nvar=6, with_eq=False)
    rows = sum(k.F0.size for k in cones)
    reps = max(1, (8 * 6) // rows + 1)
    cones = cones * reps  # repeated rows: the same optimum, a dense-shaped program
    A = sp.vstack([sp.csr_matrix(k.Fx) for k in cones])
    assert _conic.dense_shaped(6, A.shape[0], A.nnz)
    status, x, duals = conic_solve(c, cones, 1e-9)
    cstatus, _, cobj = _clarabel(c, cones)
    assert cstatus in ("Solved", "AlmostSolved") and status == "optimal"  # repeated rows: degenerate
    assert abs(c @ x - cobj) <= 1e-6 * max(1.0, abs(cobj))
    resid = sum(k.Fx.T @ (_conic._svec(Z) if k.kind == "psd" else Z) for k, Z in zip(cones, duals)) - c
    assert np.linalg.norm(resid) <= 1e-7


def _embed(M: np.ndarray) -> np.ndarray:
    return np.block([[M.real, -M.imag], [M.imag, M.real]])


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_complex_hermitian_cones_are_detected_and_solved_like_the_real_embedding(seed: int) -> None:
    """LMIs on Hermitian matrices, posed as their real embeddings ``[[A, -B], [B, A]]`` (as (14)'s blocks are)."""
    from admittance._ipm import _kind

    rng = np.random.default_rng(seed)
    nvar, cols = 8, np.arange(8)
    x0 = rng.normal(size=nvar)
    x0[0] = 0.0
    cones = []
    for _ in range(3):
        N = int(rng.integers(2, 5))
        Sx = rng.normal(size=(nvar, N, N)) + 1j * rng.normal(size=(nvar, N, N))
        Sx = Sx + np.conj(np.swapaxes(Sx, 1, 2))
        Sx[0] = np.eye(N)
        B = rng.normal(size=(N, N)) + 1j * rng.normal(size=(N, N))
        S0 = B @ B.conj().T + 0.1 * np.eye(N) - np.tensordot(x0, Sx, 1)
        cone = make_cone("psd", _embed(S0), np.array([_embed(M) for M in Sx]), cols, nvar)
        assert _kind("psd", cone.k, cone.F0, cone.Fx) == "hpsd"
        cones.append(cone)
    P = rng.normal(size=(nvar, 4, 4))
    plain = make_cone("psd", np.eye(4), P + np.swapaxes(P, 1, 2), cols, nvar)
    assert _kind("psd", 4, plain.F0, plain.Fx) == "psd"  # a general symmetric LMI stays real
    c = np.zeros(nvar)
    c[0] = 1.0
    c[1:] = 0.1 * rng.normal(size=nvar - 1)
    (status, x, z), Fx, F0 = _dense(c, cones)
    cstatus, _, cobj = _clarabel(c, cones)
    if cstatus != "Solved":
        return
    assert status in ("optimal", "optimal_inaccurate")
    assert abs(c @ x - cobj) <= 1e-6 * max(1.0, abs(cobj))
    assert np.linalg.norm(Fx.T @ z - c) <= 1e-7
    off = 0
    for k in cones:  # the multipliers are embeddings too, and PSD
        Z = _conic._smat(z[off:off + k.F0.size], k.k)
        N = k.k // 2
        assert np.allclose(Z[:N, :N], Z[N:, N:], atol=1e-12) and np.allclose(Z[:N, N:], -Z[N:, :N], atol=1e-12)
        assert np.linalg.eigvalsh(Z)[0] >= -1e-12
        off += k.F0.size


@pytest.mark.parametrize("defective", [False, True])
def test_resolvent_family_agrees_with_dense_lu(defective: bool) -> None:
    """Modal evaluation (well-conditioned eigenvectors) and the Hessenberg path (a Jordan block) against LU."""
    from admittance._lti import SS, frequency_response
    from admittance._response import ResolventFamily

    rng = np.random.default_rng(7)
    n = 30
    A = rng.normal(size=(n, n)) - 6.0 * np.eye(n)
    if defective:  # a 3 x 3 Jordan block: eigenvectors numerically dependent
        A[:3, :3] = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -1.0]])
        A[3:, :3] = 0.0
    B, C, D = rng.normal(size=(n, 4)), rng.normal(size=(3, n)), rng.normal(size=(3, 4))
    ws = np.r_[0.0, np.logspace(-2, 3, 50), np.inf]
    fam = ResolventFamily(A, C)
    assert fam._modal is not defective
    ref = frequency_response(SS(A, B, C, D), ws)
    np.testing.assert_allclose(fam.values(B, D, ws), ref, rtol=0, atol=1e-9 * np.abs(ref).max())
