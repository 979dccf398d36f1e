"""Free-drive desired admittances (Remark 1): zero desired stiffness on some or all joints.

Every guarantee is checked on the loop built from the designed controller (11):

* the loop's eigenvalues: exactly ``2 r`` at 0 (the desired model's drift and the controller's
  copy of it, ``r`` free directions), all others in the open left half-plane;
* the removal of those modes (admittance.freedrive.finite_loop): the controller's copy is
  exactly uncontrollable (coupling exactly 0.0) and the drift unobservable to rounding;
* on the full loop, with its integrators, the frequency response of ``T_z1w2`` stays bounded as
  ``w -> 0`` (an observable integrator would grow like ``1 / w``) and never exceeds the exact
  norm computed on the reduced loop; the same for ``T_z2w2``, whose Hermitian part is
  nonnegative on a dense grid (the positive-real condition) and which passes the exact test;
* ``||T_z1w1|| < gamma`` and Theorem 2 (i), (ii).

Independent reference (the issue's derivation): with the paper's (9) (effort row ``D13 u``) the
optimum grows like ``10 / k_d`` as ``k_d -> 0+`` on the paper's joint, so it is infinite at
``k_d = 0``, and that formulation is refused with the reason; with the effort relative to the
holding effort the optimum at ``k_d -> 0+`` (a Hurwitz desired model, solved without any
reduction) converges to the free-drive value. Tolerances: frequency-response comparisons of
two realizations of one map to 1e-9 relative (rounding of gains ~1e3); the k_d -> 0+ limit to
the first-order term measured (``|h(k_d) - h(0)| ~ 0.56 k_d``).
"""

import json

import numpy as np
import pytest

from admittance import AssumptionError
from admittance.analysis import hinf_norm, passivity
from admittance.assumptions import assumption_checks, check_assumptions
from admittance.builders import joint_problem, joints_problem
from admittance.cli import main
from admittance.closedloop import closed_loop, subsystem
from admittance.config import default_config_text, parse_config
from admittance.feedforward import feedforward_design
from admittance.freedrive import axis_modes, finite_loop, steady_state, with_holding_effort
from admittance.nominal import h2_design
from admittance.problem import DesiredAdmittance
from admittance.synthesis import design

PAPER = dict(inertia=1.2, damping=7.232, stiffness=10.0, desired_inertia=0.24, desired_damping=1.4464)
TWO_LINK = dict(inertia=[[2.10, 0.62], [0.62, 0.45]], damping=[[6.0, 0.4], [0.4, 3.0]],
                stiffness=[[18.0, 2.5], [2.5, 6.0]], desired_inertia=[[0.6, 0.0], [0.0, 0.15]],
                desired_damping=[[3.0, 0.0], [0.0, 1.0]])


def _tf(G, s):
    A, B, C, D = G
    return C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D


def _tf_extended(G, s):
    """``C (sI - A)^-1 B + D`` by Gaussian elimination with partial pivoting in ``np.clongdouble``."""
    A, B, C, D = G
    M = (s * np.eye(A.shape[0]) - A).astype(np.clongdouble)
    X = B.astype(np.clongdouble)
    N = M.shape[0]
    for i in range(N):
        piv = i + int(np.argmax(np.abs(M[i:, i])))
        M[[i, piv]], X[[i, piv]] = M[[piv, i]], X[[piv, i]]
        f = M[i + 1:, i:i + 1] / M[i, i]
        M[i + 1:, i:] -= f * M[i, i:]
        X[i + 1:] -= f * X[i]
    for i in range(N - 1, -1, -1):
        X[i] = (X[i] - M[i, i + 1:] @ X[i + 1:]) / M[i, i]
    return (C.astype(np.clongdouble) @ X + D).astype(complex)


@pytest.fixture(scope="module")
def paper_free():
    p = joint_problem(**PAPER, desired_stiffness=0.0)
    return p, design(p)


@pytest.fixture(scope="module")
def mixed_two_link():
    # examples/two_link.toml with the elbow's desired stiffness 0: a spring on the shoulder, free elbow.
    p = joints_problem(**TWO_LINK, desired_stiffness=np.diag([4.0, 0.0]), gamma="optimal")
    return p, design(p, gamma_margin=0.05)


