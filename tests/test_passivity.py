"""Exact passivity verdict and indices: hand derivations, LMI cross-checks, tightness, axis poles.

Every reference value states its source and carries an explicit tolerance.
"""

from __future__ import annotations

import dataclasses
import importlib
import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from admittance import InvalidInputError
from admittance._lti import SS
from admittance.analysis import PassivityResult, hinf_norm, passivity
from admittance.analysis._levelset import (
    CrossingSolver,
    FrequencyResponse,
    balance,
    maximize_on_axis,
    min_eig_hermitian_part,
)


def tf(num, den) -> SS:
    s = control.ss(control.tf(num, den))
    return SS(s.A, s.B, s.C, s.D)


def shifted(sys: SS, d: float) -> SS:
    """``G + d I``."""
    return SS(sys.A, sys.B, sys.C, sys.D + d * np.eye(sys.D.shape[0]))


def static(D) -> SS:
    D = np.atleast_2d(np.asarray(D, dtype=float))
    m = D.shape[0]
    return SS(np.zeros((0, 0)), np.zeros((0, m)), np.zeros((m, 0)), D)


def random_stable(seed: int, n: int, m: int, with_d: bool) -> SS:
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A -= (max(np.linalg.eigvals(A).real) + rng.uniform(0.05, 1.0)) * np.eye(n)
    D = rng.standard_normal((m, m)) if with_d else np.zeros((m, m))
    return SS(A, rng.standard_normal((n, m)), rng.standard_normal((m, n)), D)


def kyp_passive(seed: int, n: int, m: int, d: float) -> SS:
    """Positive real by construction: ``P = I`` certifies the KYP inequality.

    ``A + A' <= -0.1 I``, ``C = B'`` and ``D + D' >= 2 d I`` make
    ``[[A' + A, B - C'], [B' - C, -(D + D')]] <= 0``.
    """
    rng = np.random.default_rng(seed)
    L = rng.standard_normal((n, n)) / math.sqrt(n)
    K = rng.standard_normal((n, n))
    A = -(L @ L.T) - 0.05 * np.eye(n) + (K - K.T)
    B = rng.standard_normal((n, m))
    F = rng.standard_normal((m, m))
    D = d * np.eye(m) + 0.5 * (F - F.T)  # skew part adds nothing to D + D'
    return SS(A, B, B.T.copy(), D)


def response(sys: SS, w: float) -> np.ndarray:
    A, B, C, D = sys
    if math.isinf(w):
        return D.astype(complex)
    return C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D


GRID = np.concatenate(([0.0], np.geomspace(1e-3, 1e3, 600), [math.inf]))

stable_systems = st.builds(random_stable, seed=st.integers(0, 2**32 - 1), n=st.integers(1, 8),
                           m=st.integers(1, 3), with_d=st.booleans())


# --- hand-derived indices --------------------------------------------------------------------


def test_velocity_admittance_indices():
    """``G = s/(s^2 + 0.2 s + 1)``, the velocity admittance of mass 1, damper 0.2, spring 1.

    Hand: ``Re G(jw) = 0.2 w^2 / ((1 - w^2)^2 + 0.04 w^2) >= 0``, zero at ``w = 0``
    and ``w -> inf``: margin 0 and ``nu = 0`` (ties report ``inf``).
    ``1/G = s + 0.2 + 1/s``, so ``Re(1/G(jw)) = 0.2`` for all ``w``: ``rho = 0.2``
    (MATLAB's getPassiveIndex returns -Inf here). ``T = (1 - G)/(1 + G)`` has
    ``T(0) = T(inf) = 1``, ``|T| <= 1``: ``R = 1``. Tolerances: 1e-12 absolute on
    the margin, rtol 1e-9 on the indices.
    """
    r = passivity(tf([1, 0], [1, 0.2, 1]))
    assert r.passive
    assert r.margin == pytest.approx(0.0, abs=1e-12)
    assert r.frequency == math.inf
    assert r.input_index == pytest.approx(0.0, abs=1e-12)
    assert r.output_index == pytest.approx(0.2, rel=1e-9)
    assert r.relative_index == pytest.approx(1.0, rel=1e-9)


