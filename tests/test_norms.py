"""Exact H-infinity and H2 norms: hand-derived cases, SLICOT AB13DD, Gramians, grid bounds.

Every reference value states its source and carries an explicit ``rtol``.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import slycot
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from admittance import InvalidInputError, UnstableSystemError
from admittance._lti import SS
from admittance._response import HessenbergResponse
from admittance.analysis import h2_norm, hinf_norm
from admittance.analysis._levelset import (
    BATCH_ORDER,
    CrossingSolver,
    FrequencyResponse,
    GainCrossingSolver,
    _pencil_blocks,
    balance,
    gains,
    maximize_on_axis,
)
from admittance.analysis._levelset import sigma_max as sigma_max_of


def random_stable(seed: int, n: int, p: int, m: int, with_d: bool) -> SS:
    """A random stable realization whose slowest pole is at least 0.05 left of the axis."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A -= (max(np.linalg.eigvals(A).real) + rng.uniform(0.05, 1.0)) * np.eye(n)
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, m)) if with_d else np.zeros((p, m))
    return SS(A, B, C, D)


def ab13dd(sys: SS) -> tuple[float, float]:
    """Reference: SLICOT AB13DD (Bruinsma-Steinbuch with structured Hamiltonian eigensolver)."""
    A, B, C, D = sys
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    g, w = slycot.ab13dd("C", "I", "N", "D", n, m, p, A, np.eye(n), B, C, D)
    return float(g), float(w)


def sigma_max(sys: SS, w: float) -> float:
    A, B, C, D = sys
    if math.isinf(w):
        return float(np.linalg.norm(D, 2))
    return float(np.linalg.norm(C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D, 2))


def pole_grid(A: np.ndarray, num: int = 5000) -> np.ndarray:
    """``num`` log-spaced frequencies over the pole moduli, two decades beyond on each side."""
    mag = np.abs(np.linalg.eigvals(A))
    mag = mag[mag > 0]
    return np.geomspace(mag.min() / 100, mag.max() * 100, num)


def grid_response(sys: SS, ws: np.ndarray) -> np.ndarray:
    """``G(j w) - D`` for every ``w`` in ``ws``, stacked (``len(ws) x p x m``)."""
    A, B, C, _ = sys
    M = 1j * ws[:, None, None] * np.eye(A.shape[0]) - A
    return C @ np.linalg.solve(M, np.broadcast_to(B, (ws.size,) + B.shape))


def near_feedthrough(seed: int, n: int, p: int, m: int, ratio: float, c_decades: float) -> tuple[SS, float]:
    """A random stable system with ``sigma_max(D) = ratio * (its dense-grid peak)``, and that peak.

    The columns of ``C`` are scaled by ``10^U(-1, c_decades)`` (badly scaled
    realizations, as in the missed-peak regression); ``D`` is a random matrix
    scaled by bisection on every tenth grid point (the peak depends on the
    scale), so ``ratio`` holds to about the grid's resolution.
    """
    A, B, C, D0 = random_stable(seed, n, p, m, with_d=True)
    rng = np.random.default_rng(seed + 1)
    C = C * 10.0 ** rng.uniform(-1.0, c_decades, n)[None, :]
    ws = np.concatenate(([0.0], pole_grid(A)))
    H = grid_response(SS(A, B, C, D0), ws)
    s0 = float(np.linalg.norm(D0, 2))

    def peak(beta: float, every: int = 10) -> float:
        return max(float(np.linalg.svd(H[::every] + beta * D0, compute_uv=False)[:, 0].max()), beta * s0)

    lo, hi = 0.0, 1.0
    while hi * s0 < ratio * peak(hi):
        hi *= 2.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if mid * s0 < ratio * peak(mid) else (lo, mid)
    return SS(A, B, C, hi * D0), peak(hi, every=1)


near_feedthrough_systems = st.builds(
    near_feedthrough,
    seed=st.integers(0, 2**32 - 2),
    n=st.integers(1, 8),
    p=st.integers(1, 3),
    m=st.integers(1, 3),
    ratio=st.floats(0.97, 0.999),
    c_decades=st.sampled_from([0.0, 3.0]),
)

