"""Right answer or clear refusal on every input (issue 12, items 4-12).

Each test names the finding it covers. Through the CLI a refusal is exit code 2 and one ``error:``
line; never a traceback, never NaN presented as a result, never a file replaced that should have
been written through, nothing left behind by an interrupted run.
"""

import errno
import json
import math
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from _problems import ADMITTANCE, ROOT
from admittance.cli import main
from admittance.cli import simulate as simulate_command
from admittance.config import default_config_text, parse_config
from admittance.examples import paper
from admittance.limits import GAMMA_MAX
from admittance.nominal import h2_design
from admittance.robust import robust_design


def run(args, capsys):
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


def one_error(code, err, pattern):
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert pattern in lines[0], lines[0]


# ----------------------------------------------------------------------------- item 4: extreme values


@pytest.mark.parametrize("gamma", [1e6, 1e12, GAMMA_MAX])
def test_large_gamma_is_the_h2_limit(gamma):
    """A large gamma is valid: Q -> 0, so T_z1w1 with Q tends to the nominal (H2) loop's norm.

    Before: "Riccati (17) ... assumption fails" at 1e6 (the -gamma^2 I weight made scipy's pencil
    singular). Reference: the norm without Q, computed by the same exact routine (rtol 1e-6: the
    difference is O(1/gamma^2)).
    """
    p = paper()
    rd = robust_design(p, h2_design(p), gamma)
    assert rd.hinf_z1w1 < gamma
    assert math.isclose(rd.hinf_z1w1, rd.hinf_z1w1_without_q, rel_tol=1e-6)
    assert max(rd.residuals.values()) < 1e-10


def test_large_gamma_cli(capsys):
    code, out, err = run(["design", "--gamma", "1e6", "--json"], capsys)
    assert code == 0, err
    assert json.loads(out)["robust"]["gamma"] == 1e6


@pytest.mark.parametrize("args, pattern", [
    (["--gamma", "1e308"], "--gamma = 1e+308 is outside the accepted range [1e-150, 1e+150]"),
    (["--gamma", "1e-300"], "--gamma = 1e-300 is outside the accepted range"),
])
def test_gamma_outside_range_refused(args, pattern, capsys):
    """Before: 1e308 ended in an OverflowError traceback."""
    one_error(*run(["design", *args], capsys)[::2], pattern)


@pytest.mark.parametrize("old, new, pattern", [
    ("inertia = 1.2 ", "inertia = 1e308 ", "inertia = 1e+308 is outside the accepted range"),
    ("damping = 7.232", "damping = 1e308", "damping = 1e+308 is outside the accepted range"),
    ("stiffness = 10.0", "stiffness = -1e308", "stiffness = -1e+308 is outside the accepted range"),
])
def test_physical_parameter_outside_range_refused(tmp_path, capsys, old, new, pattern):
    """Before: an inertia of 1e308 was diagnosed "uncontrollable from u; add an actuator"."""
    text = default_config_text()
    assert old in text
    f = tmp_path / "c.toml"
    f.write_text(text.replace(old, new, 1))
    code, _, err = run(["design", str(f)], capsys)
    one_error(code, err, pattern)
    assert "actuator" not in err


def test_state_space_entries_outside_range_refused():
    from admittance.builders import state_space_problem
    from admittance.exceptions import InvalidInputError

    p = paper()
    mats = {**p.plant.matrices(), "Ad": p.desired.Ad, "Bd": p.desired.Bd}
    mats["C1"] = mats["C1"] * 1e200
    with pytest.raises(InvalidInputError, match=r"C1\[0, 0\] = 1e\+203 is outside the accepted range"):
        state_space_problem(**mats)


@pytest.mark.parametrize("inertia", [1e-4, 1e6])
def test_range_edges_design(inertia):
    """Inside the range the design is made and verified (inertia at the edges of the tested range)."""
    from admittance import design, joint_problem

    d = design(joint_problem(inertia, 7.232, 10.0, 0.24, 1.4464, 2.0))
    assert d.admittance_passivity.passive and d.robust.hinf_z1w1 < d.robust.gamma


# ----------------------------------------------------------------------------- item 5: size


def test_huge_chain_refused_before_allocation(capsys):
    """Before: chain:100000 ended in a MemoryError traceback (74.5 GiB)."""
    code, _, err = run(["design", "--example", "chain:100000"], capsys)
    one_error(code, err, "chain:100000 (200000 plant states) needs about")
    assert "of memory is available" in err