def test_paper_plant_admittance():
    """The paper's plant ``s/(m s^2 + b s + k)``, ``m = 1.2, b = 7.232, k = 10`` (Section IV).

    Hand: ``Re(1/G(jw)) = Re(m jw + b + k/(jw)) = b``, so ``rho = b = 7.232`` (rtol 1e-9).
    """
    r = passivity(tf([1, 0], [1.2, 7.232, 10.0]))
    assert r.passive
    assert r.output_index == pytest.approx(7.232, rel=1e-9)
    assert r.input_index == pytest.approx(0.0, abs=1e-12)


def test_first_order_lag_indices():
    """``G = 1/(s + 1)``.

    Hand: ``G + G^H = 2/(1 + w^2)`` decreases to 0: margin 0 at ``inf``, ``nu = 0``.
    ``Re(1/G(jw)) = Re(1 + jw) = 1``: ``rho = 1``. ``T = s/(s + 2)``,
    ``|T| = w/sqrt(w^2 + 4) -> 1``: ``R = 1``. rtol 1e-9 (abs 1e-12 at zero).
    """
    r = passivity(tf(1, [1, 1]))
    assert r.passive
    assert r.input_index == pytest.approx(0.0, abs=1e-12)
    assert r.frequency == math.inf
    assert r.output_index == pytest.approx(1.0, rel=1e-9)
    assert r.relative_index == pytest.approx(1.0, rel=1e-9)


def test_lead_indices():
    """``G = (s + 2)/(s + 1)``.

    Hand: ``Re G = (2 + w^2)/(1 + w^2)`` decreases to 1: margin 2 at ``inf``, ``nu = 1``.
    ``Re(1/G) = (2 + w^2)/(4 + w^2)`` increases from 1/2: ``rho = 1/2`` at ``w = 0``.
    ``T = -1/(2 s + 3)``: ``R = 1/3`` at ``w = 0``. rtol 1e-9.
    """
    r = passivity(tf([1, 2], [1, 1]))
    assert r.passive
    assert (r.margin, r.frequency) == (pytest.approx(2.0, rel=1e-9), math.inf)
    assert r.input_index == pytest.approx(1.0, rel=1e-9)
    assert (r.output_index, r.output_frequency) == (pytest.approx(0.5, rel=1e-9), 0.0)
    assert (r.relative_index, r.relative_frequency) == (pytest.approx(1 / 3, rel=1e-9), 0.0)


def test_double_lag_is_not_passive():
    """``G = 1/(s + 1)^2``.

    Hand: ``Re G = (1 - w^2)/(1 + w^2)^2`` is minimal at ``w^2 = 3``, value ``-1/8``:
    margin ``-1/4`` at ``sqrt(3)`` (rtol 1e-9; frequency rtol 1e-5, the minimum is
    flat). ``Re(1/G) = 1 - w^2 -> -inf``: ``rho = -inf``; ``R > 1``.
    """
    r = passivity(tf(1, [1, 2, 1]))
    assert not r.passive
    assert r.margin == pytest.approx(-0.25, rel=1e-9)
    assert r.frequency == pytest.approx(math.sqrt(3), rel=1e-5)
    assert r.output_index == -math.inf
    assert r.relative_index > 1
    assert "not passive" in r.reason


