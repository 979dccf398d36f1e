"""Design-mode sweeps (a design per case, its certificate, the cross-checks at its grid neighbours) and sweeps
of URDF models over their joint pose (the plant relinearized at each case, a design per pose)."""


import csv
import json

import numpy as np
import pytest

from _problems import EXAMPLES
from admittance.cli import main
from admittance.examples import paper
from admittance.exceptions import MissingExtraError
from admittance.sweep import (
    CaseError,
    FixedDesign,
    PlantFamily,
    evaluate_case,
    grid_cases,
    run_sweep,
)
from admittance.sweep.table import read_rows

# ---------------------------------------------------------------------------
# Design mode: a gain schedule and its neighbour cross-checks
# ---------------------------------------------------------------------------

@pytest.mark.slow
def test_failed_case_is_a_row_and_the_sweep_goes_on(tmp_path):
    # gamma = 11 is feasible for the nominal joint (gamma_opt 10.88) but not with half its friction.
    cs = grid_cases({"payload": [0.0], "damping_scale": [0.5, 1.0]})
    res = run_sweep(None, cs, mode="design", out=tmp_path / "o", workers=1, figures=False)
    bad, good = res.rows
    assert bad["error"].startswith("InfeasibleError: gamma = 11 is below the optimum") and bad["passive"] is None
    assert not good["error"] and good["passive"] is True and good["gamma_opt"] < 11
    assert res.summary["failed"] == 1 and res.summary["errors"][0]["case_id"] == "c00000"
    assert res.summary["regions"]["designs_checked"] == 1  # the failed case has no design to cross-check


@pytest.mark.slow
def test_design_mode_schedules_and_cross_checks_neighbours(tmp_path):
    from dataclasses import replace

    cs = grid_cases({"payload": [0.0, 3.0], "damping_scale": [0.5, 1.0]})
    res = run_sweep(replace(paper(), gamma="optimal"), cs, mode="design", out=tmp_path / "d", workers=2,
                    figures=False)
    assert len(res.rows) == 4 and not any(r["error"] for r in res.rows)
    for r in res.rows:
        assert r["passive"] is True and r["theorem2_i"] <= r["theorem2_rtol"] and r["hinf_z1w1"] < r["gamma"]
    sched = json.loads((tmp_path / "d" / "schedule.json").read_text())["cases"]
    assert set(sched) == {c.case_id for c in cs.cases}
    with open(tmp_path / "d" / "regions.csv") as fh:
        regions = {r["case_id"]: r for r in csv.DictReader(fh)}
    assert all(r["neighbours"] == "2.0" for r in regions.values())
    cross = read_rows(tmp_path / "d" / "crosscheck.csv")
    assert len(cross) == 8
    # a cross-check is the evaluate figure of that design on the neighbour's plant
    from admittance.sweep.schedule import _fixed

    fam = PlantFamily(replace(paper(), gamma="optimal"))
    r = next(r for r in cross if r["design_case"] == "c00003" and r["at_case"] == "c00001")
    fixed = _fixed(sched["c00003"]["gains"], fam.problem(sched["c00003"]["params"]))
    ev = evaluate_case(fixed, fam, sched["c00001"]["params"], rate=1000.0)
    assert (r["passive"], r["passivity_margin"], r["sampled_margin"]) == (ev["passive"], ev["passivity_margin"],
                                                                          ev["sampled_margin"])
    g = res.summary["regions"]
    assert g["designs_checked"] == 4 and g["neighbour_checks"] == 8


@pytest.mark.slow
def test_seven_joint_arm_design_sweep_explains_every_failure(tmp_path):
    # gamma = 12.9 lies between gamma_opt of the arm (12.84) and of the arm with inverted stiffness (13.0).
    from dataclasses import replace

    from admittance.config import load_config

    cfg = load_config(EXAMPLES / "arm7.toml")
    cfg = replace(cfg, problem=replace(cfg.problem, gamma=12.9))
    cs = grid_cases({"stiffness_scale": [1.0, -1.0]})
    res = run_sweep(cfg, cs, mode="design", out=tmp_path / "a", workers=2, figures=False)
    ok, bad = res.rows
    assert not ok["error"] and ok["passive"] is True and ok["gamma_opt"] < 12.9
    assert bad["error"].startswith("InfeasibleError: gamma = 12.9 is below the optimum")
    assert res.summary["regions"]["designs_checked"] == 1



# ---------------------------------------------------------------------------
# URDF models: the joint pose as case parameters q1 ... qN
# ---------------------------------------------------------------------------