def test_estimate_and_available_memory(monkeypatch):
    from admittance import resources
    from admittance.exceptions import InvalidInputError

    small = resources.estimate(4)
    assert small.memory < 1e9 and small.seconds < 1
    assert resources.available_memory() > 0
    monkeypatch.setattr(resources, "available_memory", lambda: 1e9)
    with pytest.raises(InvalidInputError, match=r"needs about .* GiB .* but only 954 MiB"):
        resources.check_fits(2000, "chain:1000")


def test_long_design_announces_its_estimate(monkeypatch, capsys):
    """Before: chain:1000 ran on with no output. Now the estimate is printed before the work starts."""
    from admittance import resources

    monkeypatch.setattr(resources, "SECONDS_PER_STATE3", 100.0)  # pretend the paper's 2 states take 800 s

    def stop(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("admittance.synthesis.design", stop)
    code, _, err = run(["design"], capsys)
    assert "note: 2 plant states: the design needs about" in err and "13.3 min" in err
    assert code == 130


# ----------------------------------------------------------------------------- item 6: --save


def test_save_keeps_mode_and_writes_through_symlink(tmp_path, capsys):
    target = tmp_path / "d.json"
    target.write_text("old")
    target.chmod(0o600)
    link = tmp_path / "link.json"
    link.symlink_to(target.name)
    code, _, err = run(["design", "--save", str(link)], capsys)
    assert code == 0, err
    assert link.is_symlink() and os.readlink(link) == target.name
    assert stat.S_IMODE(target.stat().st_mode) == 0o600
    assert "feedforward" in json.loads(target.read_text())
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_save_new_file_gets_umask_permissions(tmp_path, capsys):
    target = tmp_path / "new.json"
    umask = os.umask(0o022)
    try:
        code, _, err = run(["design", "--save", str(target)], capsys)
    finally:
        os.umask(umask)
    assert code == 0, err
    assert stat.S_IMODE(target.stat().st_mode) == 0o644


def test_save_refuses_fifo_device_directory_and_empty(tmp_path, capsys):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for target, kind in ((fifo, "a FIFO"), (Path("/dev/null"), "a device"), (tmp_path, "a directory")):
        code, out, err = run(["design", "--save", str(target)], capsys)
        one_error(code, err, f"it is {kind}, not a regular file")
    assert stat.S_ISFIFO(fifo.stat().st_mode)
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    one_error(*run(["design", "--save", ""], capsys)[::2], "--save needs a path; found an empty string")


def test_save_refused_before_the_design(tmp_path, capsys, monkeypatch):
    """The target is checked first: a FIFO is refused without spending the design's time."""
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    monkeypatch.setattr("admittance.synthesis.design", lambda *a, **k: pytest.fail("designed first"))
    one_error(*run(["design", "--save", str(fifo)], capsys)[::2], "it is a FIFO")


@pytest.fixture
def tiny_fs(tmp_path):
    """A 64 KiB tmpfs (needs root); skipped where it cannot be mounted."""
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)], capture_output=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.decode().strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


def test_save_on_a_full_disk(tiny_fs, capsys):
    (tiny_fs / "filler").write_bytes(b"x" * (60 * 1024))
    code, _, err = run(["design", "--save", str(tiny_fs / "d.json")], capsys)
    one_error(code, err, "No space left on device")
    assert sorted(p.name for p in tiny_fs.iterdir()) == ["filler"]


# ----------------------------------------------------------------------------- item 7: interrupted output


@pytest.mark.slow
def test_simulate_full_disk_is_one_line(tiny_fs, capsys):
    """Before: a full disk during simulate --out ended in a 56-line traceback."""
    out = tiny_fs / "run"
    code, _, err = run(["simulate", "--duration", "12", "--rate", "200", "--out", str(out)], capsys)
    one_error(code, err, "No space left on device")
    assert not out.exists()  # created by the run, removed with its partial files
    assert list(tiny_fs.iterdir()) == []


