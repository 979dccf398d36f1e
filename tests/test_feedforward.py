"""Feed-forward design (14): paper targets, certificate, exact passivity, optimality, infeasibility."""

import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from _problems import ROOT
from admittance import InfeasibleError, InvalidInputError
from admittance.analysis import hinf_norm, passivity
from admittance.builders import joints_problem, state_space_problem
from admittance.closedloop import nominal_maps
from admittance.examples import paper
from admittance.feedforward import feedforward_design
from admittance.feedforward.channels import lift, whitening
from admittance.nominal import h2_design

#: ||T_z1w2(0)|| cannot go below 4 / sqrt(1 + 1e-4): at DC the joint needs u = k theta - tau and
#: theta_d = tau / k_d, so z1(0) = [100 (u - 4), 0, u] per unit force (k = 10, k_d = 2, weight 1000);
#: the least-squares trade-off is u = 4 / (1 + 1e-4). Derived by hand from Section IV's data.
PAPER_DC_BOUND = 4.0 / np.sqrt(1.0 + 1e-4)
#: Section IV: "F_d = [989.9736 43.0125], F_w2 = 3.9982" found by MATLAB systune.
PAPER_SYSTUNE = (np.array([[989.9736, 43.0125]]), np.array([[3.9982]]))


@pytest.fixture(scope="module")
def paper_case():
    p = paper()
    F = h2_design(p).F
    return p, F, feedforward_design(p, F, method="kyp")


def exact(problem, F, Fd, Fw2):
    T1, T2 = nominal_maps(problem, F, Fd, Fw2)
    return hinf_norm(T1)[0], passivity(T2)


# --------------------------------------------------------------------------------------------
# The paper example.
# --------------------------------------------------------------------------------------------


def test_paper_targets(paper_case):
    p, F, d = paper_case
    assert d.hinf_z1w2 <= 3.99980002  # issue target (systune's gains give 3.9998000)
    assert d.gap < 1e-5 and d.lower_bound <= d.hinf_z1w2
    h, pas = exact(p, F, d.Fd, d.Fw2)  # recomputed independently of the result object
    assert pas.passive and d.passive
    np.testing.assert_allclose(h, d.hinf_z1w2, rtol=1e-12)
    assert d.solver == "clarabel (KYP LMI)" and not d.tightened


def test_paper_optimum_is_the_dc_tradeoff(paper_case):
    # The optimum is attained at DC and equals the hand-derived bound (rtol: the exact norm's 1e-10).
    _, _, d = paper_case
    np.testing.assert_allclose(d.hinf_z1w2, PAPER_DC_BOUND, rtol=1e-9)
    np.testing.assert_allclose(d.lower_bound, PAPER_DC_BOUND, rtol=1e-9)
    assert d.peak_frequency == 0.0


def test_paper_not_worse_than_systune(paper_case):
    # The published gains are feasible (passive by the exact test); ours are at least as good.
    p, F, d = paper_case
    h, pas = exact(p, F, *PAPER_SYSTUNE)
    assert pas.passive
    np.testing.assert_allclose(h, 3.9998000, rtol=0, atol=5e-8)  # the paper's value, 7 printed digits
    assert d.hinf_z1w2 <= h * (1 + 1e-9)
    assert d.lower_bound <= h


@pytest.mark.slow
def test_cutting_plane_agrees_with_kyp(paper_case):
    p, F, d = paper_case
    c = feedforward_design(p, F, method="cutting-plane")
    assert c.method == "cutting-plane" and c.passive
    np.testing.assert_allclose(c.hinf_z1w2, d.hinf_z1w2, rtol=1e-7)
    assert c.lower_bound <= d.hinf_z1w2 * (1 + 1e-9) and d.lower_bound <= c.hinf_z1w2 * (1 + 1e-9)


def test_exact_norm_is_at_least_the_grid(paper_case):
    p, F, d = paper_case
    T1, _ = nominal_maps(p, F, d.Fd, d.Fw2)
    w = np.r_[0.0, np.logspace(-4, 5, 2000)]
    grid = max(np.linalg.norm(T1(1j * x), 2) for x in w)
    assert grid <= d.hinf_z1w2 * (1 + 1e-10)