systems = st.builds(
    random_stable,
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 8),
    p=st.integers(1, 3),
    m=st.integers(1, 3),
    with_d=st.booleans(),
)


# --- the pencil ---------------------------------------------------------------------------


@pytest.mark.parametrize("route", ["hamiltonian", "reciprocal", "qz"])
@pytest.mark.parametrize("seed", range(4))
def test_pencil_eigenvalue_at_singular_frequency(route, seed):
    """Sign conventions of the extended Hamiltonian pencil, checked on each route.

    Choose a random symmetric weight ``Pi = [[Q, S], [S', R]]`` and ``w0``; with
    ``mu = lambda_min(Psi(j w0))``, the weight ``[[Q, S], [S', R - mu I]]`` makes
    ``Psi(j w0)`` singular, so ``w0`` must be among the crossings (reference: the
    construction itself, rtol 1e-9).
    """
    sys = random_stable(seed, 5, 3, 2, with_d=seed % 2 == 1)
    rng = np.random.default_rng(100 + seed)
    Q = rng.standard_normal((3, 3))
    Q = Q + Q.T
    S = rng.standard_normal((3, 2))
    R = rng.standard_normal((2, 2))
    R = R + R.T
    w0 = 0.7
    G = FrequencyResponse(sys)(w0)
    Psi = G.conj().T @ Q @ G + G.conj().T @ S + S.T @ G + R
    mu = np.linalg.eigvalsh(Psi)[0]
    solver = CrossingSolver(balance(sys), route=route)
    w = solver(Q, S, R - mu * np.eye(2))
    assert solver.routes == [route]
    assert np.min(np.abs(w - w0)) <= 1e-9 * w0


def test_pencil_routes_agree():
    """The three routes return the same crossings (reference: QZ on the full pencil, rtol 1e-8)."""
    sys = balance(random_stable(7, 6, 2, 2, with_d=True))
    g, _ = hinf_norm(sys)
    level = 0.6 * g
    args = (np.eye(2) / level, np.zeros((2, 2)), -level * np.eye(2))
    ref = CrossingSolver(sys, route="qz")(*args)
    assert ref.size >= 1
    for route in ("hamiltonian", "reciprocal"):
        np.testing.assert_allclose(CrossingSolver(sys, route=route)(*args), ref, rtol=1e-8)


# --- H-infinity: hand-derived values --------------------------------------------------------


def test_first_order_lag():
    """``1/(s+1)``: ``|G(jw)| = 1/sqrt(1 + w^2)``, peak 1 at ``w = 0`` (hand, rtol 1e-12)."""
    g, w = hinf_norm(control.tf(1, [1, 1]))
    assert g == pytest.approx(1.0, rel=1e-12)
    assert w == 0.0


@pytest.mark.parametrize("zeta", [0.5, 0.1, 0.01, 0.001])
def test_second_order_resonance(zeta):
    """``1/(s^2 + 2 zeta s + 1)``: peak ``1/(2 zeta sqrt(1 - zeta^2))`` at ``w = sqrt(1 - 2 zeta^2)``.

    Hand derivation: ``|G|^-2 = (1 - w^2)^2 + 4 zeta^2 w^2`` is minimal at
    ``w^2 = 1 - 2 zeta^2`` with value ``4 zeta^2 (1 - zeta^2)``. rtol 1e-10 on
    the value; the frequency is flat to first order, so rtol 1e-5 on it.
    """
    g, w = hinf_norm(control.tf(1, [1, 2 * zeta, 1]))
    assert g == pytest.approx(1 / (2 * zeta * math.sqrt(1 - zeta**2)), rel=1e-10)
    assert w == pytest.approx(math.sqrt(1 - 2 * zeta**2), rel=1e-5)


def test_static_gain_nonsquare():
    """``n = 0``: the norm is ``sigma_max(D)``, at infinity by convention (numpy SVD, rtol 1e-14)."""
    D = np.array([[1.0, 2.0, 0.0], [0.0, -1.0, 3.0]])
    g, w = hinf_norm(SS(np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((2, 0)), D))
    assert g == pytest.approx(np.linalg.svd(D, compute_uv=False)[0], rel=1e-14)
    assert w == math.inf