@pytest.mark.slow
def test_write_error_is_one_line(tmp_path, capsys, monkeypatch):
    def full(sim, d):
        (d / "simulation_complementary.csv").write_text("time [s],thet")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(simulate_command, "write_csv", full)
    out = tmp_path / "run"
    code, _, err = run(["simulate", "--duration", "12", "--rate", "200", "--out", str(out)], capsys)
    one_error(code, err, "No space left on device")
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 128 + signal.SIGTERM), (signal.SIGINT, 130)])
def test_signal_while_writing_cleans_up(tmp_path, capsys, monkeypatch, sig, code):
    """Before: SIGTERM left a .admittance-* folder with a truncated CSV, SIGINT an empty DIR."""
    def interrupted(sim, d):
        (d / "simulation_complementary.csv").write_text("time [s],thet")
        os.kill(os.getpid(), sig)
        time.sleep(5)  # the handler raises here
        pytest.fail("signal not delivered")

    monkeypatch.setattr(simulate_command, "write_csv", interrupted)
    # SIGINT raises KeyboardInterrupt even if this run inherited it ignored (started as `cmd &` by a script)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    out = tmp_path / "run"
    try:
        rc, _, err = run(["simulate", "--duration", "12", "--rate", "200", "--out", str(out)], capsys)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert rc == code, err
    assert "interrupted" in err and "Traceback" not in err
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_sigterm_real_process_removes_created_directory(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "admittance", "simulate", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path)
    deadline = time.time() + 120
    while not out.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert out.exists(), "the run never created its output directory"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=300)
    if proc.returncode == 0:
        pytest.skip("the run finished before the signal arrived")
    assert proc.returncode == 128 + signal.SIGTERM, err.decode()
    assert b"Traceback" not in err
    assert not out.exists()


def test_existing_output_directory_is_kept(tmp_path, capsys, monkeypatch):
    def interrupted(sim, d):
        raise KeyboardInterrupt

    monkeypatch.setattr(simulate_command, "write_csv", interrupted)
    (tmp_path / "mine.txt").write_text("keep")
    rc, _, _ = run(["simulate", "--duration", "12", "--rate", "200", "--out", str(tmp_path)], capsys)
    assert rc == 130
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt"]


def test_empty_out_refused(capsys):
    one_error(*run(["simulate", "--out", ""], capsys)[::2], "--out needs a path; found an empty string")
    one_error(*run(["plot", "--out", ""], capsys)[::2], "--out needs a path; found an empty string")


# ----------------------------------------------------------------------------- item 11: options, defaults


@pytest.mark.parametrize("margin", ["0", "-0.5", "nan"])
def test_gamma_margin_one_rule(margin, capsys):
    one_error(*run(["design", "--gamma", "optimal", "--gamma-margin", margin], capsys)[::2],
              "--gamma-margin must be a positive number")


def test_gamma_margin_without_optimal_refused(capsys):
    one_error(*run(["design", "--gamma", "11", "--gamma-margin", "0.1"], capsys)[::2],
              '--gamma-margin applies only when gamma is "optimal"')


def test_default_gamma_is_optimal_except_the_paper():
    from admittance import joint_problem
    from admittance.examples import chain

    assert joint_problem(1.2, 7.232, 10.0, 0.24, 1.4464, 2.0).gamma == "optimal"
    assert chain(2).gamma == "optimal"
    no_gamma = default_config_text().replace("gamma = 11.0", "")
    assert parse_config(no_gamma).problem.gamma == "optimal"
    assert parse_config(default_config_text()).problem.gamma == 11.0
    assert paper().gamma == 11.0
    shipped = (ROOT / "examples" / "paper.toml").read_text()
    assert parse_config(shipped).problem.gamma == 11.0


def test_default_gamma_designs_a_robot_where_11_fails(capsys, tmp_path):
    """The unstable joint (stiffness -10) has gamma_opt above 11: the old default refused it."""
    text = default_config_text().replace("stiffness = 10.0", "stiffness = -10.0").replace("gamma = 11.0", "")
    f = tmp_path / "u.toml"
    f.write_text(text)
    code, out, err = run(["design", str(f), "--json"], capsys)
    assert code == 0, err
    r = json.loads(out)["robust"]
    assert r["gamma_opt"] > 11 and r["hinf_z1w1"] < r["gamma"]


# ----------------------------------------------------------------------------- item 8: no NaN with exit 0


@pytest.mark.parametrize("args, pattern", [
    (["--duration", "5"], "onset = 10 s is outside the run"),
    (["--noise", "1e308"], "noise = 1e+308 rad is outside the accepted range"),
])
def test_inconsistent_scenario_refused(args, pattern, capsys):
    """Before: NaN metrics and exit code 0."""
    one_error(*run(["simulate", *args], capsys)[::2], pattern)


