"""The bad-input catalogue: every case through the CLI gives exit code 2, one ``error:`` line on stderr
naming the key, matrix or assumption at fault, no traceback, and no output file left behind."""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from admittance.cli import main
from admittance.config import default_config_text
from admittance.examples import paper
from admittance.exceptions import InvalidInputError

PAPER = default_config_text()


def joint(**changes: str) -> str:
    text = PAPER
    for old, new in changes.items():
        old = old.replace("__", " = ").replace("_", ".")
        assert old in text, old
        text = text.replace(old, new)
    return text


def edit(old: str, new: str) -> str:
    assert old in PAPER, old
    return PAPER.replace(old, new)


def _toml_matrix(M) -> str:
    return str(np.asarray(M, dtype=float).tolist())


def state_space(**mats) -> str:
    p = paper()
    allm = {**p.plant.matrices(), "Ad": p.desired.Ad, "Bd": p.desired.Bd}
    allm.update(mats)
    plant = "\n".join(f"{k} = {_toml_matrix(allm[k])}" for k in ("A", "B1", "B2", "B3", "C1", "D13", "C3", "D31", "Cd"))
    return (f'[plant]\nmodel = "state-space"\n{plant}\n[desired]\nAd = {_toml_matrix(allm["Ad"])}\n'
            f'Bd = {_toml_matrix(allm["Bd"])}\n')


def joints(**over) -> str:
    base = dict(
        inertia="[[2.1, 0.6], [0.6, 0.45]]", damping="[[6.0, 0.4], [0.4, 3.0]]", stiffness="[[18.0, 2.5], [2.5, 6.0]]",
        dinertia="[[0.6, 0.0], [0.0, 0.15]]", ddamping="[[3.0, 0.0], [0.0, 1.0]]", dstiffness="[[4.0, 0.0], [0.0, 1.5]]",
        position="[1000.0, 1000.0]",
    )
    base.update(over)
    return (f'[plant]\nmodel = "joints"\ninertia = {base["inertia"]}\ndamping = {base["damping"]}\n'
            f'stiffness = {base["stiffness"]}\n[desired]\ninertia = {base["dinertia"]}\ndamping = {base["ddamping"]}\n'
            f'stiffness = {base["dstiffness"]}\n[weights]\nposition = {base["position"]}\n')


m, b, k = 1.2, 7.232, -10.0
A_unstable = np.array([[0.0, 1.0], [-k / m, -b / m]])
lam, V = np.linalg.eig(A_unstable)
v_unstable = V[:, np.argmax(lam.real)].real
A_osc = np.array([[0.0, 1.0], [-10.0 / 1.2, 0.0]])

