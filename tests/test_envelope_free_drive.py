"""The envelope design and the deployed-loop analysis of a free-drive design (Remark 1: zero desired stiffness).

A free-drive controller integrates the force along the free axes: the loop at rest in a drifted posture is an
exact mode (at 0 in continuous time, at 1 sampled), a bounded motion that the port velocity does not see.
Every check here is against a rebuild that does not use the code that removes it:

* ``T_z2w2`` of a plant of the set: the quotient of :func:`closed_admittance` against the loop solved at
  ``s = j w`` from the plant's and the controller's own matrices (the drift's pole cancels at every ``w != 0``);
* the program's channel of a plant (:func:`loop_channel` with the drift's gain forced) against that same
  loop with the controller of the expanded gains;
* the sampled loop's radius without its drift against all the eigenvalues of the full transition matrix: ``r``
  of them at 1 (to rounding), the rest below the radius reported;
* the envelope design: every member's positive-real condition on a dense grid of the rebuilt loop, and
  ``||T_z1w2||`` finite (the drift's gain ``F_d W = U - F X``);
* box certificates against a dense grid of environments, and a time simulation of the coupled loop (the
  robot with a limb on its free axis: the velocity decays, the position stays bounded).

Tolerances: frequency responses of two realizations of one map to 1e-8 relative (gains ~1e2 to 1e3);
the eigenvalues at 1 to 1e-9 (their rounding in a 20-state transition matrix).
"""

import numpy as np
import pytest

from _problems import EXAMPLES
from admittance._lti import SS
from admittance.builders import joint_problem
from admittance.config import load_config
from admittance.controller import assemble_controller, sampled_controller
from admittance.envelope import Deployment, EnvironmentBox, ParameterBox, box_stability, design_for_envelope
from admittance.envelope.loop import SampledCoupledLoop, spectral_radius
from admittance.envelope.port import port_passivity
from admittance.export import deploy
from admittance.feedforward.channels import lift, theta_to_gains
from admittance.feedforward.vertices import closed_admittance, loop_channel
from admittance.freedrive import axis_modes, expand_gains, reduced_problem, steady_state
from admittance.synthesis import design

PAPER_FREE = dict(inertia=1.2, damping=7.232, stiffness=10.0, desired_inertia=0.24, desired_damping=1.4464,
                  desired_stiffness=0.0)


@pytest.fixture(scope="module")
def elbow():
    """The two-link arm with no desired spring on the elbow (examples/two_link_free_elbow.toml) and its design."""
    p = load_config(EXAMPLES / "two_link_free_elbow.toml").problem
    return p, design(p, gamma="optimal")


def _deployed(d, rate=1000.0):
    """The controller ``admittance export --rate`` writes, as a discrete state-space model."""
    dep = deploy(d, rate, measure_float=False)
    return SS(dep.A, dep.B, dep.C, dep.D)


def _loop_response(plant, K, w):
    """``T_z2w2(j w)`` of ``plant`` under ``K = [y; w2] -> u``, solved from the matrices (no state-space loop)."""
    P = plant.plant
    s = 1j * w
    Ak, Bk, Ck, Dk = K
    Kf = Ck @ np.linalg.solve(s * np.eye(Ak.shape[0]) - Ak, Bk) + Dk  # u = Ky y + Kw w2
    Ky, Kw = Kf[:, :P.p], Kf[:, P.p:]
    R = np.linalg.inv(s * np.eye(P.n) - P.A)
    # x = R (B2 w2 + B3 (Ky C3 x + Kw w2))  ->  (I - R B3 Ky C3) x = R (B2 + B3 Kw) w2
    X = np.linalg.solve(np.eye(P.n) - R @ P.B3 @ Ky @ P.C3, R @ (P.B2 + P.B3 @ Kw))
    return P.Cd @ X


def _tf(G, w):
    A, B, C, D = G
    return C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D


def _perturbed(p, scale):
    """The plant with its damping scaled (the set's member), built by ParameterBox."""
    return ParameterBox(damping_scale=(scale, scale)).plant(p, {"damping_scale": scale})


def test_closed_admittance_removes_the_drift_and_keeps_the_map(elbow):
    p, d = elbow
    for plant in (p, _perturbed(p, 0.6)):
        T = closed_admittance(p, plant, d.controller)
        assert np.linalg.eigvals(T.A).real.max() < 0  # the drift removed: Hurwitz
        for w in (1e-2, 0.3, 3.0, 40.0):
            ref = _loop_response(plant, d.controller, w)
            assert np.allclose(_tf(T, w), ref, rtol=1e-8, atol=1e-10 * np.abs(ref).max())