@pytest.mark.parametrize("onset", ["0.0", "-1.0", "20.0", "25.0"])
def test_onset_outside_the_run_refused(onset):
    from admittance.exceptions import ConfigError

    with pytest.raises(ConfigError, match="outside the run"):
        parse_config(default_config_text() + f"\n[scenario]\nonset = {onset}\n")


@pytest.mark.slow
def test_diverged_loop_reported_not_nan(capsys, tmp_path):
    """At 5 Hz every sampled loop diverges: no NaN or 1e118 metric is printed or exported, the reason is."""
    out = tmp_path / "run"
    code, stdout, err = run(["simulate", "--rate", "5", "--json", "--out", str(out)], capsys)
    assert code == 0, err
    obj = json.loads(stdout)
    assert set(obj["diverged"]) == {"complementary", "nominal", "pd_position", "force_feedforward"}
    for m in obj["controllers"].values():
        assert all(v is None for v in m.values())
    assert "nan" not in stdout.lower()
    assert "diverged" in err
    assert not any(p.suffix == ".csv" for p in out.iterdir())


def test_metrics_finite_when_stable():
    from admittance import design
    from admittance.simulation import Scenario, simulate

    p = paper()
    d = design(p)
    r = simulate(p, {"complementary": d.sampled_controller(200.0)}, Scenario(duration=12.0, rate=200.0))
    assert r.diverged == {}
    assert all(math.isfinite(v) for v in r.metrics["complementary"].values())


# ----------------------------------------------------------------------------- item 9: unstable, one threshold


@pytest.mark.slow
def test_unstable_sampled_loop_says_unstable(capsys):
    """Before: "not passive (margin -inf)" for a loop that diverges."""
    code, out, err = run(["simulate", "--rate", "5"], capsys)
    assert code == 0, err
    assert "unstable (spectral radius" in out and "-inf" not in out
    assert "unstable (spectral radius" in err and "-inf" not in err
    code, out, _ = run(["simulate", "--rate", "5", "--json"], capsys)
    sd = json.loads(out)["sampled_data"]
    assert sd["stable"] is False and sd["margin"] is None and sd["spectral_radius"] > 1


@pytest.mark.slow
def test_lowest_passive_rate_one_number(capsys):
    """Before: 18.44 Hz from one rate and 18.48 Hz from another. Now the bracket does not depend on the start."""
    from admittance import design
    from admittance.sampled import lowest_passive_rate, sampled_passivity

    p = paper()
    d = design(p)
    rates = {lowest_passive_rate(p, d.sampled_controller, start=s) for s in (5.0, 37.0, 1000.0, 3000.0)}
    assert len(rates) == 1
    r = rates.pop()
    assert sampled_passivity(p, d.sampled_controller(r), r).passive
    assert not sampled_passivity(p, d.sampled_controller(r / 1.01), r / 1.01).passive
    texts = set()
    for rate in ("5", "1000"):
        _, out, _ = run(["simulate", "--rate", rate, "--duration", "12", "--json"], capsys)
        texts.add(json.loads(out)["sampled_data"]["lowest_passive_rate"])
    assert texts == {r}


# ----------------------------------------------------------------------------- item 12: help, version, provenance


@pytest.mark.slow
def test_help_keeps_units_and_flags():
    env = {**os.environ, "COLUMNS": "120"}
    res = subprocess.run([sys.executable, "-m", "admittance", "simulate", "--help"], capture_output=True,
                         text=True, env=env)
    assert res.returncode == 0
    assert "Simulated time [s] (default 20)." in res.stdout
    assert "Controller sampling rate [Hz]" in res.stdout and "deviation [rad]" in res.stdout
    assert "<bool>" not in res.stdout
    res = subprocess.run([sys.executable, "-m", "admittance", "design", "--help"], capture_output=True, text=True,
                         env=env)
    assert "--json" in res.stdout and "<bool>" not in res.stdout


def test_version(capsys):
    from admittance import __version__

    code, out, _ = run(["--version"], capsys)
    assert code == 0 and out.strip() == f"admittance {__version__}"