# (name, config text or None for the paper example, extra CLI args, regex the error line must match)
CASES = [
    ("missing file", "MISSING", [], r"config file not found"),
    ("directory instead of file", "DIR", [], r"is a directory"),
    ("empty file", "", [], r"the file is empty"),
    ("binary garbage", b"\x00\xff\xfe\x01garbage\x9c", [], r"not a UTF-8 text file|not a text file"),
    ("TOML syntax error", PAPER.replace("damping = 7.232", "damping = = 7.232"), [], r"TOML syntax error.*line 7"),
    ("unknown model", edit('model = "joint"', 'model = "jiont"'), [], r"plant.model must be one of.*did you mean 'joint'"),
    ("model of the wrong type", edit('model = "joint"', "model = 3"), [], r"plant.model must be one of"),
    ("model as a list", edit('model = "joint"', "model = [1]"), [], r"plant.model must be one of"),
    ("unknown key", edit("inertia = 1.2", "inertai = 1.2"), [], r"unknown key plant.inertai; did you mean 'inertia'"),
    ("unknown section", edit("[weights]", "[weight]"), [], r"unknown section \[weight\].*did you mean 'weights'"),
    ("unknown scenario key", PAPER + "\n[scenario]\nduraton = 5.0\n", [], r"unknown key scenario.duraton; did you mean 'duration'"),
    ("missing key", edit("stiffness = 10.0", "# no stiffness"), [], r"missing key plant.stiffness"),
    ("wrong type", edit("inertia = 1.2", 'inertia = "heavy"'), [], r"plant.inertia must be a number; found str"),
    ("NaN", edit("damping = 7.232", "damping = nan"), [], r"plant.damping must be finite"),
    ("infinity", edit("noise = 0.01", "noise = inf"), [], r"plant.noise must be finite"),
    ("negative inertia", edit("inertia = 1.2", "inertia = -1.2"), [], r"plant.inertia must be positive"),
    ("zero inertia", edit("inertia = 1.2", "inertia = 0.0"), [], r"plant.inertia must be positive"),
    ("non-symmetric inertia", joints(inertia="[[2.1, 0.6], [0.5, 0.45]]"), [], r"inertia must be symmetric"),
    ("non-positive-definite inertia", joints(inertia="[[1.0, 2.0], [2.0, 1.0]]"), [], r"inertia must be positive definite"),
    ("per-joint list of the wrong length", joints(position="[1000.0, 1000.0, 5.0]"), [], r"weights.position must be a number or a list of 2"),
    ("ragged matrix", joints(damping="[[6.0, 0.4], [0.4]]"), [], r"plant.damping has rows of different lengths"),
    ("wrong matrix shape", state_space(B3=[[0.0, 1.0], [1.0, 0.0]]), [], r"D13 has the wrong shape: expected \(3, 2\)"),
    ("non-square passivity channel", state_space(Cd=[[0.0, 1.0], [1.0, 0.0]]), [], r"Cd has the wrong shape: expected \(1, 2\)"),
    ("unstabilizable plant", state_space(A=A_unstable, B3=[[0.0], [0.0]], B2=[[0.0], [1.0]]), [], r"Assumption 1 fails: \(A, B3\) is not stabilizable"),
    ("undetectable plant", state_space(A=A_unstable, C3=[[-v_unstable[1], v_unstable[0]]]), [], r"Assumption 1 fails: \(C3, A\) is not detectable"),
    ("R1 singular", state_space(D13=[[0.0], [0.0], [0.0]]), [], r"R1 > 0 fails"),
    ("R3 singular", state_space(D31=[[0.0, 0.0]]), [], r"R3 > 0 fails"),
    ("Assumption 3 (i) on the axis", state_space(A=A_osc, C1=np.zeros((3, 2))), [], r"Assumption 3 \(i\) fails.*w = 2.88675"),
    ("Assumption 3 (ii) on the axis", state_space(A=A_osc, B1=np.zeros((2, 2))), [], r"Assumption 3 \(ii\) fails.*w = 2.88675"),
    ("desired model not Hurwitz", edit("damping = 1.4464", "damping = -1.4464"), [], r"Assumption 2 fails: Ad is not Hurwitz"),
    ("desired model not passive", state_space(Cd=[[1.0, 0.0]]), [], r"Assumption 2 fails: the desired admittance w2 -> y_d is not passive"),
    ("gamma below the optimum", None, ["--gamma", "5"], r"gamma.*10\.87\d*"),
    ("gamma not a number (config)", edit("gamma = 11.0", 'gamma = "big"'), [], r"robust.gamma must be a positive number or \"optimal\""),
    ("gamma not a number (option)", None, ["--gamma", "eleven"], r"--gamma must be a positive number or \"optimal\""),
    ("negative gamma margin", None, ["--gamma", "optimal", "--gamma-margin", "-0.5"], r"--gamma-margin must be a positive number"),
    ("zero gamma margin (same rule)", None, ["--gamma", "optimal", "--gamma-margin", "0"], r"--gamma-margin must be a positive number"),
    ("gamma margin without optimal", None, ["--gamma", "11", "--gamma-margin", "0.1"],
     r"--gamma-margin applies only when gamma is \"optimal\""),
    ("zero gamma margin (config)", edit("gamma = 11.0", 'gamma = "optimal"\ngamma_margin = 0.0'), [],
     r"robust.gamma_margin must be a positive number"),
    ("gamma 1e308 (option)", None, ["--gamma", "1e308"], r"--gamma = 1e\+308 is outside the accepted range \[1e-150, 1e\+150\]"),
    ("gamma 1e308 (config)", edit("gamma = 11.0", "gamma = 1e308"), [], r"robust.gamma = 1e\+308 is outside the accepted range"),
    ("inertia 1e308", edit("inertia = 1.2          #", "inertia = 1e308 #"), [], r"inertia = 1e\+308 is outside the accepted range: \[1e-07, 1e\+06\]"),
    ("inertia 1e-300", edit("inertia = 1.2          #", "inertia = 1e-300 #"), [], r"inertia = 1e-300 is outside the accepted range"),
    ("damping 1e308", edit("damping = 7.232", "damping = 1e308"), [], r"damping = 1e\+308 is outside the accepted range: magnitude at most 1e\+06"),
    ("noise 1e-9", edit("noise = 0.01           #", "noise = 1e-9 #"), [], r"noise = 1e-09 is outside the accepted range"),
    ("infeasible passivity constraint",
     state_space(A=[[-1.0, 0.0], [1.0, -1.0]], B2=[[0.0], [-1.0]], B3=[[1.0], [0.0]], B1=[[1.0, 0.0], [0.0, 1.0]],
                 C1=[[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]], Cd=[[0.0, 1.0]], C3=[[1.0, 1.0]],
                 Ad=[[-1.0, 0.0], [0.0, -2.0]], Bd=[[0.0], [1.0]]), [],
     r"no feed-forward gains \(Fd, Fw2\) make T_z2w2 passive: the best achievable .* is -0.44"),
]

