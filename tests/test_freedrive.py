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
from admittance.cli import main
from admittance.closedloop import closed_loop, subsystem
from admittance.config import default_config_text, parse_config
from admittance.feedforward import feedforward_design
from admittance.freedrive import axis_modes, finite_loop, steady_state
from admittance.nominal import h2_design
from admittance.problem import DesiredAdmittance, joint_problem, joints_problem
from admittance.synthesis import design

PAPER = dict(inertia=1.2, damping=7.232, stiffness=10.0, desired_inertia=0.24, desired_damping=1.4464)
TWO_LINK = dict(inertia=[[2.10, 0.62], [0.62, 0.45]], damping=[[6.0, 0.4], [0.4, 3.0]],
                stiffness=[[18.0, 2.5], [2.5, 6.0]], desired_inertia=[[0.6, 0.0], [0.0, 0.15]],
                desired_damping=[[3.0, 0.0], [0.0, 1.0]])


def _tf(G, s):
    A, B, C, D = G
    return C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D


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
    # The full loop's solve at j w has the rounding of a matrix 1/w from singular (measured ~4e-12 / w
    # relative on the two-link arm); an integrator left observable would add a term ~ 1/w of order one.
    T12, T22 = subsystem(G, z1, w2), subsystem(G, z2, w2)
    dc = _tf(subsystem(R, z1, w2), 0.0)
    for w in (1e-7, 1e-5, 1e-3):
        assert np.abs(_tf(T12, 1j * w) - _tf(subsystem(R, z1, w2), 1j * w)).max() <= 1e-9 / w * np.abs(dc).max()
    ws = np.logspace(-6, 4, 300)
    gains = [np.linalg.norm(_tf(T12, 1j * w), 2) for w in ws]
    assert max(gains) <= h12 * (1 + 1e-9)
    assert max(gains) >= h12 * (1 - 1e-2)
    for w in (0.01, 1.0, 30.0):
        assert np.allclose(_tf(T12, 1j * w), _tf(subsystem(R, z1, w2), 1j * w), rtol=1e-9, atol=1e-9 * h12)
    # Passivity of T_z2w2: exact test on the reduced loop, positive-real condition on the full one.
    assert passivity(subsystem(R, z2, w2)).passive and d.admittance_passivity.passive
    herm = np.array([np.linalg.eigvalsh(H + H.conj().T).min() for H in (_tf(T22, 1j * w) for w in ws)])
    assert herm.min() >= -1e-9 * max(1.0, np.abs(herm).max())
    # Robustness and Theorem 2.
    h11, _ = hinf_norm(subsystem(R, z1, w1))
    assert h11 == pytest.approx(d.robust.hinf_z1w1, rel=1e-7) and h11 < d.robust.gamma
    assert d.theorem2.ok and all(c.relative <= c.tolerance for c in d.theorem2.checks)


def test_paper_joint_free_drive_every_guarantee(paper_free):
    p, d = paper_free
    _check_every_guarantee(p, d, 1)
    # The paper's desired model is 0.2 times the plant; without the spring the effort beyond holding at
    # DC is still 4 tau (the plant moves at tau / b_d, its damping needs b tau / b_d = 5 tau): the same optimum.
    assert d.feedforward.hinf_z1w2 == pytest.approx(4 / np.sqrt(1 + 1e-4), rel=1e-9)
    assert d.robust.gamma_opt == pytest.approx(10.8788, rel=1e-4)


def test_paper_joint_free_drive_is_the_limit_of_soft_springs(paper_free):
    # Independent path: a Hurwitz desired model (no reduction), same "holding" formulation, k_d -> 0+.
    _, d = paper_free
    # (Below k_d ~ 1e-4 the Hurwitz path itself degrades: the desired model is then nearly an integrator.)
    for kd in (1e-2, 1e-3):
        p = joint_problem(**PAPER, desired_stiffness=kd, effort_reference="holding")
        h = feedforward_design(p, h2_design(p).F).hinf_z1w2
        assert abs(h - d.feedforward.hinf_z1w2) <= 1.0 * kd * h


def test_mixed_two_link_every_guarantee(mixed_two_link):
    p, d = mixed_two_link
    _check_every_guarantee(p, d, 1)
    assert d.robust.gamma == pytest.approx(1.05 * d.robust.gamma_opt, rel=1e-9)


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