@pytest.mark.slow
def test_provenance_in_design_json(capsys):
    from admittance import __version__
    from admittance.provenance import problem_hash

    _, out, _ = run(["design", "--json"], capsys)
    prov = json.loads(out)["provenance"]
    assert prov["version"] == __version__ and prov["toolkit"] == "admittance"
    assert prov["gamma_requested"] == 11.0 and prov["gamma_margin"] is None
    assert prov["problem_sha256"] == problem_hash(parse_config(default_config_text()).problem) and len(prov["problem_sha256"]) == 64
    _, out, _ = run(["design", "--json", "--gamma", "optimal", "--gamma-margin", "0.05"], capsys)
    prov = json.loads(out)["provenance"]
    assert prov["gamma_requested"] == "optimal" and prov["gamma_margin"] == 0.05
    # The hash changes with any matrix entry.
    from admittance import joint_problem

    a = joint_problem(1.2, 7.232, 10.0, 0.24, 1.4464, 2.0)
    b = joint_problem(1.2, 7.232, 10.0 + 1e-12, 0.24, 1.4464, 2.0)
    assert problem_hash(a) != problem_hash(b)


# ----------------------------------------------------------------------------- item 10: state-space models


def _state_space_paper(tmp_path):
    p = paper()
    lines = ["[plant]", 'model = "state-space"']
    lines += [f"{k} = {np.asarray(v).tolist()}" for k, v in p.plant.matrices().items()]
    lines += ["[desired]", f"Ad = {p.desired.Ad.tolist()}", f"Bd = {p.desired.Bd.tolist()}", "[robust]", "gamma = 11.0"]
    f = tmp_path / "ss.toml"
    f.write_text("\n".join(lines) + "\n")
    return f


@pytest.mark.slow
def test_state_space_model_can_be_plotted(tmp_path, capsys):
    """Before: "simulation needs a mechanical model" for plot; the Bode and passivity figures need none."""
    out = tmp_path / "figs"
    code, stdout, err = run(["plot", str(_state_space_paper(tmp_path)), "--out", str(out)], capsys)
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == ["fig7_bode.png", "fig7_bode.svg", "passivity.png", "passivity.svg"]


@pytest.mark.slow
def test_state_space_model_linear_simulation_matches_the_joint(tmp_path, capsys):
    """The linear simulation of the paper's matrices given as a state-space model reproduces the mechanical
    simulation's velocity error while no disturbance acts (independent integrators; rtol 1e-3 for the one
    sample of difference in the windows)."""
    code, stdout, err = run(["simulate", str(_state_space_paper(tmp_path)), "--duration", "12", "--json"], capsys)
    assert code == 0, err
    lin = json.loads(stdout)["controllers"]["complementary"]
    assert set(lin) == {"rms_admittance_error", "rms_z1", "peak_u"}
    from admittance import design
    from admittance.simulation import Scenario, simulate

    p = paper()
    d = design(p)
    sc = Scenario(duration=12.0, rate=1000.0, onset=11.999)
    mech = simulate(p, {"complementary": d.sampled_controller(1000.0)}, sc).metrics["complementary"]
    assert math.isclose(lin["rms_admittance_error"], mech["rms_velocity_before"], rel_tol=1e-3)


def test_state_space_model_simulation_table_names_the_sampled_verdict(tmp_path, capsys):
    """Before: the table of a linear simulation whose sampled loop is passive ended in an internal error
    (KeyError 'verdict': its report had no three-way verdict); now the verdict of the mechanical simulation's."""
    config = _state_space_paper(tmp_path)
    config.write_text(config.read_text() + "[scenario]\nonset = 1.0\n")
    code, stdout, err = run(["simulate", str(config), "--duration", "2"], capsys)
    assert code == 0, err
    said = " ".join(stdout.split())  # the console wraps the line
    assert ("sampled-data admittance at 1000 Hz (zero-order hold on u, the force held over each sample, no "
            "computational delay): passive") in said
    code, stdout, err = run(["simulate", str(config), "--duration", "2", "--json"], capsys)
    sd = json.loads(stdout)["sampled_data"]
    assert sd["verdict"].startswith("passive") and sd["tolerance"] > 0


# ---------------------------------------------------------------------------
# Sweeps under abuse (issue 21, section 3): no process outlives a sweep, one writer per --out
# ---------------------------------------------------------------------------

SWEEP_ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}