def test_peak_at_infinity():
    """``(2s + 1)/(s + 1)``: ``|G|^2 = (4 w^2 + 1)/(w^2 + 1)`` increases to 4: (2, inf) (hand, rtol 1e-12)."""
    g, w = hinf_norm(control.tf([2, 1], [1, 1]))
    assert g == pytest.approx(2.0, rel=1e-12)
    assert w == math.inf


def test_all_pass_reports_infinity_on_ties():
    """``(s - 1)/(s + 1)`` has ``|G| = 1`` everywhere; ties report ``inf`` (hand, rtol 1e-12)."""
    g, w = hinf_norm(control.tf([1, -1], [1, 1]))
    assert g == pytest.approx(1.0, rel=1e-12)
    assert w == math.inf


def test_one_output_two_inputs():
    """``[1/(s+1), 2/(s+3)]``: ``sigma^2 = 1/(1 + w^2) + 4/(9 + w^2)``, max ``13/9`` at 0.

    The shape python-control's no-slycot norm gets wrong (STYLE.md, point 11).
    Hand derivation, rtol 1e-12; and SLICOT AB13DD, rtol 1e-9.
    """
    sys = SS(np.diag([-1.0, -3.0]), np.eye(2), np.array([[1.0, 2.0]]), np.zeros((1, 2)))
    g, w = hinf_norm(sys)
    assert g == pytest.approx(math.sqrt(13) / 3, rel=1e-12)
    assert w == 0.0
    assert g == pytest.approx(ab13dd(sys)[0], rel=1e-9)


def test_strictly_proper_mimo():
    """``U diag(1/(s+1), 3/(s^2 + 0.2 s + 1)) V'`` with orthogonal ``U, V``: the norms of the channels.

    The second channel peaks at ``3/(2 * 0.1 * sqrt(0.99))`` at ``w = sqrt(0.98)``
    (the resonance formula above), which exceeds the first (1). Hand, rtol 1e-10.
    """
    A = np.array([[-1.0, 0, 0], [0, 0, 1], [0, -1, -0.2]])
    B = np.array([[1.0, 0], [0, 0], [0, 1]])
    C = np.array([[1.0, 0, 0], [0, 3, 0]])
    U = np.linalg.qr(np.random.default_rng(0).standard_normal((2, 2)))[0]
    V = np.linalg.qr(np.random.default_rng(1).standard_normal((2, 2)))[0]
    g, w = hinf_norm(SS(A, B @ V.T, U @ C, np.zeros((2, 2))))
    assert g == pytest.approx(3 / (0.2 * math.sqrt(0.99)), rel=1e-10)
    assert w == pytest.approx(math.sqrt(0.98), rel=1e-5)


def test_input_types_agree():
    """``control.StateSpace``, transfer function, ``SS`` and tuple give the same value (rtol 1e-13)."""
    tf = control.tf([1, 3], [1, 0.4, 4])
    ss = control.ss(tf)
    ref = hinf_norm(ss)
    for G in (tf, SS(ss.A, ss.B, ss.C, ss.D), (ss.A, ss.B, ss.C, ss.D)):
        g, w = hinf_norm(G)
        assert g == pytest.approx(ref[0], rel=1e-13)
        assert w == pytest.approx(ref[1], rel=1e-8)


def test_zero_system():
    """``C = 0``: ``G = D`` (hand, exact)."""
    assert hinf_norm(SS(-np.eye(2), np.ones((2, 1)), np.zeros((1, 2)), np.array([[0.5]]))) == (0.5, math.inf)


# --- H-infinity: unstable systems and bad input -----------------------------------------------


@pytest.mark.parametrize(
    ("tf", "pole_w"),
    [(control.tf(1, [1, -1]), 0.0), (control.tf(1, [1, 0, 1]), 1.0), (control.tf(1, [1, 0]), 0.0)],
    ids=["rhp", "axis-pair", "integrator"],
)
def test_unstable_raises_or_returns_inf(tf, pole_w):
    """Right half-plane and imaginary-axis poles: the norm is infinite (hand: the poles of ``tf``)."""
    with pytest.raises(UnstableSystemError, match=r"pole .* H-infinity norm is infinite"):
        hinf_norm(tf)
    g, w = hinf_norm(tf, unstable="inf")
    assert g == math.inf
    assert w == pytest.approx(pole_w, abs=1e-12)