def _check_every_guarantee(p, d, r):
    P = p.plant
    if "mechanics" in p.metadata:
        assert p.metadata["mechanics"]["effort_reference"] == "holding"
    names = {c.name: c for c in d.checks}
    assert names["Assumption 2"].ok and "Remark 1" in names["Assumption 2"].detail
    assert names["Remark 1 (free drive)"].ok
    G = closed_loop(p, d.controller)
    ev = np.linalg.eigvals(G.A)
    on_axis = np.abs(ev) < 1e-9
    assert on_axis.sum() == 2 * r
    assert ev[~on_axis].real.max() < -1e-3
    modes = axis_modes(p.desired)
    fl = finite_loop(p, G, d.robust.Q.A.shape[0], modes, steady_state(p, modes))
    assert modes.r == r and fl.delta_coupling == 0.0 and fl.eta_leak < 1e-12
    R = fl.system
    assert np.linalg.eigvals(R.A).real.max() < -1e-3
    z1, z2 = slice(0, P.q3), slice(P.q3, P.q3 + P.q2)
    w1, w2 = slice(0, P.q1), slice(P.q1, P.q1 + P.q2)
    # ||T_z1w2||: exact on the reduced loop, equal to the design's, bracketed by the certificate.
    h12, _ = hinf_norm(subsystem(R, z1, w2))
    ff = d.feedforward
    assert h12 == pytest.approx(ff.hinf_z1w2, rel=1e-7)
    assert ff.lower_bound <= h12 * (1 + 1e-8) and ff.gap < 1e-5
    # The full loop, integrators included: bounded as w -> 0, never above the exact norm.
    # The loop built in floating point keeps a rounding-level coupling of its integrators (its response
    # then grows like that coupling / w: measured 4e-12 / w relative on the two-link arm, 1e-11 / w in
    # random coordinates); an integrator left observable by a wrong gain adds a term ~ 1/w of order one.
    # The full loop is evaluated in extended precision: in double, the solve at j w with 2 r eigenvalues at
    # 0 loses about cond / w digits (0.38 of 3.2 at w = 1e-6 in random coordinates, 1e-5 in extended).
    T12, T22 = subsystem(G, z1, w2), subsystem(G, z2, w2)
    dc = _tf(subsystem(R, z1, w2), 0.0)
    low = (1e-6, 1e-4, 1e-2) if np.finfo(np.longdouble).eps < 1e-18 else (1e-2,)
    for w in low:
        assert np.abs(_tf_extended(T12, 1j * w) - _tf(subsystem(R, z1, w2), 1j * w)).max() <= 1e-9 / w * np.abs(dc).max()
    # On a grid from 1e-3 rad/s (where that coupling is below 1e-8 relative) the full loop never exceeds
    # the exact norm; the peak is at DC here, so the grid comes within 1 % of it.
    ws = np.logspace(-3, 4, 300)
    ev_full = _tf_extended if np.finfo(np.longdouble).eps < 1e-18 else _tf
    gains = [np.linalg.norm(ev_full(T12, 1j * w), 2) for w in ws]
    assert max(gains) <= h12 * (1 + 1e-7)
    assert max(gains) >= h12 * (1 - 1e-2)
    for w in (0.01, 1.0, 30.0):  # in double precision, with the integrators' coupling allowed as above (1e-9 / w)
        assert np.allclose(_tf(T12, 1j * w), _tf(subsystem(R, z1, w2), 1j * w), rtol=1e-9,
                           atol=1e-9 * h12 / min(w, 1.0))
    # Passivity of T_z2w2: exact test on the reduced loop, positive-real condition on the full one.
    assert passivity(subsystem(R, z2, w2)).passive and d.admittance_passivity.passive
    herm = np.array([np.linalg.eigvalsh(H + H.conj().T).min() for H in (ev_full(T22, 1j * w) for w in ws)])
    assert herm.min() >= -1e-9 * max(1.0, np.abs(herm).max())
    # Robustness and Theorem 2.
    h11, _ = hinf_norm(subsystem(R, z1, w1))
    assert h11 == pytest.approx(d.robust.hinf_z1w1, rel=1e-7) and h11 < d.robust.gamma
    assert d.theorem2.ok and all(c.relative <= c.tolerance for c in d.theorem2.checks)


