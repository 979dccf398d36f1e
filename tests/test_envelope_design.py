"""Design to the envelope (issue #23, item 3), checked against an independent rebuild of each deployed loop.

The rebuild here shares nothing with the code under test but the plant matrices and the deployed discrete
controller: the joint with a limb ``(m_h, d_h, k_h)`` on its port is written by hand
(``(m + m_h) q'' = u - (k + k_h) q - (b + d_h) q'``), discretized with ``scipy.linalg.expm`` of its own
augmented matrix, the force sample ``w2(t_k^-) = -(m_h q'' + d_h q' + k_h q)`` sees the input held over the
previous sample, and passivity is judged on a dense frequency grid of the continuous closed loop written
out by hand as well.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg as sla

from admittance.controller import assemble_controller, sampled_controller
from admittance.envelope import Deployment, EnvironmentBox, ParameterBox, design_for_envelope
from admittance.envelope.design import EnvelopeDesign, certify_member
from admittance.examples import paper
from admittance.exceptions import EnvelopeError, InvalidInputError
from admittance.feedforward.channels import theta_to_gains
from admittance.feedforward.vertices import loop_channel
from admittance.synthesis import design

RATE = 1000.0
UNCERTAINTY = ParameterBox(payload=(-2.0, 2.0), damping_scale=(0.5, 1.5))


def joint(payload: float, friction: float) -> tuple[float, float, float]:
    """Inertia, damping, stiffness of the paper joint with a point mass at 0.3 m (hanging) and a friction factor."""
    return 1.2 + payload * 0.09, 7.232 * friction, 10.0 + payload * 9.81 * 0.3


def hand_admittance(Kc, mbk, ws):
    """``z2/w2`` of the joint ``mbk`` under the continuous controller ``Kc`` ([q; w2] -> u), on ``ws``."""
    m, b, k = mbk
    Ak, Bk, Ck, Dk = Kc
    out = []
    for w in ws:
        s = 1j * w
        # q = (u + w2) / (m s^2 + b s + k), u = Kq q + Kw w2 with Kq, Kw the controller's transfer functions.
        R = np.linalg.solve(s * np.eye(Ak.shape[0]) - Ak, Bk)
        Kq, Kw = (Ck @ R[:, 0] + Dk[0, 0])[0], (Ck @ R[:, 1] + Dk[0, 1])[0]
        q = (1 + Kw) / (m * s * s + b * s + k - Kq)
        out.append(s * q)
    return np.array(out)


def hand_radius(Kd, mbk, mh, dh, kh, T=1.0 / RATE):
    """Spectral radius of the hand-built sampled loop: joint + limb, ZOH on u, force sample before the new u."""
    m, b, k = mbk
    M, B, K = m + mh, b + dh, k + kh
    Ac = np.array([[0.0, 1.0], [-K / M, -B / M]])
    Bc = np.array([[0.0], [1.0 / M]])
    big = np.zeros((3, 3))
    big[:2, :2], big[:2, 2:] = Ac, Bc
    E = sla.expm(big * T)
    Phi, Gam = E[:2, :2], E[:2, 2:]
    Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(X, float)) for X in Kd)
    ns = Ak.shape[0]
    # z = [q, q', s, u_prev]; w2 = -(mh qdd + dh qd + kh q) with qdd = (u_prev - K q - B qd)/M.
    acc = np.array([-K / M, -B / M, *np.zeros(ns), 1.0 / M])
    w2 = -(mh * acc + dh * np.r_[0.0, 1.0, np.zeros(ns + 1)] + kh * np.r_[1.0, 0.0, np.zeros(ns + 1)])
    y = np.r_[1.0, 0.0, np.zeros(ns + 1)]
    S = np.hstack([np.zeros((ns, 2)), np.eye(ns), np.zeros((ns, 1))])
    meas = np.vstack([y, w2])
    u = Ck @ S + Dk @ meas
    top = Phi @ np.hstack([np.eye(2), np.zeros((2, ns + 1))]) + Gam @ u
    Atr = np.vstack([top, Ak @ S + Bk @ meas, u])
    return float(np.abs(np.linalg.eigvals(Atr)).max())


@pytest.fixture(scope="module")
def nominal():
    return design(paper())


def test_vertex_channel_is_the_hand_built_loop_and_affine_in_the_gains(nominal):
    p = paper()
    F, L, Q = nominal.nominal.F, nominal.nominal.L, nominal.robust.Q
    pl = UNCERTAINTY.plant(p, {"payload": 2.0, "damping_scale": 0.5})
    ch = loop_channel(p, pl, F, L, Q)
    rng = np.random.default_rng(3)
    ws = np.logspace(-2, 4, 25)
    thetas = [np.r_[nominal.feedforward.Fd.ravel(), nominal.feedforward.Fw2.ravel()] + rng.normal(size=3) * s
              for s in (0.0, 50.0, 50.0)]
    vals = []
    for th in thetas:
        Fd, Fw2 = theta_to_gains(th, 2, 1, 1)
        Kc = assemble_controller(p, F, L, Fd, Fw2, Q)
        want = hand_admittance(Kc, joint(2.0, 0.5), ws)
        B = ch.B0 + np.tensordot(th, ch.Bt, 1)
        got = np.array([(ch.C @ np.linalg.solve(1j * w * np.eye(ch.order) - ch.A, B))[0, 0] for w in ws])
        np.testing.assert_allclose(got, want, rtol=1e-7, atol=1e-12)
        vals.append(got)
    # Affine: the map at the mean of two gains is the mean of the maps.
    Fd, Fw2 = theta_to_gains((thetas[1] + thetas[2]) / 2, 2, 1, 1)
    mid = hand_admittance(assemble_controller(p, F, L, Fd, Fw2, Q), joint(2.0, 0.5), ws)
    np.testing.assert_allclose(mid, (vals[1] + vals[2]) / 2, rtol=1e-7, atol=1e-12)


def test_hand_radius_agrees_with_the_nominal_numbers_of_the_issue(nominal):
    # Issue #23: the exported paper controller at 1 kHz, spectral radius 0.99885 at 0.39 kg m^2, 1.034 at 0.41.
    Kd = nominal.sampled_controller(RATE).system
    assert hand_radius(Kd, joint(0, 1), 0.39, 0, 0) == pytest.approx(0.99885, abs=2e-5)
    assert hand_radius(Kd, joint(0, 1), 0.41, 0, 0) == pytest.approx(1.034, abs=1e-3)


def test_member_verdicts_agree_with_a_dense_frequency_grid(nominal):
    # The nominal design is not passive on the heavy, low-friction vertex (issue #23: 1 % of the sweep fails).
    p = paper()
    ws = np.logspace(-3, 5, 4000)
    heavy = certify_member(p, UNCERTAINTY.plant(p, {"payload": 2.0, "damping_scale": 0.5}), nominal.controller, 0.0, "heavy")
    assert heavy.verdict == "fails" and not heavy.passive
    assert hand_admittance(nominal.controller, joint(2.0, 0.5), ws).real.min() < 0
    light = certify_member(p, p, nominal.controller, 0.0, "nominal")
    assert light.verdict == "certified" and light.output_index > 1.0
    assert hand_admittance(nominal.controller, joint(0.0, 1.0), ws).real.min() >= 0
    # The index is the rendered damping min Re(1/T): declared above it, the verdict is "fails".
    re_z = (1 / hand_admittance(nominal.controller, joint(0.0, 1.0), ws)).real.min()
    assert light.output_index == pytest.approx(re_z, rel=1e-3)
    assert certify_member(p, p, nominal.controller, 1.1 * re_z, "nominal").verdict == "fails"


def test_uncertainty_ranges_become_vertex_plants():
    p = paper()
    plants = UNCERTAINTY.plants(p)
    assert len(plants) == 4 and len(UNCERTAINTY.plants(p, 3)) == 9
    for params, pl in plants:
        m, b, k = joint(params["payload"], params["damping_scale"])
        np.testing.assert_allclose(pl.plant.A, [[0, 1], [-k / m, -b / m]], rtol=1e-12)
    assert all(np.array_equal(a, b) for a, b in zip(UNCERTAINTY.plant(p, {}).plant.matrices().values(),
                                                    p.plant.matrices().values()))
    with pytest.raises(InvalidInputError, match="scale factor"):
        ParameterBox(damping_scale=(-1.0, 1.0))
    with pytest.raises(InvalidInputError, match="positive definite"):
        ParameterBox(payload=(-20.0, 0.0)).plants(p)


def test_bad_input_is_refused(nominal):
    box = EnvironmentBox.uniform(2, mass=(0.0, 1.0))
    with pytest.raises(InvalidInputError, match="ports"):
        design_for_envelope(paper(), box, Deployment(RATE), nominal=nominal)
    with pytest.raises(InvalidInputError, match="index"):
        design_for_envelope(paper(), EnvironmentBox(mass=(0, 1), damping=(0, 0), stiffness=(0, 0)), Deployment(RATE),
                            index=-1.0, nominal=nominal)


def _outcome(box, nominal, **kw) -> tuple[EnvelopeDesign, EnvelopeError | None]:
    try:
        return design_for_envelope(paper(), box, Deployment(RATE), UNCERTAINTY, nominal=nominal, **kw), None
    except EnvelopeError as exc:
        assert isinstance(exc.design, EnvelopeDesign)
        return exc.design, exc


def _check_against_rebuild(res: EnvelopeDesign, box: EnvironmentBox, points: int) -> None:
    """Every verdict of ``res`` against the hand-built loops (members: dense frequency grid; box: dense grid)."""
    p = paper()
    ff = res.design.feedforward
    K = assemble_controller(p, res.design.nominal.F, res.design.nominal.L, ff.Fd, ff.Fw2, res.design.robust.Q)
    ws = np.logspace(-3, 5, 2000)
    for mem in res.members:
        params = {"payload": 0.0, "damping_scale": 1.0}
        if mem.label != "nominal":
            params.update({k: float(v) for k, v in (kv.split("=") for kv in mem.label.split(", "))})
        re = hand_admittance(K, joint(params["payload"], params["damping_scale"]), ws).real
        if mem.verdict == "certified":
            assert re.min() >= -1e-9 * np.abs(re).max(), mem
        if mem.verdict == "fails":
            assert re.min() < 0, mem
    Kd = sampled_controller(p, res.design.nominal.F, res.design.nominal.L, ff.Fd, ff.Fw2, res.design.robust.Q, 1 / RATE)
    (m0, m1), (d0, d1), (k0, k1) = box.mass[0], box.damping[0], box.stiffness[0]
    grid = [(mh, dh, kh) for mh in np.linspace(m0, m1, points) for dh in np.linspace(d0, d1, 3 if d1 > d0 else 1)
            for kh in np.linspace(k0, k1, points if k1 > k0 else 1)]
    for label, b in res.box.items():
        params = {"payload": 0.0, "damping_scale": 1.0}
        if label != "nominal":
            params.update({k: float(v) for k, v in (kv.split("=") for kv in label.split(", "))})
        mbk = joint(params["payload"], params["damping_scale"])
        radii = np.array([hand_radius(Kd, mbk, *e) for e in grid])
        if b.verdict == "stable":
            assert radii.max() < 1.0, (label, radii.max())
        if b.verdict == "unstable":
            (mh,), (dh,), (kh,) = b.unstable_point
            assert hand_radius(Kd, mbk, mh, dh, kh) > 1.0


@pytest.mark.slow
def test_a_limb_box_is_designed_certified_and_the_sweep_agrees(nominal):
    # A limb up to 0.6 kg m^2 (above the nominal design's threshold m/(F_w2 - 1) = 0.4), no contact spring.
    box = EnvironmentBox(mass=(0.0, 0.6), damping=(0.0, 0.0), stiffness=(0.0, 0.0))
    res, exc = _outcome(box, nominal, box_members="all", max_cells=300)
    assert res.feedthrough is not None and res.feedthrough < float(nominal.feedforward.Fw2[0, 0])
    assert res.hinf_envelope >= res.hinf_nominal * (1 - 1e-6)  # a price, never a gain
    # The nominal design is unstable with 0.6 kg m^2 on the port (hand-built loop), the envelope design is not
    # on the screen.
    assert hand_radius(nominal.sampled_controller(RATE).system, joint(0, 1), 0.6, 0, 0) > 1.0
    assert res.nominal_screen_radius > 1.0 > res.screen_radius
    _check_against_rebuild(res, box, 31)
    # Sweep: payload x friction x limb mass at the rate, every member of the hand-built family.
    Kd = res.design.sampled_controller(RATE).system
    for pay in (-2.0, 0.0, 2.0):
        for fr in (0.5, 1.0, 1.5):
            for mh in np.linspace(0.0, 0.6, 13):
                assert hand_radius(Kd, joint(pay, fr), mh, 0.0, 0.0) < 1.0, (pay, fr, mh)
    d = json.loads(json.dumps(res.to_dict()))
    assert d["certified"] == res.certified and len(d["members"]) == len(res.members)
    assert d["price"]["hinf_z1w2_envelope"] == pytest.approx(res.hinf_envelope)
    assert d["rate"] == RATE and d["environment"][0]["mass"] == [0.0, 0.6]
    if exc is None:
        assert res.certified


@pytest.mark.slow
def test_the_paper_target_is_refused_with_the_largest_certified_envelope(nominal):
    # Issue #23's target: limb [0, 1], damping [0, 5], contact [0, 1e3] at 1 kHz with payload and friction.
    box = EnvironmentBox(mass=(0.0, 1.0), damping=(0.0, 5.0), stiffness=(0.0, 1e3))
    res, exc = _outcome(box, nominal, box_members="nominal", max_cells=60)
    assert exc is not None, res.describe()
    msg = str(exc)
    assert "Largest certified: limb mass" in msg and "contact stiffness" in msg and "What would buy the rest" in msg
    # Each range alone may be certified (the limb alone is, up to 1) while the box as a whole is not.
    assert exc.largest_mass is not None and 0.0 <= exc.largest_mass <= 1.0
    assert "passivity index" in msg  # what buys an undecided box: rendered damping (or a larger cell budget)
    assert exc.largest_stiffness is not None and 0.0 <= exc.largest_stiffness <= 1e3
    _check_against_rebuild(res, box, 9)


@pytest.mark.slow
def test_a_contact_box_is_certified_and_a_sweep_over_payload_friction_stiffness_agrees(nominal):
    # Contact up to 100 N m/rad, no limb: no feed-through bound is needed, only passivity at every vertex (the
    # nominal design fails it at payload +2 kg, friction x0.5), certified after the smallest step towards theta = 0.
    box = EnvironmentBox(mass=(0.0, 0.0), damping=(0.0, 0.0), stiffness=(0.0, 100.0))
    res, exc = _outcome(box, nominal, box_members="all", max_cells=300)
    assert exc is None, str(exc)
    assert res.certified and res.feedthrough is None and res.worst_index() > 0
    assert res.hinf_nominal <= res.hinf_envelope < 1.05 * res.hinf_nominal
    _check_against_rebuild(res, box, 41)
    Kc, Kd = res.design.controller, res.design.sampled_controller(RATE).system
    ws = np.logspace(-3, 5, 2000)
    for pay in (-2.0, -1.0, 0.0, 1.0, 2.0):
        for fr in (0.5, 0.75, 1.0, 1.25, 1.5):
            assert hand_admittance(Kc, joint(pay, fr), ws).real.min() >= 0, (pay, fr)
            for kh in np.linspace(0.0, 100.0, 11):
                assert hand_radius(Kd, joint(pay, fr), 0.0, 0.0, kh) < 1.0, (pay, fr, kh)


def test_the_declared_uncertainty_gives_the_same_vertex_plants():
    # One meaning (issue #23 item 1): the config's [uncertainty] table and the design's parameter box agree.
    from admittance.envelope import Uncertainty

    declared = Uncertainty(payload=(-2.0, 2.0), lever=0.3, damping_scale=(0.5, 1.5))
    box = ParameterBox.from_declared(declared)
    assert box == UNCERTAINTY
    p = paper()
    for (c1, p1), (c2, p2) in zip(box.plants(p), UNCERTAINTY.plants(p)):
        assert c1 == c2 and np.array_equal(p1.plant.A, p2.plant.A)
    with pytest.raises(InvalidInputError, match="pose box"):
        ParameterBox.from_declared(Uncertainty(pose=((-0.1, 0.1),)))


@pytest.mark.slow
def test_a_declared_passivity_index_is_bought_and_checked_on_the_hand_built_loops(nominal):
    # The output-strict LMIs fail in the solver on these vertex channels; the index is then bought by moving the
    # gains towards theta = 0, and every member must render at least that damping: Re Z = Re 1/T >= index.
    box = EnvironmentBox(mass=(0.0, 0.0), damping=(0.0, 0.0), stiffness=(0.0, 100.0))
    plain, _ = _outcome(box, nominal, box_members="nominal", max_cells=300)
    res, exc = _outcome(box, nominal, box_members="nominal", max_cells=300, index=1.0)
    assert exc is None, str(exc)
    assert res.certified and min(m.output_index for m in res.members) >= 1.0
    assert res.to_dict()["index"] == 1.0 and res.hinf_envelope >= plain.hinf_envelope * (1 - 1e-9)
    ff = res.design.feedforward
    K = assemble_controller(paper(), res.design.nominal.F, res.design.nominal.L, ff.Fd, ff.Fw2, res.design.robust.Q)
    ws = np.logspace(-3, 5, 3000)
    for pay in (-2.0, 0.0, 2.0):
        for fr in (0.5, 1.0, 1.5):
            Z = 1 / hand_admittance(K, joint(pay, fr), ws)
            assert Z.real.min() >= 1.0 * (1 - 1e-6), (pay, fr, Z.real.min())