# --------------------------------------------------------------------------------------------
# The lifted realization (theta only in B and D) reproduces (15).
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("k", [1, 2])
def test_lifted_realization_matches_equation_15(k):
    rng = np.random.default_rng(k)
    p = random_joints(rng, k)
    P = p.plant
    F = h2_design(p).F
    ch1, ch2 = lift(p, F)
    theta = rng.standard_normal(P.n * P.m + P.m * P.q2)
    Fd = theta[: P.n * P.m].reshape((P.m, P.n), order="F")
    Fw2 = theta[P.n * P.m:].reshape((P.m, P.q2), order="F")
    T1, T2 = nominal_maps(p, F, Fd, Fw2)
    ws = (0.0, 0.37, 4.2, 90.0)
    for ch, T in ((ch1, T1), (ch2, T2)):
        ref = np.array([T(1j * w) for w in ws])
        got = np.array([M0 + np.tensordot(theta, Mt, 1) for M0, Mt in map(ch.response, ws)])
        # T_z2w2(0) = 0 exactly (velocity over force at DC): compare against the map's overall size.
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_whitening_keeps_every_relevant_direction():
    p = random_joints(np.random.default_rng(5), 2)
    ch1, ch2 = lift(p, h2_design(p).F)
    M = whitening(ch1, ch2)
    assert M.shape == (ch1.Bt.shape[0], ch1.Bt.shape[0])  # (Ad, Bd) controllable: nothing is irrelevant


# --------------------------------------------------------------------------------------------
# Random MIMO problems: passive by the exact test, valid certificate, locally unimprovable.
# --------------------------------------------------------------------------------------------


def spd(rng, k, floor):
    X = rng.standard_normal((k, k))
    return X @ X.T + floor * np.eye(k)


def random_joints(rng, k):
    return joints_problem(spd(rng, k, 0.5), spd(rng, k, 0.2), spd(rng, k, 0.2),
                          spd(rng, k, 0.5), spd(rng, k, 0.2), spd(rng, k, 0.2),
                          position_weight=float(rng.uniform(5, 500)), velocity_weight=float(rng.uniform(1, 20)))


def random_actuated(rng, k, m):
    """A k-joint robot driven by m actuators through B3 = [0; M^-1 S] (m != q2 = k)."""
    j = random_joints(rng, k)
    P, Dm = j.plant, j.desired
    n = 2 * k
    S = rng.standard_normal((k, m))
    B3 = P.B2 @ S
    C1 = np.vstack([P.C1[: 2 * k], np.zeros((m, n))])
    D13 = np.vstack([np.zeros((2 * k, m)), np.eye(m)])
    return state_space_problem(A=P.A, B1=P.B1, B2=P.B2, B3=B3, C1=C1, D13=D13, C3=P.C3, D31=P.D31, Cd=P.Cd,
                               Ad=Dm.Ad, Bd=Dm.Bd)


@st.composite
def mimo_problems(draw):
    seed = draw(st.integers(0, 2**31 - 1))
    kind = draw(st.sampled_from(["joints-1", "joints-2", "actuated-1x2", "actuated-2x1"]))
    rng = np.random.default_rng(seed)
    event(kind)
    if kind.startswith("joints"):
        return random_joints(rng, int(kind[-1]))
    k, m = (1, 2) if kind == "actuated-1x2" else (2, 1)
    return random_actuated(rng, k, m)