@pytest.mark.slow
def test_paper_joint_free_drive_every_guarantee(paper_free):
    p, d = paper_free
    _check_every_guarantee(p, d, 1)
    # The paper's desired model is 0.2 times the plant; without the spring the effort beyond holding at
    # DC is still 4 tau (the plant moves at tau / b_d, its damping needs b tau / b_d = 5 tau): the same optimum.
    assert d.feedforward.hinf_z1w2 == pytest.approx(4 / np.sqrt(1 + 1e-4), rel=1e-9)
    assert d.robust.gamma_opt == pytest.approx(10.8788, rel=1e-4)


@pytest.mark.slow
def test_paper_joint_free_drive_is_the_limit_of_soft_springs(paper_free):
    # Independent path: a Hurwitz desired model (no reduction), same "holding" formulation, k_d -> 0+.
    _, d = paper_free
    # (Below k_d ~ 1e-4 the Hurwitz path itself degrades: the desired model is then nearly an integrator.)
    for kd in (1e-2, 1e-3):
        p = joint_problem(**PAPER, desired_stiffness=kd, effort_reference="holding")
        h = feedforward_design(p, h2_design(p).F).hinf_z1w2
        assert abs(h - d.feedforward.hinf_z1w2) <= 1.0 * kd * h


@pytest.mark.slow
def test_mixed_two_link_every_guarantee(mixed_two_link):
    p, d = mixed_two_link
    _check_every_guarantee(p, d, 1)
    assert d.robust.gamma == pytest.approx(1.05 * d.robust.gamma_opt, rel=1e-9)


def test_mixed_example_file_is_the_tested_problem(mixed_two_link):
    from pathlib import Path

    from admittance.config import load_config

    p, _ = mixed_two_link
    q = load_config(Path(__file__).resolve().parents[1] / "examples" / "two_link_free_elbow.toml").problem
    for a, b in ((q.desired.Ad, p.desired.Ad), (q.desired.Bd, p.desired.Bd), (q.C1d, p.C1d), (q.plant.A, p.plant.A)):
        np.testing.assert_array_equal(a, b)


@pytest.mark.slow
def test_fully_free_two_link():
    p = joints_problem(**TWO_LINK, desired_stiffness=np.zeros((2, 2)))
    modes = axis_modes(p.desired)
    assert modes.r == 2
    ff = feedforward_design(p, h2_design(p).F)
    assert ff.passive and np.isfinite(ff.hinf_z1w2) and ff.gap < 1e-5


def test_printed_9_is_refused_with_the_reason():
    p = joint_problem(**PAPER, desired_stiffness=0.0, effort_reference="absolute")
    checks = {c.name: c for c in assumption_checks(p)}
    assert checks["Assumption 2"].ok and not checks["Remark 1 (free drive)"].ok
    with pytest.raises(AssumptionError, match=r"infinite for every feed-forward.*u = K q_d.*holding"):
        check_assumptions(p)
    with pytest.raises(AssumptionError, match="infinite for every feed-forward"):
        feedforward_design(p, h2_design(p).F)


def test_printed_9_optimum_grows_like_10_over_kd():
    # The independent derivation: as k_d -> 0+ the optimum of (14) with (9) grows like 10 / k_d.
    for kd in (1e-1, 1e-2):
        p = joint_problem(**PAPER, desired_stiffness=kd, effort_reference="absolute")
        h = feedforward_design(p, h2_design(p).F).hinf_z1w2
        assert h * kd == pytest.approx(10.0, rel=1.5e-2)


def test_undamped_free_axis_is_refused():
    d = DesiredAdmittance(Ad=[[0.0, 1.0], [0.0, 0.0]], Bd=[[0.0], [4.0]], Cd=[[0.0, 1.0]])
    with pytest.raises(AssumptionError, match="damping"):
        axis_modes(d)
    p = joint_problem(**{**PAPER, "desired_damping": 0.0}, desired_stiffness=0.0)
    assert not {c.name: c for c in assumption_checks(p)}["Assumption 2"].ok