def test_program_channel_of_a_plant_is_its_loop(elbow):
    p, d = elbow
    F, L, Q = d.nominal.F, d.nominal.L, d.robust.Q
    modes = axis_modes(p.desired)
    steady = steady_state(p, modes)
    red = reduced_problem(p, modes, steady)
    rng = np.random.default_rng(4)
    ch1, _ = lift(red, F)
    for plant in (p, _perturbed(p, 1.4)):
        ch = loop_channel(p, plant, F, L, Q)
        assert ch.Bt.shape[0] == ch1.Bt.shape[0] == red.nd * p.plant.m + p.plant.m * p.plant.q2
        theta = rng.normal(size=ch.Bt.shape[0])
        fd_s, fw2 = theta_to_gains(theta, red.nd, p.plant.m, p.plant.q2)
        K = assemble_controller(p, F, L, expand_gains(modes, steady, F, fd_s), fw2, Q)
        for w in (0.05, 1.0, 25.0):
            ref = _loop_response(plant, K, w)
            got = ch.values(np.array([w]), theta)[0]
            assert np.allclose(got, ref, rtol=1e-8, atol=1e-9 * np.abs(ref).max())


def test_envelope_design_of_a_free_drive_problem_every_member_passive(elbow):
    p, d = elbow
    z = ((0.0, 0.0),) * p.plant.q2
    res = design_for_envelope(p, EnvironmentBox(z, z, z), Deployment(1000.0), ParameterBox(damping_scale=(0.5, 1.5)),
                              nominal=d)
    # The price is a point of the program's optimal set, which the kernels land on differently (measured: x1.00007
    # on Haswell/Zen, x1.0135 under Prescott); certified either way.
    assert res.certified and res.price < 1.02
    assert all(m.verdict == "certified" for m in res.members)
    ed = res.design
    # ||T_z1w2|| finite: the drift's gain forced (F_d W = U - F X).
    modes = axis_modes(p.desired)
    steady = steady_state(p, modes)
    assert np.allclose(ed.feedforward.Fd @ modes.W, steady.U - d.nominal.F @ steady.X, rtol=1e-9, atol=1e-9)
    assert np.isfinite(res.hinf_envelope)
    ws = np.logspace(-3, 3, 200)
    for scale in (0.5, 1.0, 1.5):
        plant = _perturbed(p, scale)
        herm = [np.linalg.eigvalsh(H + H.conj().T).min() for H in (_loop_response(plant, ed.controller, w) for w in ws)]
        size = max(np.abs(_loop_response(plant, ed.controller, w)).max() for w in ws[::20])
        assert min(herm) >= -1e-9 * size, scale
    # Every box certified on the bare sampled loop: the drift is not an instability.
    assert all(b.stable for b in res.box.values())


def test_sampled_radius_without_the_drift_is_the_rest_of_the_spectrum(elbow):
    p, d = elbow
    K = _deployed(d)
    for delay in (0, 1):
        dp = Deployment(1000.0, delay_samples=delay)
        loop = SampledCoupledLoop(p, K, dp)
        for mass, damping, stiffness, drifts in ((0.0, 0.0, 0.0, 1), ((0.05, 0.02), (0.3, 0.0), (5.0, 0.0), 1),
                                                 ((0.05, 0.02), 0.0, (0.0, 3.0), 0)):
            A = loop.transition(mass, damping, stiffness)
            ev = np.linalg.eigvals(A)
            near = np.abs(ev - 1.0) < 1e-9
            assert near.sum() == drifts, (delay, mass, stiffness)  # one free axis: one drift where no spring holds it
            rho = loop.radius(A)
            assert rho == pytest.approx(np.abs(ev[~near]).max(), rel=1e-10)
            assert rho < 1.0
            assert (loop.drift(A) is not None) == bool(drifts)


def test_coupled_free_axis_settles_anywhere_with_bounded_motion(elbow):
    """Time simulation of the sampled loop from an initial velocity: the velocity decays, the position stays put."""
    p, d = elbow
    K = _deployed(d)
    loop = SampledCoupledLoop(p, K, Deployment(1000.0))
    A = loop.transition((0.05, 0.05), (0.2, 0.2), (0.0, 0.0))
    z = np.zeros(A.shape[0])
    P = p.plant
    # The elbow's velocity state: x = [q; q'] for the joints model; push the elbow.
    z[P.n - 1] = 0.1
    pos = []
    for _ in range(20000):
        z = A @ z
        pos.append(z[1])
    vel = abs(z[P.n - 1])
    assert vel < 1e-6 and np.isfinite(pos[-1])
    assert abs(pos[-1] - pos[-2000]) < 1e-6  # at rest, wherever the push left it
    assert max(abs(v) for v in pos) < 1.0