@pytest.mark.parametrize("kwargs", [{"rtol": 0.0}, {"rtol": 0.5}, {"unstable": "ignore"}])
def test_bad_arguments(kwargs):
    with pytest.raises(InvalidInputError):
        hinf_norm(control.tf(1, [1, 1]), **kwargs)


# --- H-infinity: cross-checks -----------------------------------------------------------------


@pytest.mark.slow
@settings(max_examples=60, deadline=None)
@given(systems)
def test_hinf_matches_ab13dd(sys):
    """Random stable systems, ``p != m`` and ``D = 0`` included: SLICOT AB13DD, rtol 1e-9.

    Both methods certify about 1e-10; the returned frequency reproduces the value.
    """
    g, w = hinf_norm(sys)
    ref, _ = ab13dd(sys)
    assert g == pytest.approx(ref, rel=1e-9)
    assert sigma_max(sys, w) == pytest.approx(g, rel=1e-12)


@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(systems)
def test_hinf_bounds_any_grid_estimate(sys):
    """The exact norm is at least the maximum over a dense grid (reference: the grid, rtol 1e-12)."""
    g, _ = hinf_norm(sys)
    grid = np.concatenate(([0.0], np.geomspace(1e-3, 1e3, 400), [math.inf]))
    est = max(sigma_max(sys, w) for w in grid)
    assert g >= est * (1 - 1e-12)


@pytest.mark.parametrize("n, p, m, with_d", [(1, 1, 1, True), (6, 2, 3, True), (12, 3, 1, False),
                                            (30, 3, 3, True), (45, 1, 2, True)])
def test_gain_crossings_match_the_general_pencil(n, p, m, with_d):
    """The H-infinity crossing solver equals CrossingSolver with the weight diag(I/g, -g I) (rtol 1e-8).

    Levels below, near and above the norm, and below sigma_max(D) (R' indefinite or nearly singular:
    then both take the same fallback route).
    """
    sys = balance(random_stable(100 + n, n, p, m, with_d))
    g = ab13dd(sys)[0]
    sd = float(np.linalg.norm(sys.D, 2))
    fast, ref = GainCrossingSolver(sys), CrossingSolver(sys)
    for level in (0.3 * g, 0.9 * g, g * (1 + 1e-6), 1.5 * g, 0.5 * sd + 1e-3, sd * (1 + 1e-9)):
        if not level > 0:
            continue
        w = fast(level)
        w_ref = ref(np.eye(p) / level, np.zeros((p, m)), -level * np.eye(m))
        assert fast.routes[-1] == ref.routes[-1]
        assert w.shape == w_ref.shape, (level, w, w_ref)
        np.testing.assert_allclose(w, w_ref, rtol=1e-8)
    assert fast(g * (1 + 1e-6)).size == 0 or all(
        sigma_max(sys, x) < g * (1 + 1e-6) for x in fast(g * (1 + 1e-6)))


@pytest.mark.parametrize("n", [1, 3, BATCH_ORDER, BATCH_ORDER + 1, 40])
def test_batched_gains_match_pointwise(n):
    """gains() (batched dense LU up to BATCH_ORDER states) equals sigma_max(G(jw)) one at a time, rtol 1e-12."""
    sys = random_stable(7 * n, n, 2, 3, with_d=True)
    fr = HessenbergResponse(sys)
    ws = [math.inf, 0.0, 1e-3, 0.37, 1.0, 12.5, 1e4]
    got = gains(fr, ws)
    assert got == pytest.approx([sigma_max(sys, w) for w in ws], rel=1e-12)


def test_batched_gains_at_an_exactly_singular_frequency():
    """A pole at +-j (not stable, but the evaluator must not fail): nan at w = 1, values elsewhere."""
    sys = SS(np.array([[0.0, 1.0], [-1.0, 0.0]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]),
             np.zeros((1, 1)))
    got = gains(HessenbergResponse(sys), [0.0, 1.0, 2.0, math.inf])
    assert math.isnan(got[1])
    assert [got[0], got[2], got[3]] == pytest.approx([1.0, 1.0 / 3.0, 0.0], rel=1e-14, abs=1e-300)