def test_zero_on_axis_away_from_origin():
    """``G = (s^2 + 1)/(s^2 + s + 1)``: a zero at ``s = +/-j``.

    Hand: ``Re G = (1 - w^2)^2 / ((1 - w^2)^2 + w^2) >= 0``, zero at ``w = 1``: margin 0
    there. ``1/G = 1 + s/(s^2 + 1)``, ``Re(1/G(jw)) = 1``: ``rho = 1``. Tolerances
    1e-12 absolute, rtol 1e-9.
    """
    r = passivity(tf([1, 0, 1], [1, 1, 1]))
    assert r.passive
    assert r.margin == pytest.approx(0.0, abs=1e-12)
    assert r.frequency == pytest.approx(1.0, rel=1e-6)
    assert r.output_index == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize(
    ("D", "margin", "rho", "R"),
    [
        ([[2.0]], 4.0, 0.5, 1 / 3),  # He D = 4, Re(1/2) = 1/2, |1 - 2|/|1 + 2|
        ([[1.0, 0.0], [0.0, 0.0]], 0.0, 1.0, 1.0),  # rho from the nonzero channel; T = diag(0, 1)
        ([[0.0, 1.0], [-1.0, 0.0]], 0.0, 0.0, 1.0),  # lossless gyrator: D'D = I, T orthogonal
    ],
    ids=["scalar", "singular", "gyrator"],
)
def test_static_gains(D, margin, rho, R):
    """Static gains, hand-derived (comments), rtol 1e-12 (abs 1e-14 at zero)."""
    r = passivity(static(D))
    assert r.passive
    assert r.margin == pytest.approx(margin, rel=1e-12, abs=1e-14)
    assert r.output_index == pytest.approx(rho, rel=1e-12, abs=1e-14)
    assert r.relative_index == pytest.approx(R, rel=1e-12)


def test_strictly_proper_mimo():
    """``U diag(s/(s^2 + 0.2 s + 1), 1/(s + 2)) U'`` with ``U`` orthogonal.

    Congruence by ``U`` preserves all indices. Hand: margin 0 at infinity (both
    channels), ``rho = min(0.2, Re(s + 2) = 2) = 0.2``, ``R = 1``. rtol 1e-9.
    """
    A = np.array([[0.0, 1.0, 0.0], [-1.0, -0.2, 0.0], [0.0, 0.0, -2.0]])
    B = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    C = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    U = np.linalg.qr(np.random.default_rng(2).standard_normal((2, 2)))[0]
    r = passivity(SS(A, B @ U.T, U @ C, np.zeros((2, 2))))
    assert r.passive
    assert r.margin == pytest.approx(0.0, abs=1e-12)
    assert r.output_index == pytest.approx(0.2, rel=1e-9)
    assert r.relative_index == pytest.approx(1.0, rel=1e-9)


# --- tightness ---------------------------------------------------------------------------------


def test_marginal_system_flips_under_small_negative_feedthrough():
    """Margin 0 (hand, above); ``-1e-6 I`` makes it ``-2e-6`` at infinity: not passive (rtol 1e-6)."""
    G = tf([1, 0], [1, 0.2, 1])
    r = passivity(shifted(G, -1e-6))
    assert not r.passive
    assert r.margin == pytest.approx(-2e-6, rel=1e-6)


def test_strictly_passive_survives_smaller_shift():
    """``G + 1e-6`` has margin ``2e-6`` (hand); after ``-1e-7`` it is ``1.8e-6``: still passive (rtol 1e-6)."""
    G = shifted(tf([1, 0], [1, 0.2, 1]), 1e-6)
    assert passivity(G).margin == pytest.approx(2e-6, rel=1e-6)
    r = passivity(shifted(G, -1e-7))
    assert r.passive
    assert r.margin == pytest.approx(1.8e-6, rel=1e-6)


@pytest.mark.slow
@settings(max_examples=30, deadline=None)
@given(stable_systems)
def test_verdict_flips_across_the_exact_margin(sys):
    """``G - (nu -/+ 1e-6 s) I`` with ``nu`` the input index and ``s = ||G||_inf``: passive / not passive.

    The shifted margins are ``+/-2e-6 s`` (reference: the computed margin itself,
    rtol 1e-3 on the shifted values), far outside the verdict tolerance ``1e-9 s``.
    """
    r = passivity(sys)
    s = max(hinf_norm(sys)[0], 1e-3)
    up, down = passivity(shifted(sys, -r.input_index + 1e-6 * s)), passivity(shifted(sys, -r.input_index - 1e-6 * s))
    assert up.passive and not down.passive
    assert up.margin == pytest.approx(2e-6 * s, rel=1e-3)
    assert down.margin == pytest.approx(-2e-6 * s, rel=1e-3)