@pytest.mark.slow
def test_box_certificate_on_a_free_axis_with_a_limb(elbow):
    p, d = elbow
    K = _deployed(d)
    # A limb on the free elbow (mass, damping), a spring on the shoulder (its desired spring holds it anyway).
    box = EnvironmentBox(((0.0, 0.0), (0.0, 0.01)), ((0.0, 0.0), (0.0, 0.5)), ((0.0, 20.0), (0.0, 0.0)))
    res = box_stability(p, K, Deployment(1000.0), box, max_cells=4000)
    assert res.verdict == "stable", res.describe()
    assert res.drift_modes == 1 and "drift" in res.describe()
    # A dense grid agrees (the full spectrum: one eigenvalue at 1, the drift, and the rest inside).
    loop = SampledCoupledLoop(p, K, Deployment(1000.0))
    for m2 in np.linspace(0, 0.01, 4):
        for d2 in np.linspace(0, 0.5, 3):
            for k1 in np.linspace(0, 20.0, 4):
                ev = np.abs(np.linalg.eigvals(loop.transition((0.0, m2), (0.0, d2), (k1, 0.0))))
                ev.sort()
                assert ev[-1] == pytest.approx(1.0, abs=1e-9) and ev[-2] < 1.0


def test_box_with_a_spring_from_zero_on_the_free_axis_is_not_certified_at_that_face(elbow):
    """The slow pole of a spring on a free axis tends to 1 with the spring: that face is said undecided."""
    p, d = elbow
    K = _deployed(d)
    box = EnvironmentBox(((0.0, 0.0), (0.0, 0.0)), ((0.0, 0.0), (0.0, 0.0)), ((0.0, 0.0), (0.0, 10.0)))
    res = box_stability(p, K, Deployment(1000.0), box, max_cells=300)
    assert res.verdict == "undecided" and res.evaluated == 0 and "port(s) [1]" in res.describe()
    # The same spring range on the shoulder (its desired spring holds it: no drift there) is certified.
    box = EnvironmentBox(((0.0, 0.0), (0.0, 0.0)), ((0.0, 0.0), (0.0, 0.0)), ((0.0, 10.0), (0.0, 0.0)))
    assert box_stability(p, K, Deployment(1000.0), box, max_cells=300).stable
    # A tiny spring on the free elbow is a spring: no drift removed (the slow pole, 1 - 1e-9 here, stays in).
    loop = SampledCoupledLoop(p, K, Deployment(1000.0))
    A = loop.transition(0.0, 0.0, (0.0, 1e-6))
    assert loop.drift(A, (0.0, 1e-6)) is None and loop.drift(A) is not None  # a tolerance alone would remove it
    assert spectral_radius(p, K, Deployment(1000.0), stiffness=(0.0, 1e-6)) == pytest.approx(
        np.abs(np.linalg.eigvals(A)).max(), abs=1e-15)
    tiny = box_stability(p, K, Deployment(1000.0), EnvironmentBox(((0.0, 0.0),) * 2, ((0.0, 0.0),) * 2,
                                                                  ((0.0, 0.0), (1e-7, 1e-6))), max_cells=30)
    # Certified with the slow pole in the loop (1 - 5e-10 at the centre), nothing removed.
    assert tiny.stable and tiny.drift_modes == 0 and tiny.worst_radius > 1 - 1e-8
    # Started above 0 on the elbow it is certified too (no drift: the spring holds the posture).
    box = EnvironmentBox(((0.0, 0.0), (0.0, 0.0)), ((0.0, 0.0), (0.0, 0.0)), ((0.0, 0.0), (5.0, 10.0)))
    assert box_stability(p, K, Deployment(1000.0), box, max_cells=3000).stable
    assert spectral_radius(p, K, Deployment(1000.0), stiffness=(0.0, 1e-3)) > 1 - 1e-5  # the slow pole, about 1 - T k / b


def test_port_passivity_of_a_free_drive_design_is_not_an_unstable_loop():
    p = joint_problem(**PAPER_FREE)
    d = design(p, gamma="optimal")
    dep = Deployment(1000.0, filter_cutoff=100.0)
    Kd = sampled_controller(p, d.nominal.F, d.nominal.L, d.feedforward.Fd, d.feedforward.Fw2, d.robust.Q, dep.period)
    res = port_passivity(p, Kd, dep, subsamples=(4, 8))
    assert res.stable and res.spectral_radius < 1.0
    assert np.all(np.isfinite(res.margins))


