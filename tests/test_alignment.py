"""Static stiffness alignment of ``Q`` (issue #23): :mod:`admittance.envelope.alignment`.

The aligned loop is rebuilt here with python-control (its own interconnection and DC gain): its static stiffness
is ``c K_d``, the nominal maps are those of Theorem 1's ``Q`` (Theorem 2 (i)), ``||T_z1w1||`` is what the design
reports, and a cell of a coupled robot that costs x7 with Theorem 1's ``Q`` is certified at x1.0000.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from admittance.analysis import hinf_norm
from admittance.config import load_config
from admittance.envelope import Deployment, EnvironmentBox, design_for_envelope
from admittance.envelope.alignment import align_static_stiffness, static_lft
from admittance.examples import paper
from admittance.exceptions import InvalidInputError
from admittance.feedforward.vertices import closed_admittance, transposed_output_index
from admittance.sweep.plant import PlantFamily
from admittance.sweep.schedule import cell_plants, cell_ranges
from admittance.synthesis import design

OWN = {"stiffness_scale": 5.0 / 6.0}


@pytest.fixture(scope="module")
def arm7():
    fam = PlantFamily(load_config("examples/arm7.toml").problem)
    p = fam.problem(OWN)
    return fam, p, design(p)


def _loop_stiffness(p, K):
    """The static stiffness of plant + controller feedback, by python-control: inverse of the DC gain torque -> y."""
    P = p.plant
    plant = control.ss(P.A, P.B3, P.C3, np.zeros((P.p, P.m)))
    A, B, C, D = (np.asarray(X) for X in K)
    fb = control.ss(A, B[:, :P.p], C, D[:, :P.p])  # y -> u
    loop = control.feedback(plant, fb, sign=+1)     # u = K y + torque
    return np.linalg.inv(np.atleast_2d(np.asarray(control.dcgain(loop), dtype=float)))


def test_the_aligned_loop_has_the_desired_stiffness_shape_and_theorem2_i(arm7):
    fam, p, d = arm7
    al = align_static_stiffness(p, d)
    S = _loop_stiffness(p, al.design.controller)
    D = p.desired
    Kd = np.linalg.inv(-D.Cd @ np.linalg.solve(D.Ad, np.linalg.solve(D.Ad, D.Bd)))
    assert np.abs(S - al.scale * Kd).max() < 1e-7 * np.abs(al.scale * Kd).max()
    S0 = _loop_stiffness(p, d.controller)  # Theorem 1's Q: not a multiple of K_d, not even symmetric
    assert np.abs(S0 - S0.T).max() > 1.0
    # Theorem 2 (i): on the nominal plant the maps of w2 do not see the new Q.
    T_al, T_0 = (closed_admittance(p, p, K) for K in (al.design.controller, d.controller))
    diff = control.ss(*T_al) - control.ss(*T_0)
    assert float(hinf_norm(diff)[0]) < 1e-8 * float(hinf_norm(T_0)[0])
    assert al.design.theorem2.ok and al.design.theorem2["(ii) T_z1w1 = aligned feedback"].ok
    assert al.design.feedforward is d.feedforward
    assert al.design.robust.central is d.robust.central and "not Theorem 1's" in al.design.robust.note
    # The correction rolls off: the controller stays strictly proper (no encoder noise straight to the torque).
    assert np.abs(np.asarray(al.design.controller.D)[:, :p.plant.p]).max() == 0.0
    # ||T_z1w1|| as reported, rebuilt: the loop w1 -> z1 of the plant under the aligned feedback.
    P = p.plant
    A, B, C, Dk = (np.asarray(X) for X in al.design.controller)
    plant = control.ss(P.A, np.hstack([P.B1, P.B3]), np.vstack([P.C1, P.C3]),
                       np.block([[np.zeros((P.q3, P.q1)), P.D13], [P.D31, np.zeros((P.p, P.m))]]))
    fb = control.ss(A, B[:, :P.p], C, Dk[:, :P.p])
    w1 = plant.lft(fb, nu=P.m, ny=P.p)  # u = K y: the lower linear-fractional map
    h = float(hinf_norm(w1)[0])
    assert abs(h - al.hinf_z1w1) < 1e-6 * h
    assert al.hinf_z1w1 > al.gamma > al.hinf_z1w1_theorem1  # the robustness the alignment costs (18.0 vs 12.97)
    assert not al.robust and al.as_dict()["meets_gamma"] is False


def test_the_static_map_is_the_linear_fractional_one(arm7):
    # J11 + J12 D (I - J22 D)^-1 J21 is the controller's static gain with Q + D, for any D.
    from admittance._lti import SS
    from admittance.controller import assemble_controller

    _, p, d = arm7
    J11, J12, J21, J22 = static_lft(p, d)
    Dq = 0.01 * np.random.default_rng(1).standard_normal((p.plant.m, p.plant.p))
    Aq, Bq, Cq, D0 = d.robust.Q
    K = assemble_controller(p, d.nominal.F, d.nominal.L, d.feedforward.Fd, d.feedforward.Fw2, SS(Aq, Bq, Cq, D0 + Dq))
    static = (K.D - K.C @ np.linalg.solve(K.A, K.B))[:, :p.plant.p]
    lft = J11 + J12 @ Dq @ np.linalg.solve(np.eye(p.plant.p) - J22 @ Dq, J21)
    assert np.abs(static - lft).max() < 1e-9 * np.abs(static).max()


def test_on_one_joint_any_scale_is_reached_and_the_own_one_leaves_q_as_it_is():
    p = paper()
    d = design(p)
    Dm = p.desired
    kd = float(np.linalg.inv(-Dm.Cd @ np.linalg.solve(Dm.Ad, np.linalg.solve(Dm.Ad, Dm.Bd)))[0, 0])
    S = float(_loop_stiffness(p, d.controller)[0, 0])
    sizes = []
    for c in (2.0 * S / kd, 0.5 * S / kd):  # the loop rebuilt by python-control has the stiffness asked for
        al = align_static_stiffness(p, d, scale=c)
        assert abs(float(_loop_stiffness(p, al.design.controller)[0, 0]) - c * kd) < 1e-8 * c * kd
        sizes.append(float(np.abs(al.correction).max()))
    al = align_static_stiffness(p, d, scale=S / kd)
    assert np.abs(al.correction).max() < 1e-9 * min(sizes)
    assert abs(al.hinf_z1w1 - d.robust.hinf_z1w1) < 1e-9 * d.robust.hinf_z1w1


def test_a_coupled_cell_shares_the_aligned_feedback(arm7):
    # The stiffness cell that costs x7.2 with Theorem 1's Q (test_schedule_envelope) is certified at the nominal price.
    fam, p, d = arm7
    plants = cell_plants(fam, OWN, cell_ranges(OWN, [("stiffness_scale", 0.5), ("stiffness_scale", 7.0 / 6.0)]))
    z = ((0.0, 0.0),) * p.plant.q2
    ed = design_for_envelope(p, EnvironmentBox(z, z, z), Deployment(1000.0), plants, nominal=d, align_stiffness=True)
    assert ed.certified and ed.price < 1.001 and ed.alignment is not None
    for _, pl in plants.items():
        assert transposed_output_index(closed_admittance(p, pl, ed.design.controller))[0]
    def g1_skew(K):  # the rendered static compliance's skew part on the cell's plants, nominal feed-forward
        worst = 0.0
        for _, pl in plants.items():
            A, B, C, _ = closed_admittance(p, pl, K)
            G1 = -C @ np.linalg.solve(A, np.linalg.solve(A, B))
            worst = max(worst, float(np.abs(G1 - G1.T).max() / np.abs(G1).max()))
        return worst

    aligned_skew, skew = g1_skew(ed.nominal.controller), g1_skew(d.controller)
    assert aligned_skew < 1e-4 * skew, (aligned_skew, skew)
    print(f"G1 skew on the cell, relative: {aligned_skew:.2g} aligned, {skew:.2g} with Theorem 1's Q")
    out = ed.to_dict()["stiffness_alignment"]
    assert out["hinf_z1w1"] == ed.alignment.hinf_z1w1 and "Q aligned" in ed.describe()


def test_alignment_refuses_what_it_cannot_align(arm7):
    _, p, d = arm7
    with pytest.raises(InvalidInputError, match="scale must be a positive number"):
        align_static_stiffness(p, d, scale=-1.0)
    cart = load_config("examples/planar_arm.toml").problem  # a Cartesian port: 2 forces at the tool of 3 joints
    with pytest.raises(InvalidInputError, match="joint-space port"):
        align_static_stiffness(cart, design(cart))
    free = load_config("examples/two_link_free_elbow.toml").problem  # no desired stiffness on the elbow
    with pytest.raises(InvalidInputError, match="free axis"):
        align_static_stiffness(free, design(free))


def test_a_config_that_cannot_be_aligned_is_refused_when_read(tmp_path, capsys):
    from admittance.cli import main

    text = open("examples/planar_arm.toml").read() + "\n[uncertainty]\nalign_stiffness = true\n"
    cfg = tmp_path / "cart.toml"
    cfg.write_text(text)
    assert main(["design", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "uncertainty.align_stiffness" in err and "joint-space port" in err
    assert "Traceback" not in err


@pytest.mark.slow
def test_a_panda_pose_schedule_with_aligned_feedback_passes_every_neighbour_check(tmp_path):
    # The README's Panda schedule in small: a 2 x 2 grid of poses 0.089 rad apart (q2, q4 of the README's 10 x 10),
    # each case designed for its cell with the aligned Q: every design passive at every neighbour (here sampled at
    # 1 kHz too; 337 of the README's 360). With Theorem 1's Q one such cell is refused after 5 minutes (the program
    # does not settle).
    pytest.importorskip("pinocchio", reason="the robots extra (pip install 'admittance[robots]') is not installed")
    import csv

    from admittance.exceptions import MissingExtraError
    from admittance.sweep import grid_cases, run_sweep

    cfg = tmp_path / "panda.toml"
    cfg.write_text(open("examples/panda_urdf_joints.toml").read() + "\n[uncertainty]\nalign_stiffness = true\n")
    h = 0.8 / 9
    q2, q4 = -1.2 + 4 * h, -2.6 + 4 * h
    try:
        res = run_sweep(str(cfg), grid_cases({"q2": [q2, q2 + h], "q4": [q4, q4 + h]}), mode="design",
                        out=tmp_path / "s", workers=1, figures=False, progress=False, envelope=True)
    except MissingExtraError as exc:
        pytest.skip(str(exc))
    with open(tmp_path / "s" / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 and all(not r["error"] for r in rows), [r["error"] for r in rows]
    prices = [float(r["envelope_price"]) for r in rows]
    print("prices", prices)
    assert max(prices) < 10 and sorted(prices)[2] < 1.01  # the README's schedule: x1.002 to x1.16 but one x9.1
    assert all(r["envelope_members"].split("/")[0] == r["envelope_members"].split("/")[1] for r in rows)
    assert all(r["robust"] == "false" for r in rows)  # the robustness the alignment costs, said in the table
    assert all(float(r["envelope_align_scale"]) > 0 for r in rows)
    reg = res.summary["regions"]
    assert reg["neighbour_checks_passive"] == reg["neighbour_checks"] == 8
    with open(tmp_path / "s" / "crosscheck.csv", newline="") as fh:
        checks = list(csv.DictReader(fh))
    assert len(checks) == 8 and all(c["passive"] == "true" and c["sampled_passive"] == "true" for c in checks)