# --- cross-checks ------------------------------------------------------------------------------


@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(stable_systems)
def test_indices_bound_the_grid(sys):
    """Exact extrema versus a dense grid (reference: the grid, rtol 1e-10).

    The margin and the output index are minima, so at most the grid's; the
    relative index is a maximum, so at least the grid's. The returned frequency
    reproduces the margin.
    """
    r = passivity(sys)
    m = sys.D.shape[0]
    He = [np.linalg.eigvalsh(response(sys, w) + response(sys, w).conj().T)[0] for w in GRID]
    assert r.margin <= min(He) + 1e-10 * max(1.0, abs(r.margin))
    G0 = response(sys, r.frequency)
    assert np.linalg.eigvalsh(G0 + G0.conj().T)[0] == pytest.approx(r.margin, rel=1e-9, abs=1e-12)
    if math.isfinite(r.output_index):
        rho = []
        for w in GRID:
            G = response(sys, w)
            if np.linalg.svd(G, compute_uv=False)[-1] > 1e-6:
                Gi = np.linalg.inv(G)
                rho.append(np.linalg.eigvalsh(Gi + Gi.conj().T)[0] / 2)
        if rho:
            assert r.output_index <= min(rho) + 1e-9 * max(1.0, abs(r.output_index))
    if math.isfinite(r.relative_index):
        I = np.eye(m)
        T = [np.linalg.norm((I - response(sys, w)) @ np.linalg.inv(I + response(sys, w)), 2) for w in GRID]
        assert r.relative_index >= max(T) * (1 - 1e-10)
    assert r.passive == (r.relative_index <= 1 + 1e-9) or abs(r.margin) < 1e-6



def near_feedthrough_margin(seed: int, n: int, m: int, frac: float, c_decades: float,
                            sign: float) -> tuple[SS, float, float]:
    """A system whose ``lambda_min(D + D')`` is within ``frac`` (relative) of its minimum on the axis.

    ``G = G_sp + d I + K`` with ``G_sp`` random stable strictly proper (columns of ``C`` scaled
    by ``10^U(-1, c_decades)``) and ``K`` skew, so ``lambda_min(G + G^H) = lambda_min(He G_sp) + 2d``:
    the value at infinity, ``2d``, exceeds the finite minimum by ``gap = -min He G_sp``, and
    ``|d| = gap / (2 frac)`` puts it within ``frac * |D + D'|``. Returns the system, the minimum
    of ``lambda_min(G + G^H)`` over 5000 log-spaced frequencies (the poles +/- 2 decades, and
    ``w = 0``), and the grid's largest ``sigma_max(G)`` (the scale).
    """
    A, B, C, _ = random_stable(seed, n, m, with_d=False)
    rng = np.random.default_rng(seed + 1)
    C = C * 10.0 ** rng.uniform(-1.0, c_decades, n)[None, :]
    mag = np.abs(np.linalg.eigvals(A))
    ws = np.concatenate(([0.0], np.geomspace(mag.min() / 100, mag.max() * 100, 5000)))
    H = C @ np.linalg.solve(1j * ws[:, None, None] * np.eye(n) - A, np.broadcast_to(B, (ws.size, n, m)))
    he = np.linalg.eigvalsh(H + H.conj().transpose(0, 2, 1))[:, 0]
    gap = max(-float(he.min()), 1e-3 * float(np.abs(H).max()))
    d = sign * gap / (2.0 * frac)
    F = rng.standard_normal((m, m))
    D = d * np.eye(m) + abs(d) * (F - F.T)
    scale = float(np.linalg.svd(H + D, compute_uv=False)[:, 0].max())
    return SS(A, B, C, D), float(he.min()) + 2.0 * d, scale


near_feedthrough_cases = st.builds(
    near_feedthrough_margin, seed=st.integers(0, 2**32 - 2), n=st.integers(1, 8), m=st.integers(1, 3),
    frac=st.floats(0.001, 0.03), c_decades=st.sampled_from([0.0, 3.0]), sign=st.sampled_from([-1.0, 1.0]))