def test_full_transition_has_the_drift_eigenvalue_without_removal():
    """Without the drift's removal the radius is 1 to rounding: what the analyses reported before."""
    p = joint_problem(**PAPER_FREE)
    d = design(p, gamma="optimal")
    K = _deployed(d)
    A = SampledCoupledLoop(p, K, Deployment(1000.0)).transition(0.3, 0.0, 0.0)
    assert np.abs(np.linalg.eigvals(A)).max() == pytest.approx(1.0, abs=1e-9)
    assert spectral_radius(p, K, Deployment(1000.0), mass=0.3) < 1.0


# -- a URDF model's declared uncertainty (the pose box), the planar arm with a free axis ------------------------

PLANAR_FREE = """
[plant]
model = "urdf"
robot = "planar_arm"
pose = [0.3, 0.8, -0.5]
frame = "tool"
axes = ["x", "z"]
noise = 0.001

[desired]
inertia = 1.5
damping = 15.0
stiffness = [0.0, 100.0]

[weights]
position = 1000.0
velocity = 10.0
effort = 1.0
null_position = 100.0
null_velocity = 10.0

[robust]
gamma = "optimal"
gamma_margin = 0.05

[deployment]
rate = 1000.0

[environment]
mass = [0.0, 0.0]

[uncertainty]
{uncertainty}
"""


def _planar(tmp_path, uncertainty):
    pytest.importorskip("pinocchio", reason="the robots extra (pip install 'admittance[robots]') is not installed")
    path = tmp_path / "planar_free.toml"
    path.write_text(PLANAR_FREE.format(uncertainty=uncertainty))
    return path, load_config(path)


def test_declared_pose_box_of_a_urdf_model_as_the_sweep_builds_it(tmp_path):
    from admittance.sweep.plant import PlantFamily
    from admittance.sweep.schedule import declared_plants

    _, cfg = _planar(tmp_path, "pose = [-0.05, 0.05]\npayload = [0.0, 0.5]")
    fam = PlantFamily(cfg.problem)
    program, members = declared_plants(fam, cfg.envelope.uncertainty)
    # Program: the payload's other end at the design pose, and each joint at either end (2 N); members: the
    # 2 ** 4 corners (payload x 3 joints).
    assert sorted(program) == sorted(["payload=0.5"] + [f"q{i}={q0 + s:.6g}" for i, q0 in zip((1, 2, 3), (0.3, 0.8, -0.5))
                                                        for s in (-0.05, 0.05)])
    assert len(members) == 16
    q = fam.problem({"q2": 0.8 + 0.05})  # the pose plus the offset, as declared
    assert np.array_equal(program["q2=0.85"].plant.A, q.plant.A)
    # A range of one value applies to every plant (here a payload of 0.5 kg on each pose of the box).
    _, cfg = _planar(tmp_path, "pose = [-0.05, 0.05]\npayload = [0.5, 0.5]")
    program, members = declared_plants(fam, cfg.envelope.uncertainty)
    loaded = fam.problem({"payload": 0.5, "q2": 0.8 + 0.05})
    assert np.array_equal(program["q2=0.85"].plant.A, loaded.plant.A) and len(program) == 6 and len(members) == 8


def test_free_axis_with_a_pose_box_is_refused_with_the_proof(tmp_path):
    from admittance.cli import main

    path, cfg = _planar(tmp_path, "pose = [-0.05, 0.05]")
    p = cfg.problem
    d = design(p, gamma="optimal")
    with pytest.raises(Exception, match="admittance at DC is fixed by the feedback") as info:
        from admittance.frontend import envelope_design

        envelope_design(cfg, d)
    assert type(info.value).__name__ == "InfeasibleError"
    # The proof, rebuilt: near DC the loop of a perturbed pose renders a velocity admittance whose Hermitian part is
    # indefinite, with any feed-forward (the nominal design's, and none at all).
    from admittance.sweep.plant import PlantFamily

    plant = PlantFamily(p).problem({"q2": 0.85})
    for K in (d.controller, assemble_controller(p, d.nominal.F, d.nominal.L, d.feedforward.Fd,
                                                0 * d.feedforward.Fw2, d.robust.Q)):
        H = _loop_response(plant, K, 1e-7)
        lam = np.linalg.eigvalsh(H + H.conj().T)
        assert lam.min() < -1e-5 * lam.max()
    # The nominal plant is fine (the drift moves the port along x only).
    H = _loop_response(p, d.controller, 1e-7)
    assert np.linalg.eigvalsh(H + H.conj().T).min() > -1e-9
    # The command line: one error line, exit 2.
    assert main(["design", str(path)]) == 2


