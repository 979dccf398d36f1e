"""Exact passivity verdict and indices: hand derivations, LMI cross-checks, tightness, axis poles.

Every reference value states its source and carries an explicit tolerance.
"""

from __future__ import annotations

import dataclasses
import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from admittance import InvalidInputError
from admittance._lti import SS
from admittance.analysis import PassivityResult, hinf_norm, passivity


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