@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(near_feedthrough_cases)
def test_margin_bounds_dense_grid_near_feedthrough(case):
    """``lambda_min(D + D')`` just above the minimum: the margin is still at most the grid's.

    Reference: the 5000-point grid of ``near_feedthrough_margin``, to ``1e-9 * scale``; the returned
    frequency reproduces the margin (numpy ``eigvalsh`` of a dense solve, ``1e-9 * scale``).
    """
    sys, grid_min, scale = case
    r = passivity(sys, indices=False)
    assert r.margin <= grid_min + 1e-9 * scale
    G = response(sys, r.frequency)
    assert np.linalg.eigvalsh(G + G.conj().T)[0] == pytest.approx(r.margin, abs=1e-9 * scale)


@pytest.mark.slow
@settings(max_examples=60, deadline=None)
@given(near_feedthrough_cases)
def test_margin_level_set_from_feedthrough_start(case):
    """The margin's level set started from ``w = inf`` alone (first level ``-lambda_min(D + D')``).

    ``lambda_min(G + G^H)`` tends to ``lambda_min(D + D')`` from below here, so the crossing near
    infinity is all the first level has (without the collision-zone test of ``_levelset`` the
    kernel lost it in a few per cent of these cases).
    Reference: the grid minimum, to ``1e-9 * scale``; the result is certified.
    """
    sys, grid_min, scale = case
    m = sys.D.shape[0]
    fr = FrequencyResponse(sys)
    solver = CrossingSolver(balance(sys))
    res = maximize_on_axis(lambda w: -min_eig_hermitian_part(fr(w)),
                           lambda level: solver(np.zeros((m, m)), np.eye(m), level * np.eye(m)),
                           [math.inf], lambda best: 1e-10 * scale)
    assert res.certified
    assert -res.value <= grid_min + 1e-9 * scale

@pytest.mark.slow
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 6), m=st.integers(1, 3), passive_case=st.booleans())
def test_verdict_matches_lmi(seed, n, m, passive_case):
    """``control.ispassive`` (KYP LMI solved by cvxopt), away from the margin.

    Passive systems come from a KYP certificate (:func:`kyp_passive`, with
    ``D + D' >= 0.2 I``); non-passive ones from the same after a feed-through
    shift of ``-(nu + 0.1 ||G||_inf)``, nu the exact input index.
    """
    G = kyp_passive(seed, n, m, 0.1)
    if not passive_case:
        G = shifted(G, -(passivity(G).input_index + 0.1 * hinf_norm(G)[0]))
    r = passivity(G)
    assert r.passive == passive_case
    assert control.ispassive(control.ss(*G)) == passive_case
    assert (r.relative_index <= 1) == passive_case


@pytest.mark.slow
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 6), m=st.integers(1, 3))
def test_output_index_is_input_index_of_inverse(seed, n, m):
    """``rho(G) = nu(G^{-1})``, because ``G^{-H}(G + G^H - 2 rho G^H G) G^{-1} = G^{-1} + G^{-H} - 2 rho I``.

    ``H`` strictly positive real (KYP, ``D + D' >= 0.4 I``) has a stable inverse;
    ``G = H^{-1}`` so the output-index pencil of ``G`` is checked against the
    margin pencil of ``H`` (rtol 1e-8).
    """
    H = kyp_passive(seed, n, m, 0.2)
    Di = np.linalg.inv(H.D)
    G = SS(H.A - H.B @ Di @ H.C, H.B @ Di, -Di @ H.C, Di)
    assert passivity(G).output_index == pytest.approx(passivity(H).input_index, rel=1e-8, abs=1e-12)


