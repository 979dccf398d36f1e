"""The CLI: JSON keys, human output, and one-line errors with exit code 2."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from admittance.cli import main
from admittance.config import default_config_text

ROOT = Path(__file__).resolve().parents[1]


def run(args, capsys):
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.slow
def test_design_json_keys_and_values(capsys):
    code, out, err = run(["design", "--json"], capsys)
    assert code == 0, err
    obj = json.loads(out)
    assert set(obj["plant"]) == {"A", "B1", "B2", "B3", "C1", "D13", "C3", "D31", "Cd"}
    assert set(obj["desired"]) == {"Ad", "Bd", "Cd", "C1d"}
    assert {"F", "L", "h2_z1w1"} <= set(obj["nominal"])
    # Section IV printed gains, 4 decimals.
    np.testing.assert_allclose(obj["nominal"]["F"], [[-990.0500, -43.0514]], atol=5e-5, rtol=0)
    np.testing.assert_allclose(obj["nominal"]["L"], [[-7.6537], [-29.2894]], atol=5e-5, rtol=0)
    assert obj["plant"]["D31"] == [[0.0, 0.01]]
    assert all(v["ok"] for v in obj["checks"]["assumptions"].values())
    assert all(r < 1e-10 for r in obj["checks"]["riccati_residuals"].values())


@pytest.mark.slow
def test_design_human_output(capsys):
    code, out, err = run(["design", str(ROOT / "examples" / "paper.toml")], capsys)
    assert code == 0, err
    assert "-990.0500" in out and "-43.0514" in out
    assert "Assumption 3 (ii)" in out


def test_save_writes_same_object(tmp_path, capsys):
    target = tmp_path / "d.json"
    code, out, _ = run(["design", "--json", "--save", str(target)], capsys)
    assert code == 0
    assert json.loads(target.read_text()) == json.loads(out)


def _bad(tmp_path, text):
    f = tmp_path / "bad.toml"
    f.write_text(text, encoding="utf-8")
    return str(f)


@pytest.mark.parametrize(
    "make_args, match",
    [
        (lambda t: ["design", str(t / "missing.toml")], "config file not found"),
        (lambda t: ["design", _bad(t, "")], "empty"),
        (lambda t: ["design", _bad(t, "[plant\n")], "TOML syntax error.*line 1"),
        (lambda t: ["design", _bad(t, default_config_text().replace("inertia = 1.2", "inertai = 1.2"))],
         "did you mean 'inertia'"),
        (lambda t: ["design", _bad(t, default_config_text().replace("inertia = 1.2", "inertia = -1.2"))],
         "plant.inertia must be positive"),
        (lambda t: ["design", _bad(t, default_config_text().replace("damping = 1.4464", "damping = -1.4464"))],
         "Assumption 2 fails"),
        (lambda t: ["design", "--bogus"], "No such option"),
        (lambda t: ["design", "--save", str(t / "no" / "such" / "dir" / "x.json")], "cannot write"),
    ],
)
def test_bad_input_one_error_line_exit_2(tmp_path, capsys, make_args, match):
    code, out, err = run(make_args(tmp_path), capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), err
    assert __import__("re").search(match, lines[0]), lines[0]
    assert "Traceback" not in err


@pytest.mark.slow
def test_console_script_exit_code_and_no_traceback(tmp_path):
    # Through a real process: the installed console script's exit code and stderr.
    exe = Path(sys.executable).with_name("admittance")
    proc = subprocess.run([str(exe), "design", str(tmp_path / "nope.toml")], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.startswith("error: config file not found")
    assert "Traceback" not in proc.stderr
    proc = subprocess.run([str(exe), "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and "design" in proc.stdout


@pytest.mark.slow
def test_simulate_json_and_files(tmp_path, capsys):
    code, out, err = run(["simulate", "--duration", "12", "--out", str(tmp_path), "--json"], capsys)
    assert code == 0, err
    obj = json.loads(out)
    assert set(obj["controllers"]) == {"complementary", "nominal", "pd_position", "force_feedforward"}
    for m in obj["controllers"].values():
        assert set(m) == {"rms_position_before", "rms_position_after", "rms_velocity_before",
                          "rms_velocity_after", "peak_u"}
    assert obj["scenario"]["duration"] == 12.0 and obj["scenario"]["rate"] == 1000.0
    assert obj["sampled_data"]["passive"] is True
    names = {p.name for p in tmp_path.iterdir()}
    for stem in ("fig6_time_response", "fig7_bode", "passivity"):
        assert {f"{stem}.png", f"{stem}.svg"} <= names
    csv = (tmp_path / "simulation_complementary.csv").read_text().splitlines()
    assert csv[0].startswith("time [s],theta [rad],theta_d [rad]") and "u [N m]" in csv[0]
    assert len(csv) == 1 + 12000
    assert not [n for n in names if n.startswith(".")]  # no temporary files left behind


@pytest.mark.slow
def test_plot_writes_figures_alone(tmp_path, capsys):
    code, out, err = run(["plot", "--out", str(tmp_path)], capsys)
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        f"{s}.{e}" for s in ("fig6_time_response", "fig7_bode", "passivity") for e in ("png", "svg"))


@pytest.mark.parametrize(
    "args, match",
    [
        (["simulate", "--duration", "0"], "--duration must be a positive number"),
        (["simulate", "--rate", "-5"], "--rate must be a positive number"),
        (["simulate", "--noise", "-1"], "--noise must be a number >= 0"),
        (["design", "--gamma", "abc"], '--gamma must be a positive number or "optimal"'),
        (["design", "--gamma", "1"], "gamma"),
    ],
)
def test_bad_options(capsys, args, match):
    code, out, err = run(args, capsys)
    assert code == 2
    assert err.startswith("error:") and match in err and len(err.strip().splitlines()) == 1


def test_unwritable_output_directory_leaves_nothing(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = run(["simulate", "--out", str(blocker / "sub")], capsys)
    assert code == 2 and err.startswith("error: output directory") and "cannot be written" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


@pytest.mark.slow
@pytest.mark.parametrize("example", ["paper.toml", "two_link.toml", "unstable.toml"])
def test_shipped_examples_design(capsys, example):
    code, out, err = run(["design", str(ROOT / "examples" / example), "--json"], capsys)
    assert code == 0, err
    obj = json.loads(out)
    assert obj["admittance"]["passive"] is True
    assert obj["robust"]["hinf_z1w1"] < obj["robust"]["gamma"]
    assert obj["checks"]["theorem2_nominal_unchanged"] <= obj["checks"]["theorem2_rtol"]
    assert obj["checks"]["theorem2_equals_central"] <= obj["checks"]["theorem2_rtol"]


@pytest.mark.slow
def test_unstable_example_end_to_end(capsys):
    # The inverted load: open-loop unstable; designed, simulated, closed loop stable and passive.
    code, out, err = run(["simulate", str(ROOT / "examples" / "unstable.toml"), "--duration", "12", "--json"], capsys)
    assert code == 0, err
    obj = json.loads(out)
    c, n = obj["controllers"]["complementary"], obj["controllers"]["nominal"]
    assert c["rms_position_after"] < 0.5 * n["rms_position_after"] < 1.0
    assert obj["sampled_data"]["stable"] and obj["sampled_data"]["passive"]


@pytest.mark.slow
def test_example_option(capsys):
    code, out, err = run(["design", "--example", "chain:2", "--json"], capsys)
    assert code == 0, err
    assert len(json.loads(out)["plant"]["A"]) == 4
    code, _, err = run(["design", "--example", "chain:0"], capsys)
    assert code == 2 and "joints must be a positive integer" in err