PLANAR = EXAMPLES / "planar_arm.toml"


@pytest.fixture(scope="module")
def planar():
    pytest.importorskip("pinocchio")
    from admittance.config import load_config
    from admittance.synthesis import design

    cfg = load_config(PLANAR)
    d = design(cfg.problem, gamma=cfg.problem.gamma, gamma_margin=cfg.gamma_margin)
    return cfg, d


def _planar_at(tmp_path, pose):
    """The planar arm's configuration with another ``plant.pose``, loaded independently of the sweep."""
    from admittance.config import load_config

    text = PLANAR.read_text().replace("pose = [0.3, 0.8, -0.5]", f"pose = {list(pose)}")
    assert f"pose = {list(pose)}" in text
    f = tmp_path / f"planar_{len(list(tmp_path.iterdir()))}.toml"
    f.write_text(text)
    return load_config(f).problem


def test_urdf_family_relinearizes_at_the_case_pose(planar, tmp_path):
    cfg, _ = planar
    fam = PlantFamily(cfg.problem)
    assert fam.problem({}) is cfg.problem and fam.problem({"q2": 0.8}) is cfg.problem  # the config's pose
    p = fam.problem({"q2": 1.2})
    assert list(p.metadata["robot"].linearization.pose) == [0.3, 1.2, -0.5]
    ref = _planar_at(tmp_path, [0.3, 1.2, -0.5])
    for name, mat in ref.plant.matrices().items():
        assert np.array_equal(mat, getattr(p.plant, name)), name
    assert not np.array_equal(p.plant.A, cfg.problem.plant.A)
    with pytest.raises(CaseError, match="3 unlocked joints"):
        fam.problem({"q4": 0.0})
    with pytest.raises(CaseError, match="'stiffness_scale' does not apply to a URDF model"):
        fam.problem({"stiffness_scale": 0.5})
    with pytest.raises(CaseError, match="needs a URDF model"):
        PlantFamily(paper()).problem({"q1": 0.1})