@pytest.mark.slow
@settings(max_examples=6, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(mimo_problems())
def test_random_mimo_certified_and_locally_optimal(problem):
    F = h2_design(problem).F
    try:
        d = feedforward_design(problem, F, method="kyp")
    except InfeasibleError as exc:  # a single actuator cannot always make a 2-joint admittance passive
        assert exc.margin < 0
        event("passivity infeasible")
        assume(False)
    P = problem.plant
    h, pas = exact(problem, F, d.Fd, d.Fw2)
    assert pas.passive and d.passive
    np.testing.assert_allclose(h, d.hinf_z1w2, rtol=1e-12)
    assert d.lower_bound <= d.hinf_z1w2 * (1 + 1e-8)
    assert d.gap < 1e-4
    # No feasible perturbation beats the certified bound (which is below every feasible value).
    rng = np.random.default_rng(0)
    theta = np.r_[d.Fd.ravel(order="F"), d.Fw2.ravel(order="F")]
    for eps in (1e-4, 1e-3, 1e-2, 1e-1):
        delta = eps * (np.abs(theta) + 1.0) * rng.standard_normal(theta.size)
        t = theta + delta
        Fd = t[: P.n * P.m].reshape((P.m, P.n), order="F")
        Fw2 = t[P.n * P.m:].reshape((P.m, P.q2), order="F")
        hp, pp = exact(problem, F, Fd, Fw2)
        if pp.passive:
            assert hp >= d.lower_bound * (1 - 1e-9)
            assert hp >= d.hinf_z1w2 * (1 - max(d.gap, 0.0) - 1e-9)


@pytest.mark.slow
def test_mimo_kyp_and_cutting_plane_agree():
    p = random_actuated(np.random.default_rng(3), 1, 2)
    F = h2_design(p).F
    k = feedforward_design(p, F, method="kyp")
    c = feedforward_design(p, F, method="cutting-plane")
    assert k.passive and c.passive
    np.testing.assert_allclose(c.hinf_z1w2, k.hinf_z1w2, rtol=1e-6)
    assert max(k.lower_bound, c.lower_bound) <= min(k.hinf_z1w2, c.hinf_z1w2) * (1 + 1e-8)


# --------------------------------------------------------------------------------------------
# Infeasible passivity and bad input.
# --------------------------------------------------------------------------------------------


def infeasible_problem():
    """Two decoupled first-order states; u reaches only the first, w2_2 enters the second with a minus
    sign, so T_z2w2[1, 1] = -1 / (s + 1) whatever the feed-forward: He = -2 at DC."""
    return state_space_problem(
        A=-np.eye(2), B1=np.eye(2), B2=np.diag([1.0, -1.0]), B3=[[1.0], [0.0]],
        C1=[[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]], D13=[[0.0], [0.0], [1.0]], C3=[[1.0, 1.0]], D31=[[0.0, 0.1]],
        Cd=np.eye(2), Ad=-2.0 * np.eye(2), Bd=np.eye(2))


@pytest.mark.parametrize("method", ["kyp", "cutting-plane"])
def test_unreachable_non_passive_direction_raises(method):
    with pytest.raises(InfeasibleError, match="passive") as info:
        feedforward_design(infeasible_problem(), [[0.0, 0.0]], method=method)
    # The best margin is exactly -2 (the fixed entry at DC); the sampled relaxation bounds it from above.
    np.testing.assert_allclose(info.value.margin, -2.0, rtol=1e-6)


def test_bad_input():
    p = paper()
    with pytest.raises(InvalidInputError, match=r"F has the wrong shape: expected \(1, 2\)"):
        feedforward_design(p, [[1.0, 2.0, 3.0]])
    with pytest.raises(InvalidInputError, match="F must stabilize"):
        feedforward_design(p, [[10.0, 10.0]])
    with pytest.raises(InvalidInputError, match="method must be one of"):
        feedforward_design(p, h2_design(p).F, method="newton")


def test_result_is_frozen(paper_case):
    _, _, d = paper_case
    with pytest.raises(AttributeError):
        d.hinf_z1w2 = 0.0
    with pytest.raises(ValueError):
        d.Fd[0, 0] = 0.0


@pytest.mark.slow
def test_benchmark_quick_runs():
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_feedforward.py"), "--quick"],
                         capture_output=True, text=True, timeout=300, check=True).stdout
    assert "ratio grid / ours" in out and "exact ||T_z1w2||_inf" in out


# --- Regressions of the certificate and the cutting-plane method (issue 3) -------------------------

from _problems import random_robot  # noqa: E402


@pytest.mark.slow
def test_certificate_survives_rounding_noise_near_dc():
    # 3 random joints in random coordinates: a sampled passivity block near DC (w = 5e-7) was rounding
    # noise (its value at the exactly passive returned gains was -1.5 % of its size) and made the
    # "lower bound" 71.88 against an achieved 13.23. Blocks are now checked at the returned gains.
    p = random_robot(5, 3, True)
    d = feedforward_design(p, h2_design(p).F)
    assert d.passive
    assert d.lower_bound <= d.hinf_z1w2 * (1 + 1e-8)
    assert d.gap < 1e-6


@pytest.mark.slow
def test_cutting_plane_reaches_the_optimum_when_passivity_is_active():
    # The iterates used to creep towards DC with ever smaller passivity violations and the best exactly
    # passive iterate had ||T_z1w2|| = 109.07 against a lower bound of 11.28. Cuts below the crossover
    # are now on T / w^2 and non-passive iterates are restored towards the model-matching gains.
    p = random_robot(10, 3, False)
    d = feedforward_design(p, h2_design(p).F)
    assert d.method == "cutting-plane" and d.passive
    assert d.hinf_z1w2 < 11.2810 and d.gap < 1e-5


