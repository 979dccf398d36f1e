"""Simulate what the robot runs (issue 24 item 3): the deployed controller in ``simulate``, the payload as a mass.

``admittance simulate`` and ``admittance export`` share one controller
(:func:`admittance.export.simulated.simulation_controllers` calls :func:`admittance.export.deploy`):
the simulation's JSON names it by the hash the export writes. On a URDF robot the payload is a
point mass on the link (weight and inertia), not a force alone.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from admittance.cli import main
from admittance.config import load_config
from admittance.synthesis import design

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
needs_pin = pytest.mark.skipif(
    __import__("importlib").util.find_spec("pinocchio") is None,
    reason="the robots extra (pip install 'admittance[robots]') is not installed")


def run(args, capsys):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.slow
def test_simulate_runs_the_controller_export_writes(tmp_path, capsys):
    """two_link at 1 kHz: the continuous design is not passive sampled (margin < 0), export re-chooses the
    feed-forward; simulate runs that controller (same SHA-256) and says so."""
    cfg = EXAMPLES / "two_link.toml"
    code, out, err = run(["simulate", cfg, "--duration", "12", "--json"], capsys)
    assert code == 0, err
    sd = json.loads(out)["sampled_data"]
    ran = sd["controller"]
    assert ran["deployed"] is True and ran["rate"] == 1000.0 and ran["feedforward_rechosen_for_rate"] is True
    # The gains that ran are the re-chosen ones, ||T_z1w2|| 4.77799 -> 4.7782 (measured), not the continuous ones.
    assert ran["hinf_z1w2"] > ran["hinf_z1w2_continuous_design"] * (1 + 1e-6)
    assert sd["passive"] is True  # the sampled loop that ran is passive (the continuous design's is not)
    assert "warning" not in err
    code, _, err = run(["export", cfg, "--rate", "1000", "--out", tmp_path / "j", "--format", "json"], capsys)
    assert code == 0, err
    exported = json.loads((tmp_path / "j" / "admittance_controller.json").read_text())
    assert ran["controller_sha256"] == exported["controller_sha256"]
    assert ran["problem_sha256"] == exported["problem_sha256"]


@pytest.mark.slow
def test_simulation_controllers_are_the_deployed_matrices():
    from admittance.export import deploy
    from admittance.export.simulated import ran_text, simulation_controllers

    cfg = load_config(EXAMPLES / "two_link.toml")  # re-chosen for 1 kHz: the continuous design's controller differs
    d = design(cfg.problem)
    ran = simulation_controllers(d, 1000.0, baselines=True)
    dep = deploy(d, 1000.0, measure_float=False)
    K = ran.controllers["complementary"].system
    for a, b in zip(K, (dep.A, dep.B, dep.C, dep.D)):
        assert np.array_equal(a, b)
    assert not np.allclose(K.C, d.sampled_controller(1000.0).system.C)
    assert set(ran.controllers) == {"complementary", "nominal", "pd_position", "force_feedforward"}
    assert ran.info["controller_sha256"] == dep.controller_sha256
    assert "the exported one at 1000 Hz" in ran_text(ran.info)


@pytest.mark.slow
def test_a_rate_export_refuses_runs_the_continuous_design_and_says_so(capsys):
    """At 5 Hz the paper's sampled loop is unstable whatever the feed-forward: export refuses, simulate runs
    the continuous design's sampled controller and its JSON says that it is not the exported one."""
    code, out, err = run(["simulate", "--rate", "5", "--duration", "12", "--json"], capsys)
    assert code == 0, err
    ran = json.loads(out)["sampled_data"]["controller"]
    assert ran["deployed"] is False and ran["controller_sha256"] is None
    assert "no feed-forward" in ran["note"]


@needs_pin
@pytest.mark.slow
def test_payload_is_a_point_mass_on_the_link():
    """Planar arm, 1 kg at the tool from the onset. A mass and a weight hold the same static pose (same weight):
    the robot settles at the same place; the mass's inertia changes the transient (after-payload velocity error
    -3.3 %, wrist peak torque +6.5 %, measured) and nothing before the onset."""
    from admittance.export.simulated import simulation_controllers
    from admittance.robots.simulate import simulate_robot

    cfg = load_config(EXAMPLES / "planar_arm.toml")
    d = design(cfg.problem, gamma=cfg.problem.gamma, gamma_margin=cfg.gamma_margin)
    K = {"complementary": simulation_controllers(d, cfg.scenario.rate).controllers["complementary"]}
    sc = replace(cfg.scenario, hold=6.0)
    mass = simulate_robot(cfg.problem, K, sc)
    weight = simulate_robot(cfg.problem, K, replace(sc, payload_inertia=False))
    m, w = mass.metrics["complementary"], weight.metrics["complementary"]
    assert m["rms_position_before"] == w["rms_position_before"]
    assert m["rms_velocity_before"] == w["rms_velocity_before"]
    change = m["rms_velocity_after"] / w["rms_velocity_after"] - 1
    assert 0.01 < abs(change) < 0.1, change
    assert abs(m["peak_torque"][2] / w["peak_torque"][2] - 1) > 0.02
    # Settled: the same equilibrium (the same weight), to 1e-4 of the displacement the payload caused.
    pm, pw = mass.motion["complementary"][-1], weight.motion["complementary"][-1]
    assert np.abs(pm - pw).max() <= 1e-4 * np.abs(pw).max(), (pm, pw)
    # And the mass is really there: without a payload the two models are one.
    none = simulate_robot(cfg.problem, K, replace(sc, payload=0.0))
    assert np.abs(none.motion["complementary"][-1]).max() < 0.1 * np.abs(pw).max()


def test_the_simulations_take_the_deployed_controller_itself():
    """``simulate(problem, {"complementary": deployed})``: the exported matrices run, as ``deployed.sampled()``."""
    from admittance.export import deploy
    from admittance.linear_simulation import simulate_linear
    from admittance.simulation import Scenario, simulate

    cfg = load_config(EXAMPLES / "paper.toml")
    dep = deploy(design(cfg.problem), 1000.0, measure_float=False)
    sc = Scenario(duration=11.0)
    a = simulate(cfg.problem, {"c": dep}, sc).u["c"]
    b = simulate(cfg.problem, {"c": dep.sampled()}, sc).u["c"]
    assert np.array_equal(a, b)
    la = simulate_linear(cfg.problem, {"c": dep}, sc).u["c"]
    assert np.array_equal(la, simulate_linear(cfg.problem, {"c": dep.sampled()}, sc).u["c"])