SIM_CASES = [
    ("duration not positive", None, ["--duration", "0"], r"--duration must be a positive number"),
    ("rate not positive (config)", PAPER + "\n[scenario]\nrate = 0.0\n", [], r"scenario.rate must be positive"),
    ("rate not positive (option)", None, ["--rate", "-100"], r"--rate must be a positive number"),
    ("noise negative", None, ["--noise", "-0.1"], r"--noise must be a number >= 0"),
    ("negative seed", PAPER + "\n[scenario]\nseed = -1\n", [], r"seed must be a non-negative integer"),
    ("absurdly long scenario", PAPER + "\n[scenario]\nduration = 1e200\nrate = 1e200\n", [], r"integration steps; at most"),
    ("huge duration option", None, ["--duration", "1e12"], r"integration steps; at most"),
    # A state-space plant is simulated linearly now (tests/test_reliability.py); these refusals replace it:
    ("onset after the run", PAPER + "\n[scenario]\nonset = 30.0\n", [], r"onset = 30 s is outside the run"),
    ("onset before the run", None, ["--duration", "5"], r"onset = 10 s is outside the run"),
    ("sensor noise out of range", None, ["--noise", "1e308"], r"noise = 1e\+308 rad is outside the accepted range"),
]


def _config_arg(tmp_path: Path, text) -> list[str]:
    if text is None:
        return []
    if text == "MISSING":
        return [str(tmp_path / "does-not-exist.toml")]
    if text == "DIR":
        return [str(tmp_path)]
    f = tmp_path / "case.toml"
    if isinstance(text, bytes):
        f.write_bytes(text)
    else:
        f.write_text(text, encoding="utf-8")
    return [str(f)]


def _check(code, err, pattern):
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: "), lines[0]
    assert "Traceback" not in err
    assert re.search(pattern, lines[0]), lines[0]


def test_catalogue_has_at_least_30_cases():
    assert len(CASES) + len(SIM_CASES) >= 30


@pytest.mark.slow
@pytest.mark.parametrize("name, text, args, pattern", CASES, ids=[c[0] for c in CASES])
def test_design_bad_input(tmp_path, capsys, name, text, args, pattern):
    save = tmp_path / "out" / "design.json"
    save.parent.mkdir()
    code = main(["design", *_config_arg(tmp_path, text), *args, "--save", str(save)])
    _, err = capsys.readouterr()
    _check(code, err, pattern)
    assert list(save.parent.iterdir()) == []  # no partial file


@pytest.mark.parametrize("name, text, args, pattern", SIM_CASES, ids=[c[0] for c in SIM_CASES])
def test_simulate_bad_input(tmp_path, capsys, name, text, args, pattern):
    out = tmp_path / "sim"
    code = main(["simulate", *_config_arg(tmp_path, text), *args, "--out", str(out)])
    _, err = capsys.readouterr()
    _check(code, err, pattern)
    assert not out.exists()  # not even an empty directory


@pytest.mark.slow
def test_real_process_exit_codes(tmp_path):
    # A few cases through the installed console script, in a real process.
    exe = str(Path(sys.executable).with_name("admittance"))
    for text, pattern in ((edit("inertia = 1.2", "inertai = 1.2"), "did you mean 'inertia'"),
                          (edit("damping = 1.4464", "damping = -1.4464"), "Assumption 2 fails")):
        f = tmp_path / "c.toml"
        f.write_text(text)
        proc = subprocess.run([exe, "design", str(f)], capture_output=True, text=True)
        assert proc.returncode == 2
        assert proc.stderr.startswith("error: ") and pattern in proc.stderr and "Traceback" not in proc.stderr
        assert proc.stdout == ""


@pytest.mark.parametrize("value", [True, False, np.bool_(True)])
def test_a_boolean_is_not_a_number(value):
    # float(True) is 1.0: a boolean where a number belongs is refused by the one validator, not read as 1 or 0
    from admittance.robots.guarded import GuardedScenario
    from admittance.validation import finite_number, nonnegative_number, positive_number

    for check in (finite_number, positive_number, nonnegative_number):
        with pytest.raises(InvalidInputError, match="must be"):
            check("x", value)
    with pytest.raises(InvalidInputError, match="scenario.rate"):
        GuardedScenario(rate=value)