def _group(pgid):
    """The live (not zombie) processes of the process group ``pgid``: the sweep and everything it started."""
    psutil = pytest.importorskip("psutil")
    found = []
    for p in psutil.process_iter(["pid", "status"]):
        try:
            if os.getpgid(p.pid) == pgid and p.info["status"] != psutil.STATUS_ZOMBIE:
                found.append(p.pid)
        except (ProcessLookupError, PermissionError):
            pass
    return found


def _wait_for(condition, seconds, what):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.05)
    pytest.fail(f"{what} within {seconds} s")


def _ctrl_c_as_at_a_terminal() -> None:
    """SIGINT back to its default in a child: a test run started in the background of a non-interactive shell
    (``cmd &``) inherits SIGINT ignored (POSIX), Python then installs no KeyboardInterrupt, and a Ctrl-C test
    would see the run finish (measured: exit 0 instead of 130)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _sweep(out, *extra, grid=("payload=-1:2:20", "damping_scale=0.5:1.5:10")):
    args = [ADMITTANCE, "sweep", *(a for g in grid for a in ("--grid", g)), "--batch", "1", "--out", str(out), *extra]
    return subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=SWEEP_ENV,
                            start_new_session=True, preexec_fn=_ctrl_c_as_at_a_terminal)


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGKILL", "SIGTERM", "SIGINT"])
def test_no_process_outlives_a_sweep_after_a_signal(tmp_path, sig):
    pytest.importorskip("psutil")
    out = tmp_path / "s"
    proc = _sweep(out, "--workers", "2")
    results = out / "results.csv"
    try:
        # the fork server and both workers are up, and rows are being written
        _wait_for(lambda: len(_group(proc.pid)) >= 4 and results.exists() and results.read_text().count("\n") >= 3,
                  300, "no rows")
        if sig == "SIGINT":
            os.killpg(proc.pid, signal.SIGINT)  # a Ctrl-C reaches the whole group
        else:
            os.kill(proc.pid, getattr(signal, sig))  # the sweep alone
        proc.wait(timeout=60)
        _wait_for(lambda: not _group(proc.pid), 10, f"orphans {_group(proc.pid)} still alive")
    finally:
        for pid in _group(proc.pid):  # never leave them to the next test
            os.kill(pid, signal.SIGKILL)
    err = proc.stderr.read().decode()  # only now: an orphan would hold the pipe open and the read would block
    kept = results.read_text().count("\n") - 1
    if sig == "SIGKILL":
        assert proc.returncode == -signal.SIGKILL
        return
    assert proc.returncode == 128 + getattr(signal, sig), err
    assert err.count("\n") == 1 and "Traceback" not in err, err  # one line, no worker's traceback
    assert err.startswith(f"error: interrupted ({sig}); {kept} of 200 case rows kept in {results}; run the same "
                          "command with --resume"), err


@pytest.mark.slow
def test_more_workers_than_cores_and_cases_are_capped(tmp_path):
    pytest.importorskip("psutil")
    out = tmp_path / "s"
    proc = _sweep(out, "--workers", "1000", grid=("payload=0:1:3",))
    most = 0
    try:
        while proc.poll() is None:
            most = max(most, len(_group(proc.pid)))
            time.sleep(0.05)
    finally:
        for pid in _group(proc.pid):
            os.kill(pid, signal.SIGKILL)
    err = proc.stderr.read().decode()
    assert proc.returncode == 0, err
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    workers = min(cores, 3)
    assert err.startswith("warning: --workers 1000 is more than the "), err
    assert most <= 1 + 2 + workers  # the sweep, the fork server, the resource tracker and the workers


@pytest.mark.slow
def test_two_sweeps_into_the_same_out_at_once_one_is_refused(tmp_path):
    from admittance.sweep.run import read_rows

    out = tmp_path / "s"
    grid = ("payload=-1:2:6", "damping_scale=0.5:1.5:5")
    procs = [_sweep(out, "--workers", "1", grid=grid) for _ in range(2)]
    errs = []
    for p in procs:
        p.wait(timeout=600)
        errs.append(p.stderr.read().decode())
    codes = sorted(p.returncode for p in procs)
    assert codes == [0, 2], errs
    refused = errs[[p.returncode for p in procs].index(2)]
    assert refused.startswith("error: ") and refused.count("\n") == 1, refused
    assert "another sweep is writing into" in refused or "already holds a sweep" in refused, refused
    ids = [r["case_id"] for r in read_rows(out / "results.csv")]
    assert sorted(ids) == [f"c{i:05d}" for i in range(30)]  # every case once