@pytest.mark.slow
def test_cli_designs_the_paper_example_with_zero_desired_stiffness(capsys, tmp_path):
    text = default_config_text().replace("stiffness = 2.0", "stiffness = 0.0")
    assert parse_config(text).problem.desired.Ad[1, 0] == 0.0
    cfg = tmp_path / "free.toml"
    cfg.write_text(text)
    assert main(["design", str(cfg), "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert obj["feedforward"]["passive"] and obj["admittance"]["passive"]
    assert obj["feedforward"]["hinf_z1w2"] == pytest.approx(4 / np.sqrt(1 + 1e-4), rel=1e-9)
    assert obj["checks"]["assumptions"]["Remark 1 (free drive)"]["ok"]
    # The printed (9) asked for explicitly: one error line, exit 2.
    cfg.write_text(text.replace("effort = 1.0", 'effort = 1.0\neffort_reference = "absolute"'))
    assert main(["design", str(cfg)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "infinite for every feed-forward" in err[0]


def test_sampled_data_passivity_of_the_free_drive_design(paper_free):
    # The sampled loop keeps the desired model's integrator (eigenvalue 1); it is unobservable in the
    # sample-averaged velocity and removed, so the discrete positive-real test applies.
    from admittance.freedrive import finite_sampled_loop
    from admittance.sampled import sampled_admittance, sampled_passivity

    p, d = paper_free
    K = d.sampled_controller(1000.0)
    Gd = sampled_admittance(p, K, 1000.0)
    assert np.isclose(np.abs(np.linalg.eigvals(Gd.A)).max(), 1.0, rtol=0, atol=1e-12)
    reduced = finite_sampled_loop(p, Gd)
    assert reduced is not None and np.abs(np.linalg.eigvals(reduced.A)).max() < 1.0
    res = sampled_passivity(p, K, 1000.0)
    assert res.stable and res.passive


@pytest.mark.slow
def test_tip_admittance_free_drive_with_holding_effort():
    # Free drive with x_d in coordinates of its own (9'): a 1-D mass-damper of the tip velocity J q' of a
    # two-joint arm (tests/test_coordinates.py), its effort rows referred to the holding effort.
    from test_coordinates import tip_problem

    p0 = tip_problem(kd=0.0)
    with pytest.raises(AssumptionError, match="infinite for every feed-forward"):
        check_assumptions(p0)
    p = with_holding_effort(p0)
    assert p.nd == 2 and p.plant.n == 4
    _check_every_guarantee(p, design(p), 1)


def test_an_observable_drift_is_never_removed(paper_free):
    # Gains whose drift part differs from U - F X by 1e-6 of its size: T_z1w2 is infinite, and both the
    # (15) builder and the loop reduction refuse instead of dropping an observable integrator.
    from admittance import VerificationError
    from admittance.closedloop import nominal_maps
    from admittance.controller import assemble_controller

    p, d = paper_free
    modes = axis_modes(p.desired)
    Fd = d.feedforward.Fd + 1e-6 * np.abs(d.feedforward.Fd).max() * modes.L
    with pytest.raises(VerificationError, match="infinite"):
        nominal_maps(p, d.nominal.F, Fd, d.feedforward.Fw2)
    K = assemble_controller(p, d.nominal.F, d.nominal.L, Fd, d.feedforward.Fw2, d.robust.Q)
    with pytest.raises(VerificationError, match="observable"):
        finite_loop(p, closed_loop(p, K), d.robust.Q.A.shape[0], modes, steady_state(p, modes))


@pytest.mark.slow
def test_rate_aware_feedforward_for_the_mixed_two_link(mixed_two_link):
    # Sampled at 1 kHz the continuous optimum loses passivity (margin about -9.5e-6, as for two_link.toml);
    # the rate-aware feed-forward (admittance.export.rate) re-chooses the free part of (F_d, F_w2), the
    # gain on the drift staying U - F X, and the result is exactly passive sampled, with Theorem 2 intact.
    from admittance.closedloop import nominal_maps
    from admittance.export.rate import rate_aware_design
    from admittance.sampled import sampled_passivity

    p, d = mixed_two_link
    assert not sampled_passivity(p, d.sampled_controller(1000.0), 1000.0).passive
    rd = rate_aware_design(d, 1000.0)
    assert rd.redesigned and rd.sampled.passive and rd.sampled.stable
    assert rd.design.theorem2.ok
    nominal_maps(p, d.nominal.F, rd.design.feedforward.Fd, rd.design.feedforward.Fw2)  # finite: drift gain kept
    assert d.feedforward.hinf_z1w2 <= rd.design.feedforward.hinf_z1w2 <= 1.001 * d.feedforward.hinf_z1w2


@pytest.mark.slow
def test_free_chain_splits_and_keeps_every_guarantee():
    # Three coupled joints (neighbour coupling in damping and stiffness), all free: the reduced problem
    # decouples (admittance.decomposition) and the rounding-level residue of the desired model at s = 0
    # (its velocity output does not see the drift) is zero, not a failed positive-real test (regression).
    k = 3
    Lp = 2.0 * np.eye(k) - np.eye(k, k, 1) - np.eye(k, k, -1)
    p = joints_problem(1.2 * np.eye(k), 7.232 * np.eye(k) + 0.5 * Lp, 10.0 * np.eye(k) + 2.0 * Lp,
                       0.24 * np.eye(k), 1.4464 * np.eye(k) + 0.1 * Lp, np.zeros((k, k)))
    d = design(p)
    assert "3 independent blocks" in d.feedforward.note
    _check_every_guarantee(p, d, 3)


def _spd(rng, k, scale):
    X = rng.standard_normal((k, k))
    return scale * (X @ X.T / k + np.eye(k))


@pytest.mark.slow
@pytest.mark.parametrize("seed, unstable, free", [(3, False, 1), (11, True, 1), (29, False, 2)])
def test_random_robots_in_random_coordinates(seed, unstable, free):
    # Two coupled joints, a stable or an unstable (inverted) plant, a desired stiffness of rank 2 - free,
    # everything in random state coordinates with a random full-rank tracking weight (as
    # tests/test_properties.py): the effort referred to the holding effort by with_holding_effort.
    from admittance.builders import state_space_problem

    rng = np.random.default_rng(seed)
    k = 2
    S = rng.standard_normal((k, k))
    K = (S + S.T) + (rng.uniform(-12.0, -3.0) if unstable else rng.uniform(3.0, 15.0)) * np.eye(k)
    V = np.linalg.qr(rng.standard_normal((k, k)))[0]
    Kd = V @ np.diag(np.r_[rng.uniform(1.0, 3.0, k - free), np.zeros(free)]) @ V.T
    base = joints_problem(_spd(rng, k, 1.0), _spd(rng, k, 4.0), K, _spd(rng, k, 0.3), _spd(rng, k, 1.5), Kd,
                          effort_reference="absolute")
    P, Dm = base.plant, base.desired
    n = 2 * k
    T = rng.standard_normal((n, n)) + 2 * np.eye(n)
    Ti = np.linalg.inv(T)
    W = rng.standard_normal((n, n)) + 3 * np.eye(n)
    C1 = np.vstack([W @ np.diag(np.r_[np.full(k, 100.0), np.full(k, 5.0)]), np.zeros((k, n))])
    D13 = np.vstack([np.zeros((n, k)), np.diag(rng.uniform(0.5, 2.0, k))])
    p0 = state_space_problem(A=T @ P.A @ Ti, B1=T @ P.B1, B2=T @ P.B2, B3=T @ P.B3, C1=C1 @ Ti, D13=D13,
                             C3=P.C3 @ Ti, D31=P.D31, Cd=P.Cd @ Ti, Ad=T @ Dm.Ad @ Ti, Bd=T @ Dm.Bd, gamma="optimal")
    with pytest.raises(AssumptionError, match="infinite for every feed-forward"):
        check_assumptions(p0)
    p = with_holding_effort(p0)
    _check_every_guarantee(p, design(p), free)
