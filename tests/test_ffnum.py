"""Feed-forward (14) numerics of issues 12 and 14: auto reaches the certified gap, falls back on solver
failure, the method is a config key and a CLI option, and the Panda example is regenerated from its URDF."""

import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from admittance.config import parse_config
from admittance.exceptions import ConfigError, NumericalError
from admittance.feedforward import GAP_TARGET, feedforward_design
from admittance.nominal import h2_design

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _problems import (
    ROOT,
    random_robot,  # noqa: E402
)


# Found by scanning random_robot seeds with method="kyp" (issue 12 item 1): the 2-joint stable robot of
# seed 6 gets a KYP answer certified only to a gap of 1.2e-5 (the interior-point solution of a badly
# conditioned LMI); "auto" returned it as it was.
@pytest.mark.slow
def test_auto_polishes_a_kyp_answer_to_the_certified_gap():
    p = random_robot(6, 2, False)
    F = h2_design(p).F
    kyp = feedforward_design(p, F, method="kyp")
    assert kyp.gap > GAP_TARGET  # the case is what it was: the KYP answer alone misses the target
    d = feedforward_design(p, F)
    assert d.passive and d.gap <= GAP_TARGET
    assert d.hinf_z1w2 <= kyp.hinf_z1w2 * (1 + 1e-12)
    assert "polished by the cutting-plane method" in d.note


# Issue 12 item 2: a solver failure in the KYP program is a reason to fall back, not to refuse.
@pytest.mark.slow
def test_auto_falls_back_when_the_kyp_solver_fails(monkeypatch):
    from admittance.feedforward import drivers
    from admittance.feedforward.kyp import KYPSolution

    p = random_robot(1, 2, True)
    F = h2_design(p).F
    monkeypatch.setattr(drivers, "solve_kyp", lambda *a, **k: KYPSolution("solver_error", None, np.nan, None))
    with pytest.raises(NumericalError, match="solver_error"):
        feedforward_design(p, F, method="kyp")
    d = feedforward_design(p, F)
    assert d.method == "cutting-plane" and d.passive and d.gap <= GAP_TARGET
    assert "the KYP program for (14) failed (solver status 'solver_error')" in d.note
    assert "fell back to the cutting-plane method" in d.note
    assert d.note.count("KYP program") == 1, d.note  # said once (issue 24 item 5), not "failed (... failed ...)"


PAPER = (ROOT / "examples" / "paper.toml").read_text()


def test_method_is_a_config_key():
    assert parse_config(PAPER).feedforward_method == "auto"
    cfg = parse_config(PAPER + '\n[feedforward]\nmethod = "cutting-plane"\n')
    assert cfg.feedforward_method == "cutting-plane"
    with pytest.raises(ConfigError, match="did you mean 'cutting-plane'"):
        parse_config(PAPER + '\n[feedforward]\nmethod = "cutting_plane"\n')
    with pytest.raises(ConfigError, match="did you mean 'method'"):
        parse_config(PAPER + '\n[feedforward]\nmethd = "kyp"\n')
    with pytest.raises(ConfigError, match="feedforward.method must be one of"):
        parse_config(PAPER + '\n[feedforward]\nmethod = 3\n')


@pytest.mark.slow
def test_method_is_a_cli_option(capsys):
    from admittance.cli import main

    assert main(["design", "--json", "--method", "cutting-plane"]) == 0
    ff = json.loads(capsys.readouterr().out)["feedforward"]
    assert ff["method"] == "cutting-plane" and ff["gap"] <= GAP_TARGET
    assert main(["design", "--method", "kypp"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "did you mean 'kyp'" in err


@pytest.mark.skipif(importlib.util.find_spec("pinocchio") is None or
                    importlib.util.find_spec("example_robot_data") is None and
                    not any(Path(p).joinpath("cmeel.prefix/share/example-robot-data").is_dir() for p in sys.path),
                    reason="needs the robots extra (pip install pin example-robot-data)")
def test_panda_example_is_regenerated_from_the_urdf(tmp_path):
    for extra, name in (([], "panda_joints.toml"), (["--actuator", "0.02"], "panda_actuated.toml")):
        out = tmp_path / name
        subprocess.run([sys.executable, str(ROOT / "scripts" / "panda_joints.py"), *extra, "--out", str(out)],
                       check=True, capture_output=True)
        _assert_same_toml(out.read_text(), (ROOT / "examples" / name).read_text())


#: The script prints 12 decimals; another CPU's rounding can move the last one (Sandybridge kernels:
#: ``...7063`` against ``...706299``), so numbers agree to one unit there, relative 1e-12 beyond.
_NUMBER = re.compile(r"-?\d+\.\d+(?:[eE][-+]?\d+)?|-?\d+[eE][-+]?\d+")


def _assert_same_toml(new: str, committed: str) -> None:
    """Same text with every number masked, and the numbers equal to the last printed digit."""
    assert _NUMBER.sub("#", new) == _NUMBER.sub("#", committed)
    a = np.array([float(x) for x in _NUMBER.findall(new)])
    b = np.array([float(x) for x in _NUMBER.findall(committed)])
    assert a.shape == b.shape and a.size > 100
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1.01e-12)


def test_toml_comparison_catches_a_changed_digit():
    text = "[plant]\ninertia = [[0.530214182845, -0.022563988233]]\n# note 1.5 rad\n" + "x = 1.0\n" * 101
    _assert_same_toml(text.replace("0.530214182845", "0.530214182846"), text)
    for changed in (text.replace("0.530214182845", "0.530214182848"), text.replace("note", "nite"),
                    text.replace("-0.022563988233", "0.022563988233")):
        with pytest.raises(AssertionError):
            _assert_same_toml(changed, text)


def test_panda_examples_load():
    from admittance.config import load_config

    p = load_config(ROOT / "examples" / "panda_joints.toml").problem
    assert p.plant.n == 14 and p.plant.m == 7
    assert np.linalg.eigvals(p.plant.A).real.max() > 0  # unstable under gravity at the ready pose
    q = load_config(ROOT / "examples" / "panda_actuated.toml").problem
    assert q.plant.n == 21 and q.plant.m == 7
