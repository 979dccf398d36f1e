"""The force-filter state the feed-forward acts on (admittance.feedforward.force_filter, issue #23 item 3).

Checked against quantities built here: the desired admittance's frequency response (unchanged), a
first-order low-pass ``wc / (s + wc)`` evaluated by hand, the controller's force path (the filter's
pole is one of the controller's and ``F_w2 = 0`` leaves no direct term), and the configuration and
rebuilt plants (the structure kept).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from admittance._lti import frequency_response
from admittance.config import parse_config
from admittance.config.core import default_config_text
from admittance.envelope.uncertainty import ParameterBox
from admittance.examples import paper
from admittance.exceptions import ConfigError, InvalidInputError
from admittance.feedforward.force_filter import force_filter_of, same_structure, with_force_filter
from admittance.problem import AdmittanceProblem
from admittance.sweep.plant import PlantFamily

W = np.array([0.01, 0.3, 1.0, 7.0, 60.0, 500.0])


def desired_response(p: AdmittanceProblem) -> np.ndarray:
    d = p.desired
    return np.array([(d.Cd @ np.linalg.solve(1j * w * np.eye(p.nd) - d.Ad, d.Bd))[0, 0] for w in W])


def test_the_desired_admittance_is_unchanged_and_the_filter_is_a_low_pass():
    p0 = paper()
    p = with_force_filter(p0, 20.0)
    np.testing.assert_allclose(desired_response(p), desired_response(p0), rtol=1e-12)
    assert p.nd == p0.nd + 1 and p.C1d.shape == (p0.C1d.shape[0], p.nd) and not p.C1d[:, p0.nd:].any()
    f = force_filter_of(p)
    assert f == {"cutoff": 20.0, "order": 1, "first_state": p0.nd}
    # The filter state's response to the force is wc / (s + wc) up to its scaling (balanced realization).
    wc = 2 * math.pi * 20.0
    Af, Bf = p.desired.Ad[p0.nd:, p0.nd:], p.desired.Bd[p0.nd:]
    assert Af[0, 0] == pytest.approx(-wc, rel=1e-12)
    h = np.array([(np.linalg.solve(1j * w * np.eye(1) - Af, Bf))[0, 0] for w in W])
    np.testing.assert_allclose(h / h[0], (wc / (1j * W + wc)) / (wc / (1j * W[0] + wc)), rtol=1e-12)
    # Order 2: two states per port, the Butterworth magnitude 1/sqrt(2) at the cut-off.
    p2 = with_force_filter(p0, 20.0, 2)
    d = p2.desired
    sl = slice(p0.nd, p2.nd)
    dc = np.linalg.solve(-d.Ad[sl, sl], d.Bd[sl])
    at_wc = np.linalg.solve(1j * wc * np.eye(2) - d.Ad[sl, sl], d.Bd[sl])
    # the output row that gives unit DC gain: c with c @ dc = 1 (any row along the filter's own output works)
    from admittance._lti import butterworth

    bw = butterworth(20.0, 2, 1)
    assert abs((bw.C @ at_wc)[0, 0]) / abs((bw.C @ dc)[0, 0]) == pytest.approx(1 / math.sqrt(2), rel=1e-9)


@pytest.mark.parametrize("cutoff, order", [(0.0, 1), (-5.0, 1), (math.inf, 1), (math.nan, 1), (True, 1),
                                           ("20", 1), (20.0, 0), (20.0, 5), (20.0, 1.0), (20.0, True)])
def test_bad_filters_are_refused(cutoff, order):
    with pytest.raises(InvalidInputError):
        with_force_filter(paper(), cutoff, order)


def test_a_second_filter_is_refused_and_rebuilt_plants_keep_the_filter():
    p = with_force_filter(paper(), 20.0)
    with pytest.raises(InvalidInputError, match="already has a force filter"):
        with_force_filter(p, 10.0)
    assert same_structure(paper(), paper()).nd == paper().nd
    assert same_structure(p, paper()).nd == p.nd and same_structure(p, p) is p
    for _, q in ParameterBox(payload=(-2.0, 2.0), damping_scale=(0.5, 1.5)).plants(p):
        assert force_filter_of(q) is not None and q.nd == p.nd
    fam = PlantFamily(p)
    q = fam.problem({"damping_scale": 0.5})
    assert force_filter_of(q) is not None and q.plant.A[1, 1] == pytest.approx(0.5 * p.plant.A[1, 1])


def test_the_configuration_declares_it_and_refuses_bad_values():
    text = default_config_text() + "\n[feedforward]\nforce_filter = 20.0\nforce_filter_order = 2\n"
    cfg = parse_config(text)
    assert force_filter_of(cfg.problem)["order"] == 2 and cfg.problem.nd == paper().nd + 2
    base = default_config_text()
    for extra, key in [("force_filter = -1.0", "feedforward.force_filter"), ('force_filter = "fast"', "force_filter"),
                       ("force_filter_order = 2", "feedforward.force_filter_order"),
                       ("force_filter = 20.0\nforce_filter_order = 9", "order")]:
        with pytest.raises((ConfigError, InvalidInputError), match=key):
            parse_config(base + f"\n[feedforward]\n{extra}\n")


def test_the_feed_forward_reaches_u_through_the_filter_only_when_fw2_is_zero():
    """With ``F_w2 = 0`` the controller's force path is strictly proper and passes through the filter's pole."""
    from admittance.controller import assemble_controller
    from admittance.feedforward.channels import lift, theta_to_gains, whitening
    from admittance.feedforward.vertices import loop_channel, vertex_program
    from admittance.synthesis import design

    best = {}
    for name, prob in (("plain", paper()), ("filtered", with_force_filter(paper(), 20.0))):
        nom = design(prob)
        F, L, Q = nom.nominal.F, nom.nominal.L, nom.robust.Q
        ch1, ch2 = lift(prob, F)
        M = whitening(ch1, ch2)
        sol = vertex_program(ch1.reparametrize(M), [loop_channel(prob, prob, F, L, Q).reparametrize(M)], M,
                             feedthrough=0.0)
        assert sol.phi is not None, sol.status
        Fd, Fw2 = theta_to_gains(M @ sol.phi, prob.nd, prob.plant.m, prob.plant.q2)
        assert abs(Fw2).max() <= 1e-6 * max(1.0, abs(Fd).max())
        K = assemble_controller(prob, F, L, Fd, np.zeros_like(Fw2), Q)
        p = prob.plant.p
        assert not np.asarray(K.D)[:, p:].any()  # no direct force term
        best[name] = sol.gamma
        if name == "filtered":
            assert Fd[0, prob.nd - 1] != 0  # the gains act on the filter state
            poles = np.linalg.eigvals(np.asarray(K.A))
            assert np.min(np.abs(poles + 2 * math.pi * 20.0)) < 1e-6 * 2 * math.pi * 20.0
            Hk = frequency_response(K, np.array([1e4]))[:, :, p:]
            assert np.abs(Hk).max() < 1e-2 * np.abs(frequency_response(K, np.array([1.0]))[:, :, p:]).max()
    # The filter state is freedom the program may use: the bound F_w2 = 0 costs no more with it.
    assert best["filtered"] <= best["plain"] * (1 + 1e-6)


def test_low_passed_force_feedback_renders_the_negative_damping_the_docstrings_state():
    """A mass ``m`` with ``u = K wc/(s + wc) f``: ``Re Z = -m K wc w^2 / (w^2 + (1 + K)^2 wc^2)``, built as a loop here."""
    m, K, wc = 1.2, 4.0, 2 * math.pi * 20.0
    # states [v, x_f]: m v' = f + K x_f, x_f' = wc (f - x_f); input f, output v
    A = np.array([[0.0, K / m], [0.0, -wc]])
    B = np.array([[1 / m], [wc]])
    C = np.array([[1.0, 0.0]])
    ws = np.logspace(-1, 5, 400)
    Y = np.array([(C @ np.linalg.solve(1j * w * np.eye(2) - A, B))[0, 0] for w in ws])
    Z = 1 / Y
    np.testing.assert_allclose(Z.real, -m * K * wc * ws**2 / (ws**2 + (1 + K) ** 2 * wc**2), rtol=1e-9, atol=1e-9)
    assert Z.real.min() == pytest.approx(-m * K * wc, rel=1e-3)  # its high-frequency end: ~600 N m s/rad here