def _modal(seed: int, n: int) -> SS:
    """Lightly damped modes (damping 0.01..0.2, 0.1..100 rad/s) in a random well-conditioned basis."""
    rng = np.random.default_rng(seed)
    A = np.zeros((n, n))
    for i in range(n // 2):
        w, z = 10 ** rng.uniform(-1, 2), 10 ** rng.uniform(-2, -0.7)
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[0.0, 1.0], [-w * w, -2 * z * w]]
    if n % 2:
        A[-1, -1] = -rng.uniform(0.1, 10)
    Q = np.linalg.qr(rng.standard_normal((n, n)))[0]
    return SS(Q @ A @ Q.T, rng.standard_normal((n, 3)), rng.standard_normal((3, n)), rng.standard_normal((3, 3)))


@pytest.mark.slow
@pytest.mark.parametrize("family", ["random", "modal"])
@pytest.mark.parametrize("n", [25, 60, 100])
def test_hinf_matches_ab13dd_at_benchmark_orders(family, n):
    """The orders of ``benchmarks/bench_analysis.py`` (per-frequency Hessenberg evaluations, resonance
    starts), random and lightly damped: SLICOT AB13DD, rtol 1e-9; the frequency reproduces the value."""
    for seed in range(3):
        sys = random_stable(seed, n, 3, 3, with_d=True) if family == "random" else _modal(seed, n)
        g, w = hinf_norm(sys)
        assert g == pytest.approx(ab13dd(sys)[0], rel=1e-9)
        assert sigma_max(sys, w) == pytest.approx(g, rel=1e-10)


def test_hinf_matches_python_control_with_slycot():
    """``control.norm(sys, "inf", method="slycot")`` (AB13DD), rtol 1e-8 (its default tol is 1e-10 relative)."""
    sys = random_stable(3, 6, 2, 3, with_d=True)
    ref = control.norm(control.ss(*sys), "inf", method="slycot")
    assert hinf_norm(sys)[0] == pytest.approx(ref, rel=1e-8)


def test_lightly_damped_high_order():
    """Ten modes with damping 1e-3 in a random orthogonal basis: AB13DD, rtol 1e-8."""
    rng = np.random.default_rng(5)
    blocks = [np.array([[0.0, 1.0], [-w**2, -2e-3 * w]]) for w in np.geomspace(0.1, 10, 10)]
    A = np.zeros((20, 20))
    for i, blk in enumerate(blocks):
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = blk
    Q = np.linalg.qr(rng.standard_normal((20, 20)))[0]
    sys = SS(Q @ A @ Q.T, rng.standard_normal((20, 2)), rng.standard_normal((2, 20)), np.zeros((2, 2)))
    assert hinf_norm(sys)[0] == pytest.approx(ab13dd(sys)[0], rel=1e-8)


# --- H-infinity: a peak the first level used to miss --------------------------------------