# -- the Panda (example-robot-data): the README's figures ------------------------------------------------------

def _panda(name):
    pytest.importorskip("pinocchio", reason="the robots extra (pip install 'admittance[robots]') is not installed")
    from _problems import has_panda

    if not has_panda():
        pytest.skip("example-robot-data is not installed")
    return load_config(EXAMPLES / name)


def test_cartesian_panda_envelope_is_refused_with_the_proof(capsys):
    from admittance.cli import main

    _panda("panda_envelope.toml")
    assert main(["design", str(EXAMPLES / "panda_envelope.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "'q2=-0.885'" in err and "fixed by the feedback" in err
    lam = float(err.split("has the eigenvalue ")[1].split()[0])
    assert -3e-4 < lam < -1.5e-4  # the README's -2.3e-4


def test_cartesian_panda_trade_off_at_one_sample_of_delay():
    """The README's numbers: the nominal feed-forward with a 0.5 kg hand, none with a 3 kN/m contact on z."""
    cfg = _panda("panda_envelope.toml")
    p = cfg.problem
    d = design(p, gamma="optimal")
    dep = Deployment(1000.0, delay_samples=1)
    K = _deployed(d)
    assert spectral_radius(p, K, dep) < 1.0  # the robot alone: stable, the drift of x and y removed
    # The nominal (14) of the redundant arm has a non-unique optimum: the kernels land on different F_w2 (norm 1.09
    # on Haswell/Zen, 1.13 Sandybridge, 1.37 Prescott) and the radius with a 0.5 kg hand is 1.11, 1.08, 1.22:
    # unstable on each.
    assert 1.05 < spectral_radius(p, K, dep, mass=0.5) < 1.3
    K0 = sampled_controller(p, d.nominal.F, d.nominal.L, d.feedforward.Fd, 0 * d.feedforward.Fw2, d.robust.Q,
                            dep.period)
    assert spectral_radius(p, K0, dep, mass=2.0) < 1.0
    assert spectral_radius(p, K0, dep, stiffness=(0.0, 0.0, 3000.0)) == pytest.approx(1.0005, abs=2e-4)


@pytest.mark.slow
def test_panda_joint_space_pose_box_envelope_design():
    """examples/panda_urdf_joints_envelope.toml: 15 program plants, the 128 corners certified too, price ~1."""
    from admittance.frontend import envelope_design

    cfg = _panda("panda_urdf_joints_envelope.toml")
    d = design(cfg.problem, gamma="optimal", gamma_margin=cfg.gamma_margin)
    res = envelope_design(cfg, d)
    assert res.certified and len(res.members) == 143
    assert sum(m.in_program for m in res.members) == 15
    assert res.price < 1.01 and res.worst_index() > 0.01
    assert res.alignment is not None and not res.alignment.robust  # gamma not met by the aligned Q: said
    # Rebuilt: a corner's loop passive on a grid (its own loop, from the matrices).
    from admittance.sweep.plant import PlantFamily

    fam = PlantFamily(cfg.problem)
    corner = fam.problem({f"q{i + 1}": float(q + (0.1 if i % 2 else -0.1)) for i, q in enumerate(fam.pose)})
    ws = np.logspace(-2, 3, 60)
    H = [_loop_response(corner, res.design.controller, w) for w in ws]
    herm = min(np.linalg.eigvalsh(h + h.conj().T).min() for h in H)
    assert herm >= -1e-8 * max(np.abs(h).max() for h in H)


def test_cartesian_panda_with_soft_springs_on_x_y_is_infeasible_over_the_pose_box(tmp_path):
    """The README's other measurement: 20 N/m on x and y instead of free drive, the same +-0.1 rad box."""
    from admittance.exceptions import InfeasibleError
    from admittance.frontend import envelope_design

    _panda("panda_envelope.toml")
    text = (EXAMPLES / "panda_envelope.toml").read_text()
    text = text.replace("stiffness = [0.0, 0.0, 200.0]", "stiffness = [20.0, 20.0, 200.0]")
    text = text.replace("mass = [0.0, 2.0]", "mass = [0.0, 0.0]").replace("stiffness = [0.0, 3e3]", "stiffness = [0.0, 0.0]")
    path = tmp_path / "soft.toml"
    path.write_text(text)
    cfg = load_config(path)
    assert not cfg.problem.desired.Ad.size or np.linalg.eigvals(cfg.problem.desired.Ad).real.max() < 0  # no free axis
    with pytest.raises(InfeasibleError, match="15 program plants"):
        envelope_design(cfg, design(cfg.problem, gamma="optimal", gamma_margin=cfg.gamma_margin))