@pytest.mark.parametrize(("seed", "n", "m"), [(248, 8, 2), (617, 6, 1), (381, 7, 3), (1413, 3, 3)])
def test_output_index_minimum_near_a_zero_of_g(seed, n, m):
    """Minima of ``rho(w)`` where ``G(jw)`` is nearly singular are not discarded as untrusted.

    These draws once returned an index above the grid's minimum (by up to a factor 4000, seed 617):
    every value near the minimum failed the trust test. Reference: the 600-point grid, ``rho``
    by numpy inversion where ``sigma_min(G) > 1e-6``, to ``1e-9 max(1, |rho|)``.
    """
    sys = random_stable(seed, n, m, with_d=True)
    r = passivity(sys)
    rho = []
    for w in GRID:
        G = response(sys, w)
        if np.linalg.svd(G, compute_uv=False)[-1] > 1e-6:
            Gi = np.linalg.inv(G)
            rho.append(np.linalg.eigvalsh(Gi + Gi.conj().T)[0] / 2)
    assert r.output_index <= min(rho) + 1e-9 * max(1.0, abs(r.output_index))

def test_output_index_matches_python_control_lmi():
    """python-control's ``get_output_fb_index`` (an LMI, accurate to about 1e-6) on a passive system."""
    G = kyp_passive(11, 4, 2, 0.3)
    ref = control.get_output_fb_index(control.ss(*G))
    assert passivity(G).output_index == pytest.approx(ref, rel=1e-5, abs=1e-6)


# --- imaginary-axis poles (Remark 1) -----------------------------------------------------------


def test_integrator_is_positive_real():
    """``1/s``: residue 1 at ``s = 0``; ``Re(1/(jw)) = 0``.

    Hand: margin 0, ``rho = 0`` (approached at the pole), ``R = |(s-1)/(s+1)| = 1`` (rtol 1e-9).
    """
    r = passivity(tf(1, [1, 0]))
    assert r.passive
    assert r.margin == 0.0
    assert (r.output_index, r.output_frequency) == (0.0, 0.0)
    assert r.relative_index == pytest.approx(1.0, rel=1e-9)
    assert "imaginary-axis poles" in r.reason


def test_lossless_resonator_is_positive_real():
    """``s/(s^2 + 1)``: residue ``j/(2j) = 1/2`` at ``s = j`` (hand): passive, ``rho = 0`` at ``w = 1``."""
    r = passivity(tf([1, 0], [1, 0, 1]))
    assert r.passive
    assert r.output_index == 0.0
    assert r.output_frequency == pytest.approx(1.0, rel=1e-9)


def test_integrator_plus_lag():
    """``1/s + 1/(s + 1)``: admissible pole at 0, remainder margin 0 at infinity (hand, abs 1e-12)."""
    r = passivity(tf([2, 1], [1, 1, 0]))
    assert r.passive
    assert r.margin == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    ("G", "words"),
    [
        (tf(1, [1, 0, 0]), "not simple"),
        (tf(-1, [1, 0]), "not positive semidefinite"),
        (tf(1, [1, 0, 1]), "not Hermitian"),  # residue 1/(2j) at s = j
    ],
    ids=["double-integrator", "negative-integrator", "undamped-position"],
)
def test_inadmissible_axis_poles(G, words):
    """Axis poles that are multiple, or have non-PSD or non-Hermitian residues: not positive real."""
    r = passivity(G)
    assert not r.passive
    assert r.margin == -math.inf and r.input_index == -math.inf
    assert math.isnan(r.output_index)
    assert words in r.reason


def test_mimo_axis_residues():
    """``[[1, 1], [1, 1]]/s + I/(s + 1)`` (PSD residue) is passive; ``diag(1, -1)/s + I/(s+1)`` is not."""
    A = np.diag([0.0, -1.0, -1.0])
    for R, ok in ((np.array([[1.0, 1.0], [1.0, 1.0]]), True), (np.diag([1.0, -1.0]), False)):
        # 1/s R with R = c c' or c diag(+-1) c': realize the integrator by a rank-1 or rank-2 factor.
        w, V = np.linalg.eigh(R)
        keep = np.abs(w) > 0
        k = int(keep.sum())
        Ai = np.zeros((k, k))
        Bi = (V[:, keep] * np.sqrt(np.abs(w[keep]))).T
        Ci = V[:, keep] * np.sqrt(np.abs(w[keep])) * np.sign(w[keep])
        sys = SS(
            np.block([[Ai, np.zeros((k, 2))], [np.zeros((2, k)), A[1:, 1:]]]),
            np.vstack([Bi, np.eye(2)]),
            np.hstack([Ci, np.eye(2)]),
            np.zeros((2, 2)),
        )
        assert passivity(sys).passive == ok