def test_split_channel_is_the_scaled_hermitian_part():
    # Below the crossover the passivity constraints use -wc^2 S(s), whose Hermitian part is
    # (wc / w)^2 (T + T^H) exactly when T(0) + T(0)^T = 0 and G1 is symmetric (SISO here).
    from admittance.feedforward.channels import SplitChannel, passivity_channel

    p = paper()
    ch1, ch2 = lift(p, h2_design(p).F)
    ch2 = ch2.reparametrize(whitening(ch1, ch2))
    split = passivity_channel(ch2)
    assert isinstance(split, SplitChannel)
    phi = np.random.default_rng(0).standard_normal(ch2.Bt.shape[0])
    for w in (1e-4, 1e-2, 0.3 * split.wc):
        T, S = ch2.values(np.array([w]), phi)[0], split.values(np.array([w]), phi)[0]
        assert np.allclose((S + S.conj().T), (split.wc / w) ** 2 * (T + T.conj().T), rtol=1e-6, atol=0)
    T, S = ch2.values(np.array([3 * split.wc]), phi)[0], split.values(np.array([3 * split.wc]), phi)[0]
    assert np.array_equal(T, S)


def test_rounding_safe_drops_noise_and_loosens_the_rest():
    from admittance.feedforward.blocks import Block
    from admittance.feedforward.certificate import rounding_safe

    phi = np.array([1.0])
    ok = Block(np.array([1.0]), np.zeros(1), np.array([[-1.0]]), "nonneg", "tight")  # 1 - phi = 0 at phi_hat
    noise = Block(np.array([0.9]), np.zeros(1), np.array([[-1.0]]), "nonneg", "noise")  # -0.1: far outside
    eq = Block(np.array([1.0 + 1e-14]), np.zeros(1), np.array([[-1.0]]), "eq", "equality")  # 1e-14 at phi_hat
    out = rounding_safe([ok, noise, eq], 1.0, phi)
    assert [b.tag for b in out] == ["tight", "equality"]
    assert out[0].S0[0] > 1.0  # loosened by at least BLOCK_SLACK of its size
    assert out[1].kind == "eq" and out[1].allowance >= 2e-14  # charged in the dual bound


def test_anchor_is_exact_model_matching():
    from admittance.feedforward.restoration import model_matching_anchor

    p = random_robot(2, 2, False)
    F = h2_design(p).F
    ch1, ch2 = lift(p, F)
    M = whitening(ch1, ch2)
    a = model_matching_anchor(p, F, M)
    assert a is not None and a.ev.passivity.passive
    T1, T2 = nominal_maps(p, F, a.ev.Fd, a.ev.Fw2)
    # T_z2w2 is the desired admittance Cd (sI - Ad)^{-1} Bd.
    Dm = p.desired
    for w in (0.1, 1.0, 10.0):
        want = p.plant.Cd @ np.linalg.solve(1j * w * np.eye(p.plant.n) - Dm.Ad, Dm.Bd)
        assert np.allclose(T2(1j * w), want, rtol=1e-8, atol=1e-10)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_cutting_plane_without_anchor_keeps_the_dc_equality(seed):
    # Two joints, one actuator: no exact model matching (no anchor), so passivity is restored by
    # output-strict tightening. The tightened programs must keep "G1 symmetric at DC": the low-frequency
    # cuts rely on it (regression: 60 programs without an exactly passive iterate).
    b = random_robot(seed, 2, False)
    P, D = b.plant, b.desired
    p = state_space_problem(A=P.A, B1=P.B1, B2=P.B2, B3=P.B3[:, :1], C1=P.C1, D13=P.D13[:, :1], C3=P.C3,
                            D31=P.D31, Cd=P.Cd, Ad=D.Ad, Bd=D.Bd)
    F = h2_design(p).F
    c = feedforward_design(p, F, method="cutting-plane")
    k = feedforward_design(p, F, method="kyp")
    assert c.passive and c.gap < 1e-5
    assert abs(c.hinf_z1w2 - k.hinf_z1w2) <= 1e-5 * k.hinf_z1w2


def test_restore_stops_at_once_for_gains_already_passive(monkeypatch):
    import admittance.analysis as analysis
    from admittance.feedforward.restoration import model_matching_anchor, restore

    p = random_robot(2, 2, False)
    F = h2_design(p).F
    ch1, ch2 = lift(p, F)
    M = whitening(ch1, ch2)
    a = model_matching_anchor(p, F, M)
    calls = []
    real = analysis.passivity

    def counting(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(analysis, "passivity", counting)
    r = restore(p, F, M, a.phi, a)
    assert r.ev.passivity.passive and r.fraction == 1e-12
    assert len(calls) <= 3  # one trial, then the final evaluation (it used to bisect towards 0: 314)
