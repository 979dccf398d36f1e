"""The robot examples from the command line (issue 13): design, simulate on the nonlinear robot, errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from _problems import EXAMPLES
from admittance.cli import main

needs_pin = pytest.mark.skipif(
    __import__("importlib").util.find_spec("pinocchio") is None,
    reason="the robots extra (pip install 'admittance[robots]') is not installed")


def run(args, capsys):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


@needs_pin
@pytest.mark.slow
def test_planar_arm_designs_from_the_cli(tmp_path, capsys):
    saved = tmp_path / "design.json"
    code, out, err = run(["design", EXAMPLES / "planar_arm.toml", "--save", saved], capsys)
    assert code == 0, err
    # The human table summarises matrices beyond 4 x 6 (the observer gain L is 6 x 3) ...
    assert "robot:" in out and "Cartesian admittance at tool on x, z" in out
    assert "6 x 3 matrix: norm" in out
    # ... and the JSON keeps them whole.
    report = json.loads(saved.read_text())
    assert np.array(report["nominal"]["L"]).shape == (6, 3)
    assert report["admittance"]["passive"] is True
    robot = report["robot"]
    assert robot["joints"] == ["shoulder", "elbow", "wrist"] and robot["axes"] == ["x", "z"]
    # g(q0) reported: the torque that holds the pose (independently: a 3-link rod model, x-z plane).
    q = np.array(robot["pose"])
    phi = np.cumsum(q)
    L, m, c = np.array([0.40, 0.35, 0.25]), np.array([3.0, 2.0, 1.0]), np.array([0.2, 0.175, 0.125])
    # Potential V = g0 * sum m_i z_com_i, z = -sum L sin(phi); g = dV/dq by the chain rule.
    g0 = 9.81
    dz_dphi = [-(np.concatenate([L[:i] * np.cos(phi[:i]), [c[i] * np.cos(phi[i])]])) for i in range(3)]
    g = np.zeros(3)
    for i in range(3):
        for j, d in enumerate(dz_dphi[i]):  # d z_com_i / d phi_j, and d phi_j / d q_l = 1 for l <= j
            g[: j + 1] += g0 * m[i] * d
    assert np.allclose(robot["gravity_torque"], g, rtol=1e-9)


@needs_pin
@pytest.mark.slow
def test_planar_arm_simulates_on_the_nonlinear_robot_from_the_cli(tmp_path, capsys):
    out_dir = tmp_path / "out"
    code, out, err = run(["simulate", EXAMPLES / "planar_arm.toml", "--json", "--out", out_dir], capsys)
    assert code == 0, err
    report = json.loads(out)
    assert report["axes"] == ["x", "z"] and report["onset"] == 4.0
    m = report["controllers"]["complementary"]
    # The tool follows the desired model: RMS error 12 % of the desired motion before the payload
    # (measured; 3 % with 10 times smaller pushes: the rest is the arm leaving its linearization
    # point by 5 cm), and the torques stay inside the URDF's effort limits.
    assert 0 < m["relative_position_error"] < 0.2
    assert m["peak_torque_ratio"] < 1.0
    assert len(m["peak_torque"]) == 3 and m["effort_limit"] == [80.0, 40.0, 15.0]
    assert 0 < m["max_frame_excursion"] < 0.2
    # The payload (1 kg, unmeasured) displaces the tool: the error grows after the onset, and Q
    # (complementary) rejects it better than the nominal controller.
    assert m["rms_position_after"] > m["rms_position_before"]
    assert m["rms_position_after"] < report["controllers"]["nominal"]["rms_position_after"]
    names = {Path(f).name for f in report["files"]}
    assert {"robot_motion.png", "robot_motion.svg", "robot_complementary.csv"} <= names
    data = np.loadtxt(out_dir / "robot_complementary.csv", delimiter=",", skiprows=1)
    assert data.shape == (6000, 1 + 5 * 2 + 2 * 3)


def test_missing_pinocchio_names_the_extra(tmp_path):
    # Without pinocchio a URDF configuration is refused with one error line that names the extra.
    code = (
        "import sys; sys.modules['pinocchio'] = None\n"
        "from admittance.cli import main\n"
        f"sys.exit(main(['design', {str(EXAMPLES / 'planar_arm.toml')!r}]))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:")
    assert 'pip install "admittance[robots]"' in lines[0]


@needs_pin
@pytest.mark.parametrize("body, message", [
    ('robot = "planar_arm"\npose = [0.1, 0.2]', "pose must list 3 joint positions"),
    ('robot = "planar_arm"\npose = [0.1, 0.2, 0.3]\nframe = "tol"', "no frame 'tol'"),
    ('robot = "planar_arm"\npose = [0.1, 0.2, 0.3]\nframe = "tool"\naxes = ["x", "y"]', "singular at the pose"),
    ('urdf = "missing.urdf"\npose = [0.1]', "URDF file not found"),
    ('pose = [0.1]', "exactly one of urdf = PATH and robot = NAME"),
    ('robot = "planar_arm"\npose = [0.1, 0.2, 0.3]\njoint_damping = -1.0', "joint_damping must be >= 0"),
    ('robot = "planar_arm"\npose = [0.1, 0.2, 0.3]\nfram = "tool"', "did you mean 'frame'"),
])
def test_urdf_config_errors_are_one_line(tmp_path, capsys, body, message):
    cfg = tmp_path / "robot.toml"
    cfg.write_text(f'[plant]\nmodel = "urdf"\n{body}\n[desired]\ninertia = 1.0\ndamping = 10.0\nstiffness = 50.0\n')
    code, out, err = run(["design", cfg], capsys)
    assert code == 2
    assert err.startswith("error:") and message in err and len(err.strip().splitlines()) == 1


def test_pinocchio_is_imported_only_when_a_robot_is_used():
    code = ("import sys, admittance, admittance.cli, admittance.config, admittance.robots, admittance.taskspace; "
            "print('pinocchio' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