def test_hidden_axis_mode_is_ignored():
    """``1/(s + 1)`` with an extra uncontrollable integrator state (zero residue).

    The hidden mode changes nothing: passive, ``rho = 1`` and ``R = 1`` as for
    ``1/(s + 1)`` (hand, above; rtol 1e-9), not ``R = inf``.
    """
    sys = SS(np.diag([-1.0, 0.0]), np.array([[1.0], [0.0]]), np.array([[1.0, 1.0]]), np.zeros((1, 1)))
    r = passivity(sys)
    assert r.passive
    assert r.output_index == pytest.approx(1.0, rel=1e-9)
    assert r.relative_index == pytest.approx(1.0, rel=1e-9)


def test_right_half_plane_pole():
    """``1/(s - 1)``: not passive, margin ``-inf``; the reason names the pole."""
    r = passivity(tf(1, [1, -1]))
    assert not r.passive
    assert r.margin == -math.inf
    assert "right half-plane" in r.reason and "1+0j" in r.reason



# --- margin only (indices=False) -----------------------------------------------------------------


@pytest.mark.parametrize(
    "G",
    [
        tf([1, 0], [1, 0.2, 1]),  # passive, margin 0 at infinity
        tf([1, 3], [1, 1, 2]),
        tf(1, [1, 2, 1]),  # not passive
        tf(1, [1, 0]),  # admissible axis pole
        tf(1, [1, 0, 0]),  # inadmissible axis pole
        tf(1, [1, -1]),  # right half-plane pole
        static([[1.0, 2.0], [0.0, 1.0]]),
        kyp_passive(3, 5, 2, 0.1),
        random_stable(4, 6, 3, with_d=True),
    ],
    ids=["velocity-admittance", "lead", "double-lag", "integrator", "double-integrator", "rhp",
         "static", "kyp-passive", "random-3x3"],
)
def test_indices_false_gives_the_same_margin(G, monkeypatch):
    """``indices=False``: same verdict, margin, frequencies, input index and reason; ``nan`` indices.

    The output and relative indices are not computed at all (their kernels raise if called).
    Reference: ``passivity(G)`` with the default ``indices=True`` (exact equality).
    """
    full = passivity(G)
    module = importlib.import_module("admittance.analysis.positive_real")

    def not_called(*args, **kwargs):
        raise AssertionError("an index was computed although indices=False")

    for name in ("_output_index", "_relative_index", "_static_output_index"):
        monkeypatch.setattr(module, name, not_called)
    quick = passivity(G, indices=False)
    for field in ("passive", "margin", "frequency", "input_index", "input_frequency", "reason"):
        assert getattr(quick, field) == getattr(full, field), field
    for field in ("output_index", "output_frequency", "relative_index", "relative_frequency"):
        assert math.isnan(getattr(quick, field)), field


def test_indices_must_be_a_bool():
    with pytest.raises(InvalidInputError, match="indices must be True or False"):
        passivity(tf(1, [1, 1]), indices="no")

# --- the result and bad input ------------------------------------------------------------------


def test_result_is_frozen_and_reason_is_one_sentence():
    r = passivity(tf(1, [1, 1]))
    assert isinstance(r, PassivityResult)
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.passive = False  # type: ignore[misc]
    assert r.reason.endswith(".") and ". " not in r.reason


def test_nonsquare_is_rejected():
    sys = SS(-np.eye(1), np.ones((1, 1)), np.ones((2, 1)), np.zeros((2, 1)))
    with pytest.raises(InvalidInputError, match="2 outputs and 1 inputs"):
        passivity(sys)


@pytest.mark.parametrize("kwargs", [{"tol": -1.0}, {"axis_tol": 2.0}, {"tol": "small"}])
def test_bad_tolerances(kwargs):
    with pytest.raises(InvalidInputError):
        passivity(tf(1, [1, 1]), **kwargs)