# A closed-loop map from a feed-forward design (two-mass joints, LQR): 8 states, 2 inputs,
# 6 outputs, D != 0. sigma_max(G(jw)) exceeds sigma_max(D) = 12.4576 on (1.590, 4.675e4) and
# peaks at 12.7555 near 2.2189 rad/s, above every pole modulus (0.22 .. 1.37). The old
# candidates all lay below sigma_max(D), so the first level was sigma_max(D) (1 + 1e-10); on the
# reciprocal route the crossing near 4.675e4 became a pair colliding at the origin, computed
# as a real pair and dropped, and with the single crossing 1.59 the iteration stopped at
# sigma_max(D). SLICOT AB13DD (slycot 0.6) returns the same wrong value.
_MISSED_A = [
    [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
    [-1.9352296275796403, 0.2992086935814597, -2.199352390065566, -0.4555221594763198, 1.5619255530205596, 0.3810883088572234, 1.9282032770390662, 0.4869030535316894],
    [0.09640187617343692, -0.12650374484033167, 0.026363264302061193, -0.3715809835225329, 0.3717559627570853, -1.8666020036900548, -0.7192006234824478, -1.748564536365609],
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
    [0.0, 0.0, 0.0, 0.0, -0.3731367001731603, 0.6816396487043195, -0.26808577114050275, 0.034262361720655166],
    [0.0, 0.0, 0.0, 0.0, 0.46932269514366143, -1.9980803689762385, -0.6949175229936561, -2.125186992784572],
]
_MISSED_B = [
    [0.0, 0.0],
    [0.0, 0.0],
    [0.8347428356464277, -0.3358948496237403],
    [-0.3358948496237356, 1.3716694684133723],
    [0.0, 0.0],
    [0.0, 0.0],
    [0.8317502373018033, -0.33660639067122733],
    [-0.3366063906712274, 1.3751044092555715],
]
_MISSED_C = [
    [924.2926796103174, 0.0, 0.0, 0.0, -924.2926796103174, 0.0, 0.0, 0.0],
    [0.0, 924.2926796103174, 0.0, 0.0, 0.0, -924.2926796103174, 0.0, 0.0],
    [0.0, 0.0, 9.947287822899392, 0.0, 0.0, 0.0, -9.947287822899392, 0.0],
    [0.0, 0.0, 0.0, 9.947287822899392, 0.0, 0.0, 0.0, -9.947287822899392],
    [-0.3129104435828797, 0.06555379952084424, -0.4468770463568878, 0.1658810909555088, 1.6723831150874975, -0.6349699667653151, 1.4367593679331194, -0.4721929826658763],
    [-0.24562873090812315, -0.6630368082534244, -0.12242365198583678, -2.9691101141990592, 4.4382434119465355, -17.90242320974128, -5.948536722795471, -16.701107513778307],
]
_MISSED_D = [
    [0.0, 0.0],
    [0.0, 0.0],
    [0.0, 0.0],
    [0.0, 0.0],
    [-0.3910883022639024, 0.41388797365642993],
    [-2.8132649497931497, 12.125804003969217],
]


def missed_peak_system() -> SS:
    return SS(*(np.array(M) for M in (_MISSED_A, _MISSED_B, _MISSED_C, _MISSED_D)))


def test_missed_peak_beyond_the_poles():
    """The regression: the peak at 2.2189 rad/s, not ``sigma_max(D)`` at infinity.

    Reference: bounded scalar maximization of ``sigma_max(G(jw))`` (numpy SVD of a dense solve)
    on [2.1, 2.3], around the maximum of a 2001-point grid on [2, 2.5], xatol 1e-12; rtol 1e-9
    on the value, 1e-5 on the (flat) frequency.
    """
    sys = missed_peak_system()
    ws = np.linspace(2.0, 2.5, 2001)
    assert ws[np.argmax([sigma_max(sys, w) for w in ws])] == pytest.approx(2.219, abs=2e-3)
    opt = minimize_scalar(lambda w: -sigma_max(sys, w), bounds=(2.1, 2.3), method="bounded",
                          options={"xatol": 1e-12})
    ref, w_ref = -float(opt.fun), float(opt.x)
    g, w = hinf_norm(sys)
    assert g == pytest.approx(ref, rel=1e-9)
    assert g > 1.02 * np.linalg.norm(sys.D, 2)
    assert w == pytest.approx(w_ref, rel=1e-5)
    assert sigma_max(sys, w) == pytest.approx(g, rel=1e-12)


def test_crossing_near_infinity_is_kept():
    """At the level ``sigma_max(D) (1 + 1e-10)`` the crossing near infinity is reported.

    Reference: the sign changes of ``sigma_max(G(jw)) - level`` between 1.5901 and 1.5902 and
    between 46700 and 46800 (checked here). The default route must not be the reciprocal one
    (on it the far crossing collides at the origin): QZ on the original pencil places it to
    rtol 1e-4; the forced reciprocal route still reports it, at its modulus, within a factor 3.
    """
    sys = missed_peak_system()
    p, m = sys.D.shape
    level = float(np.linalg.norm(sys.D, 2)) * (1 + 1e-10)
    for lo, hi in ((1.5901, 1.5902), (46700.0, 46800.0)):
        assert (sigma_max(sys, lo) - level) * (sigma_max(sys, hi) - level) < 0
    args = (np.eye(p) / level, np.zeros((p, m)), -level * np.eye(m))
    solver = CrossingSolver(balance(sys))
    w = solver(*args)
    assert solver.routes == ["qz"]
    assert np.min(np.abs(w - 1.59014)) <= 1e-4
    assert np.min(np.abs(w / 46750.0 - 1)) <= 1e-3
    # The forced reciprocal route: there the far crossing is the pair +/- j/46750 colliding at the
    # origin, which rounding moves by up to sqrt(eps) * scale (module docstring; ``scale`` the
    # rounding scale of the reciprocal Hamiltonian). It must be reported, at a modulus within that
    # radius: where in it depends on the BLAS kernels (measured 1/|lambda| = 1.3e4 .. 6.1e5 rad/s
    # under Prescott, Sandybridge, Haswell; radius 1.1e-4 against deviations up to 5.6e-5).
    forced = CrossingSolver(balance(sys), route="reciprocal")
    w_rec = forced(*args)
    _, scale = forced._eliminate(_pencil_blocks(forced._reciprocal(), *args), True)
    radius = math.sqrt(np.finfo(float).eps) * scale
    assert 1 / 46750.0 < radius < 1e-2  # the test means something: the crossing is in the zone
    far = w_rec[w_rec > 100.0]
    assert far.size >= 1
    assert np.all(np.abs(1.0 / far - 1 / 46750.0) <= radius)


def hinf_level_set(sys: SS, candidates: list[float]):
    """The level-set kernel on ``sigma_max(G(jw))`` from the given start (as in ``hinf_norm``)."""
    p, m = sys.D.shape
    fr = FrequencyResponse(sys)
    solver = CrossingSolver(balance(sys))
    return maximize_on_axis(lambda w: sigma_max_of(fr(w)),
                            lambda g: solver(np.eye(p) / g, np.zeros((p, m)), -g * np.eye(m)),
                            candidates, lambda best: 1e-10 * best)


@pytest.mark.slow
@settings(max_examples=60, deadline=None)
@given(near_feedthrough_systems)
def test_hinf_bounds_dense_grid_near_feedthrough(case):
    """``sigma_max(D)`` at 0.97 .. 0.999 of the peak, non-square, badly scaled ``C`` included.

    Reference: the 5000-point log grid over the poles +/- 2 decades (and ``w = 0``), rtol 1e-9;
    the returned frequency reproduces the value (numpy SVD of a dense solve, rtol 1e-9).
    """
    sys, peak = case
    g, w = hinf_norm(sys)
    assert g >= peak * (1 - 1e-9)
    assert sigma_max(sys, w) == pytest.approx(g, rel=1e-9)


def badly_scaled(seed: int, n: int, p: int, m: int, c_decades: float, d_decades: float) -> SS:
    """``random_stable`` with the columns of ``C`` scaled by ``10^U(-1, c_decades)`` and ``D`` by ``10^-d_decades``."""
    A, B, C, D = random_stable(seed, n, p, m, with_d=True)
    rng = np.random.default_rng(seed + 1)
    return SS(A, B, C * 10.0 ** rng.uniform(-1.0, c_decades, n)[None, :], D * 10.0**-d_decades)


@pytest.mark.slow
@settings(max_examples=60, deadline=None)
@given(st.builds(badly_scaled, seed=st.integers(0, 2**32 - 2), n=st.integers(1, 8), p=st.integers(1, 3),
                 m=st.integers(1, 3), c_decades=st.floats(0.0, 4.0), d_decades=st.floats(0.0, 3.0)))
def test_level_set_from_feedthrough_start_finds_peak(sys):
    """The kernel started from ``w = inf`` alone: the first level is ``sigma_max(D) (1 + 1e-10)``.

    The hardest first level: ``sigma_max(G(jw))`` typically tends to ``sigma_max(D)`` from
    above, and the crossing near infinity is all the iteration has to go on (without the
    collision-zone test of ``_levelset`` the kernel lost it in about 15% of these systems). Reference: the 5000-point grid over the poles
    +/- 2 decades and ``w = 0``, rtol 1e-9; the result is certified.
    """
    ws = np.concatenate(([0.0], pole_grid(sys.A)))
    peak = float(np.linalg.svd(grid_response(sys, ws) + sys.D, compute_uv=False)[:, 0].max())
    res = hinf_level_set(sys, [math.inf])
    assert res.certified
    assert res.value >= peak * (1 - 1e-9)
    assert sigma_max(sys, res.frequency) == pytest.approx(res.value, rel=1e-9)

# --- H2 -----------------------------------------------------------------------------------


def test_h2_first_order():
    """``1/(s + a)``: ``||G||_2^2 = int |G|^2 dw / (2 pi) = 1/(2a)`` (hand, rtol 1e-13)."""
    assert h2_norm(control.tf(1, [1, 2])) ** 2 == pytest.approx(0.25, rel=1e-13)


def test_h2_second_order():
    """``wn^2/(s^2 + 2 zeta wn s + wn^2)``: ``||G||_2^2 = wn/(4 zeta)`` (Zhou-Doyle-Glover, rtol 1e-12)."""
    wn, zeta = 3.0, 0.2
    assert h2_norm(control.tf(wn**2, [1, 2 * zeta * wn, wn**2])) ** 2 == pytest.approx(wn / (4 * zeta), rel=1e-12)


@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(st.builds(random_stable, seed=st.integers(0, 2**32 - 1), n=st.integers(1, 8),
                 p=st.integers(1, 3), m=st.integers(1, 3), with_d=st.just(False)))
def test_h2_matches_python_control(sys):
    """python-control's Gramian (``control.gram``) and its ``h2`` norm (``control.norm(sys, 2)``), rtol 1e-9."""
    cs = control.ss(*sys)
    Wc = control.gram(cs, "c")
    ref_gram = math.sqrt(np.trace(sys.C @ Wc @ sys.C.T))
    ref_norm = control.norm(cs, 2, method="scipy")
    g = h2_norm(sys)
    assert g == pytest.approx(ref_gram, rel=1e-9)
    assert g == pytest.approx(ref_norm, rel=1e-9)


def test_h2_static_zero():
    """No states and ``D = 0``: the zero system (exact)."""
    assert h2_norm(SS(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), np.zeros((1, 2)))) == 0.0