@pytest.mark.parametrize("args, match", [
    (["--grid", "q4=0,1"], "pose parameter 'q4': the URDF model has 3 unlocked joints"),
    (["--grid", "q0=0,1"], "unknown case parameter 'q0'"),
    (["--grid", "stiffness_scale=0.5,1"], "parameter 'stiffness_scale' does not apply to a URDF model"),
    (["--grid", "damping=1,2"], "parameter 'damping' replaces a one-joint value"),
    (["--grid", "payload=-10,0"], "payload of -10 kg at tool leaves the body of joint wrist (1 kg) without mass"),
    # issue 21: a pose outside the joint's URDF limits, and options a URDF model has no use for
    (["--grid", "q2=0.5,10"], "case c00001 (q2 = 10): q2 = 10 is outside the URDF limits of joint elbow, [-2.6, 2.6]"),
    (["--grid", "q1=1e300"], "q1 = 1e+300 is outside the URDF limits of joint shoulder"),
    (["--grid", "payload=0,1", "--lever", "0.5"], "a URDF model takes the geometry from the URDF"),
    (["--grid", "payload=0,1", "--pose", "0.5"], "a URDF model takes the geometry from the URDF"),
    (["--grid", "payload=0,1", "--simulate"], "is simulated on the nonlinear robot by `admittance simulate CONFIG`"),
])
def test_bad_pose_parameters_are_one_error_line(tmp_path, capsys, args, match):
    pytest.importorskip("pinocchio")
    out = tmp_path / "o"
    code = main(["sweep", str(PLANAR), *args, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: ") and err.count("\n") == 1 and match in err, err
    assert not out.exists()


def _tool_terms(model, q, frame, mass):
    """Independent reference: a point mass at a frame origin adds ``m Jv' Jv`` to M(q) and ``-m Jv(q)' g0`` to g(q)."""
    import pinocchio as pin

    data = model.createData()
    fid = model.getFrameId(frame)

    def jv(x):
        return np.array(pin.computeFrameJacobian(model, data, x, fid, pin.LOCAL_WORLD_ALIGNED))[:3]

    def g(x):
        return -mass * jv(x).T @ np.array(model.gravity.linear)

    h = 1e-6  # central differences of g: truncation ~h², rounding ~1e-16/h
    K = np.column_stack([(g(q + h * e) - g(q - h * e)) / (2 * h) for e in np.eye(q.size)])
    return mass * jv(q).T @ jv(q), g(q), K


@pytest.mark.parametrize("config, frame", [("planar_arm.toml", "tool"), ("panda_cartesian.toml", "panda_hand")])
def test_urdf_payload_changes_inertia_and_gravity_like_a_point_mass_at_the_tool(config, frame):
    pytest.importorskip("pinocchio")
    from admittance.config import load_config

    try:
        cfg = load_config(EXAMPLES / config)
    except MissingExtraError as exc:  # panda.urdf comes from example-robot-data
        pytest.skip(str(exc))
    fam = PlantFamily(cfg.problem)
    assert fam.payload_frame == frame
    assert fam.problem({"payload": 0.0}) is cfg.problem  # zero payload: the nominal plant itself
    lin0 = cfg.problem.metadata["robot"].linearization
    for mass in (1.5, -0.2):
        p = fam.problem({"payload": mass})
        lin = p.metadata["robot"].linearization
        dM, g, dK = _tool_terms(fam.robot.model, lin0.pose, frame, mass)
        scale = np.abs(lin0.inertia).max()
        np.testing.assert_allclose(lin.inertia, lin0.inertia + dM, rtol=0, atol=1e-12 * scale)  # CRBA: exact to rounding
        np.testing.assert_allclose(lin.gravity_torque, lin0.gravity_torque + g, rtol=0,
                                   atol=1e-12 * np.abs(lin0.gravity_torque).max())
        np.testing.assert_allclose(lin.stiffness, lin0.stiffness + dK, rtol=0,
                                   atol=1e-7 * np.abs(lin0.stiffness).max())  # the reference is a finite difference
        assert np.array_equal(lin.jacobian, lin0.jacobian)  # the kinematics do not change
        # the plant the design sees moves with it: the interaction port's inertia grows with the payload
        assert not np.array_equal(p.plant.A, cfg.problem.plant.A)
    assert np.array_equal(cfg.problem.metadata["robot"].robot.model.inertias[len(lin0.pose)].mass,
                          fam.robot.model.inertias[len(lin0.pose)].mass)  # the nominal model is not touched


def test_urdf_damping_inertia_and_noise_scales(planar):
    cfg, _ = planar
    fam = PlantFamily(cfg.problem)
    lin0 = cfg.problem.metadata["robot"].linearization
    assert fam.problem({"damping_scale": 1.0, "inertia_scale": 1.0}) is cfg.problem
    lin = fam.problem({"damping_scale": 0.5}).metadata["robot"].linearization
    assert np.array_equal(lin.damping, 0.5 * lin0.damping) and np.array_equal(lin.inertia, lin0.inertia)
    # every link's mass and inertia times 1.2 (the planar arm has no armature): M and the gravity terms scale
    lin = fam.problem({"inertia_scale": 1.2}).metadata["robot"].linearization
    np.testing.assert_allclose(lin.inertia, 1.2 * lin0.inertia, rtol=1e-13)
    np.testing.assert_allclose(lin.stiffness, 1.2 * lin0.stiffness, rtol=1e-13)
    np.testing.assert_allclose(lin.gravity_torque, 1.2 * lin0.gravity_torque, rtol=1e-13)
    p = fam.problem({"noise": 0.01})
    assert np.array_equal(p.plant.D31, 10 * cfg.problem.plant.D31) and np.array_equal(p.plant.A, cfg.problem.plant.A)


def test_urdf_payload_sweep_evaluates_the_fixed_design(planar, tmp_path):
    cfg, d = planar
    cs = grid_cases({"payload": [0.0, 2.0], "damping_scale": [0.5, 1.0]})
    res = run_sweep(cfg, cs, design=d, out=tmp_path / "p", workers=1, figures=False)
    assert not any(r["error"] for r in res.rows), [r["error"] for r in res.rows]
    nominal = next(r for r in res.rows if r["payload"] == 0.0 and r["damping_scale"] == 1.0)
    assert nominal["passive"] and nominal["robust"]  # the design's own plant
    heavy = next(r for r in res.rows if r["payload"] == 2.0 and r["damping_scale"] == 0.5)
    assert heavy["hinf_z1w1"] != nominal["hinf_z1w1"]


def test_pose_parameter_on_a_non_urdf_config_is_one_error_line(tmp_path, capsys):
    out = tmp_path / "o"
    code = main(["sweep", "--grid", "q1=0,1", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: ") and err.count("\n") == 1 and "needs a URDF model" in err, err
    assert not out.exists()


@pytest.mark.slow
def test_pose_sweep_puts_the_fixed_design_on_each_linearization(planar, tmp_path):
    cfg, d = planar
    cs = grid_cases({"q2": [0.4, 0.8, 1.2]})
    res = run_sweep(cfg, cs, out=tmp_path / "e", workers=1, figures=False)
    rows = {r["q2"]: r for r in res.rows}
    assert len(rows) == 3 and not any(r["error"] for r in res.rows)
    # the nominal pose is the design's own certificate
    nom = rows[0.8]
    assert nom["stable"] and nom["passive"] and nom["robust"]
    assert nom["hinf_z1w1"] == pytest.approx(d.robust.hinf_z1w1, rel=1e-8)
    assert nom["hinf_z1w2"] == pytest.approx(d.feedforward.hinf_z1w2, rel=1e-8)
    # another pose: the figures of the fixed design on the plant of a configuration written at that pose
    fixed = FixedDesign.from_design(d)
    for q2 in (0.4, 1.2):
        ref = evaluate_case(fixed, PlantFamily(_planar_at(tmp_path, [0.3, q2, -0.5])), {}, rate=1000.0)
        for key in ("stable", "passive", "passivity_margin", "hinf_z1w1", "sampled_margin"):
            assert rows[q2][key] == pytest.approx(ref[key], rel=1e-9, abs=1e-12), (q2, key)
    assert rows[1.2]["passive"] is False  # the design is not passive at a far pose: the sweep sees it
    # the summary's range starts at the config's pose (q2 = 0.8), not at the median of the values
    res2 = run_sweep(cfg, grid_cases({"q2": [0.8, 1.0, 1.2]}), out=tmp_path / "e2", workers=1, figures=False)
    assert res2.summary["ranges"]["passive"]["q2"]["nominal"] == 0.8


@pytest.mark.slow
def test_pose_design_sweep_schedules_a_design_per_pose(planar, tmp_path):
    cfg, d = planar
    cs = grid_cases({"q2": [0.8, 1.2]})
    res = run_sweep(cfg, cs, mode="design", out=tmp_path / "d", workers=1, figures=False)
    rows = {r["q2"]: r for r in res.rows}
    assert len(rows) == 2 and not any(r["error"] for r in res.rows)
    for r in rows.values():  # each pose's own design is certified at its pose
        assert r["passive"] is True and r["theorem2_i"] <= r["theorem2_rtol"] and r["hinf_z1w1"] < r["gamma"]
    assert rows[0.8]["gamma_opt"] == pytest.approx(d.robust.gamma_opt, rel=1e-6)
    assert rows[1.2]["gamma_opt"] != pytest.approx(d.robust.gamma_opt, rel=1e-3)
    sched = json.loads((tmp_path / "d" / "schedule.json").read_text())["cases"]
    assert {v["params"]["q2"] for v in sched.values()} == {0.8, 1.2}
    assert len(read_rows(tmp_path / "d" / "crosscheck.csv")) == 2



def test_panda_urdf_joints_example_is_the_panda_of_panda_joints():
    # two paths to the same arm: the generated joint-space TOML (scripts/panda_joints.py, rounded to 12
    # digits) and the URDF linearized now; the pose sweep of the URDF config starts from the same plant
    pytest.importorskip("pinocchio")
    from admittance.config import load_config

    try:
        urdf = load_config(EXAMPLES / "panda_urdf_joints.toml").problem
    except MissingExtraError as exc:
        pytest.skip(str(exc))
    joints = load_config(EXAMPLES / "panda_joints.toml").problem
    for name, mat in joints.plant.matrices().items():
        np.testing.assert_allclose(getattr(urdf.plant, name), mat, rtol=0, atol=1e-8 * max(1.0, np.abs(mat).max()),
                                   err_msg=name)
    np.testing.assert_allclose(urdf.desired.Ad, joints.desired.Ad, rtol=1e-4)  # the desired values given to 6 digits


def test_cartesian_panda_pose_where_the_riccati_pencil_cannot_be_reordered_still_designs():
    """At q2 = -0.985, q4 = -2.556 SciPy's QZ reordering of the filter Riccati pencils (13), (17) fails; the
    real Schur route of the Hamiltonian solves them, verified like any other solution (residual, stabilizing)."""
    pytest.importorskip("pinocchio")
    from admittance import design
    from admittance.config import load_config

    cfg = load_config(PLANAR.parent / "panda_cartesian.toml")
    p = PlantFamily(cfg.problem).problem({"q2": -0.985, "q4": -2.556})
    d = design(p, gamma="optimal", gamma_margin=cfg.gamma_margin)
    assert d.admittance_passivity.passive and d.robust.gamma > 0
    assert max(d.theorem2_summary()) <= d.theorem2.rtol