def test_h2_feedthrough_is_infinite():
    with pytest.raises(InvalidInputError, match="H2 norm of G is infinite"):
        h2_norm(control.tf([1, 1], [1, 2]))


def test_h2_unstable():
    with pytest.raises(UnstableSystemError, match=r"pole .* H2 norm is infinite"):
        h2_norm(control.tf(1, [1, -0.5]))


# --- hinf_upper_bound: the certified check used for large Theorem 2 realizations -----------------


@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 12))
def test_upper_bound_brackets_the_norm(seed, n):
    from admittance.analysis.norms import hinf_upper_bound

    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A -= (np.linalg.eigvals(A).real.max() + rng.uniform(0.05, 2.0)) * np.eye(n)
    G = (A, rng.standard_normal((n, 2)), rng.standard_normal((3, n)), 0.3 * rng.standard_normal((3, 2)))
    g, _ = hinf_norm(G)
    bound, sampled = hinf_upper_bound(G, 2.0 * g)
    assert sampled <= g * (1 + 1e-9)
    assert bound is not None and g <= bound <= 2.0 * g
    # Below the norm no bound exists.
    assert hinf_upper_bound(G, 0.999 * g)[0] is None


def test_upper_bound_of_a_tiny_difference_with_large_internal_gains():
    # A realization with gains of order 1e4 whose transfer matrix is 1e-12 (two branches that cancel
    # to rounding, as in the Theorem 2 differences, after embedded_difference): certified at a level
    # close to the sampled value, far below the tolerance it is asked for.
    from admittance.analysis.norms import hinf_upper_bound

    A = np.array([[-1.0, 1e-12], [0.0, -2.0]])
    G = (A, np.array([[0.0], [1e2]]), np.array([[1e2, 0.0]]), np.zeros((1, 1)))
    g, _ = hinf_norm(G)
    bound, sampled = hinf_upper_bound(G, 1e-6)
    assert bound is not None and g <= bound <= 10 * g * (1 + 1e-9) < 1e-6
    with pytest.raises(InvalidInputError):
        hinf_upper_bound(G, -1.0)
