"""Issue 24, items 1-2: the wiring contract of the export and the run-time guard of its step function.

* The header's "how to call it" program is extracted, compiled with
  ``cc -std=c99 -Wall -Wextra -Werror -pedantic`` and run; its torques equal
  :class:`admittance.export.Runtime` on the same inputs.
* The C step function equals the Python runtime model to 1e-12 with every part of the
  guard active (saturation, rate limit, passivity controller, a bad period, a NaN).
* The guard's energy bound: the paper joint at 1 kHz against a 1e4 N·m/rad contact is an
  unstable linear loop (spectral radius 1.0053, computed here); with the guard the port
  energy and the motion stay bounded. In free motion the guard costs < 1 % of RMS
  admittance error (measured: 0, the passivity controller never acts).

The plant runs in plain Python loops with an exact zero-order-hold discretization
(``scipy.linalg.expm`` of the augmented matrix): the controller's torque, the
disturbance and the person's force are held over each sample.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from admittance.config import default_config_text, load_config, parse_config
from admittance.exceptions import ConfigError, InvalidInputError
from admittance.export import (
    HEADER,
    JSON_FILE,
    SOURCE,
    GuardSettings,
    Runtime,
    deploy,
    header_example,
    render_c,
    render_json,
    status_names,
    write_files,
)
from admittance.export.runtime import (
    STATUS_DAMPER_LIMIT,
    STATUS_INPUT,
    STATUS_PASSIVITY,
    STATUS_PERIOD,
    STATUS_RATE_LIMITED,
    STATUS_SATURATED,
    STATUS_START,
)
from admittance.synthesis import design

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
CC = shutil.which("cc") or shutil.which("gcc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc or gcc) on this machine")
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
T = 1e-3
#: The contact of issue 24: the paper joint at 1 kHz against this stiffness [N·m/rad] is unstable.
CONTACT = 1e4

GUARD_DRIVER = r"""
#include <stdio.h>
#include "admittance_controller.h"
int main(void)
{
    admittance_controller_state s;
    double dt, y[ADMITTANCE_NY], w2[ADMITTANCE_NW2], u[ADMITTANCE_NU];
    unsigned status;
    int i;
    admittance_controller_init(&s);
    for (;;) {
        if (scanf("%lf", &dt) != 1) {
            return 0;
        }
        for (i = 0; i < ADMITTANCE_NY; ++i) {
            if (scanf("%lf", &y[i]) != 1) {
                return 1;
            }
        }
        for (i = 0; i < ADMITTANCE_NW2; ++i) {
            if (scanf("%lf", &w2[i]) != 1) {
                return 1;
            }
        }
        status = admittance_controller_update(&s, dt, y, w2, u);
        for (i = 0; i < ADMITTANCE_NU; ++i) {
            printf("%.17g ", u[i]);
        }
        printf("%u %.17g\n", status, s.energy);
    }
}
"""


def _design(name: str):
    cfg = load_config(EXAMPLES / f"{name}.toml")
    return cfg, design(cfg.problem, gamma=cfg.problem.gamma, gamma_margin=cfg.gamma_margin)


@pytest.fixture(scope="module")
def paper():
    return _design("paper")


@pytest.fixture(scope="module")
def planar():
    pytest.importorskip("pinocchio")
    return _design("planar_arm")


@pytest.fixture(scope="module")
def panda():
    pytest.importorskip("pinocchio")
    from admittance.exceptions import MissingExtraError
    from admittance.robots.model import robot_urdf

    try:
        robot_urdf("panda")
    except MissingExtraError:
        pytest.skip("example-robot-data (the Panda's URDF) is not installed")
    return _design("panda_cartesian")


def _zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization of ``x' = A x + B w``."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * h, B * h
    E = sla.expm(M)
    return E[:n, :n], E[:n, n:]


def _compile(directory: Path, main_source: str, name: str, *flags: str) -> Path:
    (directory / f"{name}.c").write_text(main_source)
    exe = directory / name
    subprocess.run([CC, *STRICT, *flags, "-o", str(exe), str(directory / f"{name}.c"), str(directory / SOURCE)],
                   check=True, capture_output=True, text=True)
    return exe


# -- item 1: the wiring contract -------------------------------------------------------------------------------


def _check_example(d, tmp_path: Path) -> None:
    dep = deploy(d, 1000.0, measure_float=False)
    files = render_c(dep)
    write_files(tmp_path, files)
    exe = _compile(tmp_path, header_example(files[HEADER]), "example")
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split("\n")
    u_c = np.array([float(v) for v in out[:dep.C.shape[0]]])
    assert out[dep.C.shape[0]] == f"status {STATUS_START}"  # the guard did nothing but the bumpless start
    # The same calls in Python: the robot at its design pose (y = 0), a push of 1 on the first port axis.
    rt = Runtime(dep)
    w2 = np.zeros(dep.nw2)
    w2[0] = 1.0
    for _ in range(100):  # admittance.export.c.EXAMPLE_STEPS
        u_py = rt.step(np.zeros(dep.ny), w2)
    assert np.abs(u_py).max() > 1e-3  # the push moves the controller
    np.testing.assert_allclose(u_c, u_py, rtol=0, atol=1e-12 * np.abs(u_py).max())


@needs_cc
def test_header_example_compiles_strictly_and_runs_paper(paper, tmp_path):
    _check_example(paper[1], tmp_path)


@pytest.mark.slow
@needs_cc
def test_header_example_compiles_strictly_and_runs_robots(planar, panda, tmp_path):
    _check_example(planar[1], tmp_path / "planar")
    _check_example(panda[1], tmp_path / "panda")


def test_wiring_of_the_paper_joint(paper):
    dep = deploy(paper[1], 1000.0, measure_float=False)
    w = json.loads(render_json(dep)[JSON_FILE])["wiring"]
    assert [s["unit"] for s in w["y"] + w["w2"] + w["u"]] == ["rad", "N·m", "N·m"]
    assert w["y_offset"] == "q" and w["u_offset"] is None and w["q0"] is None and w["frame"] is None
    assert w["port"]["units"] == ["rad/s"]
    hdr = render_c(dep)[HEADER]
    assert "[unspecified]" not in hdr and "apply tau = u" in hdr and "ADMITTANCE_Q0" not in hdr


@pytest.mark.slow
def test_wiring_of_the_urdf_robots(planar, panda):
    """q0, g(q0), frame, axes and units in the JSON and the header; the header's state sizes are the JSON's."""
    from admittance.robots.problem import robot_summary

    for (_cfg, d), axes, frame in ((planar, ["x", "z"], "tool"), (panda, ["x", "y", "z"], "panda_hand")):
        dep = deploy(d, 1000.0, measure_float=False)
        data = json.loads(render_json(dep)[JSON_FILE])
        w, robot = data["wiring"], robot_summary(d.problem)
        assert w["q0"] == robot["pose"] and w["g_q0"] == robot["gravity_torque"]  # what design --json has
        assert w["frame"] == frame and w["axes"] == axes and "world" in w["wrench_axes"]
        assert w["y_offset"] == "q - q0" and w["u_offset"] == "g(q0)"
        assert [s["unit"] for s in w["w2"]] == ["N"] * len(axes) and w["port"]["units"] == ["m/s"] * len(axes)
        assert {s["unit"] for s in w["y"]} == {"rad"} and {s["unit"] for s in w["u"]} == {"N·m"}
        assert [s["name"] for s in w["u"]] == robot["joints"]
        assert data["controller"]["input_units"] == [s["unit"] for s in w["y"] + w["w2"]]
        hdr = render_c(dep)[HEADER]
        states = data["controller"]["states"]
        n, nd = sum(s.startswith("xi[") for s in states), sum(s.startswith("xi_d[") for s in states)
        assert n != nd  # the plant and the desired model differ in size
        assert f"force-interpolation term, {n}); xi_d (x_d likewise, {nd});" in hdr
        assert "[unspecified]" not in hdr and f"interaction frame '{frame}'" in hdr
        assert "#define ADMITTANCE_G_Q0 {" in hdr and "tau = g(q0) + u" in hdr
        assert dep.problem_sha256 in hdr and dep.controller_sha256 in hdr
        # The port map is the frame Jacobian on the selected axes; the damper acts through its transpose.
        Js = d.problem.metadata["cartesian"]["jacobian"]
        np.testing.assert_allclose(dep.port.position, Js, rtol=0, atol=1e-12 * np.abs(Js).max())
        np.testing.assert_allclose(dep.port.force_to_torque, Js.T, rtol=0, atol=1e-10 * np.abs(Js).max())


# -- item 2: the guard -----------------------------------------------------------------------------------------


def _contact_loop(rt: Runtime, d, steps: int, *, tap: float = 10.0, dts=None, nan_at=()):
    """The joint against a spring ``CONTACT`` at ``q = 0``, tapped by a ``tap`` N·m disturbance for 50 ms.

    Returns the controller's inputs (dt, y, w2), the joint angles, the disturbance's work and the
    observer's port energy after each step.
    """
    P = d.problem.plant
    Ac = P.A - CONTACT * P.B2 @ np.hstack([np.eye(1), np.zeros((1, 1))])
    Phi, Gam = _zoh(Ac, np.hstack([P.B3, P.B1[:, :1]]), T)
    x = np.zeros(2)
    rows, q, energy, work = [], np.empty(steps), np.empty(steps), 0.0
    for k in range(steps):
        dt = T if dts is None else dts[k]
        y = x[:1].copy()
        w2 = -CONTACT * x[:1]
        if k in nan_at:
            y = np.array([math.nan])
        u = rt.step(y, w2, dt)
        dist = tap if k < 50 else 0.0
        x_next = Phi @ x + Gam @ np.concatenate([u, [dist]])
        work += dist * (x_next[0] - x[0])  # exact: d is constant over the sample
        x = x_next
        rows.append(np.concatenate([[dt], y, w2]))
        q[k], energy[k] = x[0], rt.energy
    return np.array(rows), q, work, energy


def test_the_contact_loop_is_unstable_without_the_guard(paper):
    """Reference for the energy test: the linear sampled loop with the contact (exact ZOH) has a pole outside."""
    d = paper[1]
    dep = deploy(d, 1000.0, measure_float=False)
    P = d.problem.plant
    Kq = np.array([[1.0, 0.0]])
    Phi, Gam = _zoh(P.A - CONTACT * P.B2 @ Kq, P.B3, T)
    Cy = np.vstack([Kq, -CONTACT * Kq])  # [y; w2] from the plant state
    M = np.block([[Phi + Gam @ dep.D @ Cy, Gam @ dep.C], [dep.B @ Cy, dep.A]])
    rho = float(np.abs(np.linalg.eigvals(M)).max())
    assert rho == pytest.approx(1.0053, abs=2e-4)  # measured 1.00528; stable for a 3e3 N·m/rad contact
    Phi3, Gam3 = _zoh(P.A - 3e3 * P.B2 @ Kq, P.B3, T)
    Cy3 = np.vstack([Kq, -3e3 * Kq])
    M3 = np.block([[Phi3 + Gam3 @ dep.D @ Cy3, Gam3 @ dep.C], [dep.B @ Cy3, dep.A]])
    assert np.abs(np.linalg.eigvals(M3)).max() < 1.0


@pytest.mark.slow
def test_guard_bounds_the_port_energy_on_a_stiff_contact(paper):
    d = paper[1]
    dep = deploy(d, 1000.0, measure_float=False)
    steps = 4000
    _, q_lin, _, _ = _contact_loop(Runtime(dep, guard=False), d, steps)
    _, q_g, work, energy = _contact_loop(Runtime(dep), d, steps)
    peak_tap = np.abs(q_g[:100]).max()
    # Without the guard the loop diverges (1.0053^4000 ~ 1e9 growth); with it the motion decays.
    assert np.abs(q_lin[-500:]).max() > 1e6 * np.abs(q_lin[:100]).max()
    assert np.abs(q_g[-500:]).max() < 1e-3 * peak_tap
    # The port gives out at most what the tap put in (the disturbance's exact work), and ends near zero.
    assert work > 0 and energy.min() >= -work
    assert abs(energy[-1]) <= 1e-6 * work  # measured: E_min = -5.1e-4 J, work 1.6e-3 J, E_end ~ 1e-19 J


def test_guard_holds_on_a_bad_period_and_a_nan(paper):
    dep = deploy(paper[1], 1000.0, measure_float=False)
    rt = Runtime(dep)
    rt.step([0.0], [1.0])
    assert status_names(rt.status) == ["START"]
    for _ in range(20):
        u = rt.step([1e-4], [1.0], T * 1.01)
    assert rt.status == 0
    x = rt.x.copy()
    for bad, bit in ((2 * T, STATUS_PERIOD), (0.2 * T, STATUS_PERIOD), (-T, STATUS_PERIOD), (math.nan, STATUS_INPUT)):
        held = rt.step([2e-4], [1.0], bad)
        assert rt.status == bit and np.array_equal(held, u) and np.array_equal(rt.x, x)
    rt.step([math.inf], [1.0])
    assert rt.status == STATUS_INPUT and np.array_equal(rt.x, x)
    assert not np.array_equal(rt.step([2e-4], [1.0]), u) and rt.status == 0
    rt.reset()
    rt.step([0.0], [0.0])
    assert rt.status == STATUS_START and rt.energy == 0.0
    with pytest.raises(InvalidInputError, match="expected y"):
        rt.step([0.0, 1.0], [0.0])


@pytest.mark.slow
@needs_cc
def test_c_step_equals_python_runtime_with_the_guard_active(paper, tmp_path):
    d = paper[1]
    guard = GuardSettings(torque_limit=30.0, torque_rate_limit=5000.0, period_tolerance=0.25)
    dep = deploy(d, 1000.0, measure_float=False, guard=guard)
    steps = 1500
    rng = np.random.default_rng(1)
    dts = T * (1 + 0.05 * rng.standard_normal(steps))
    dts[[300, 301, 700]] = [2 * T, 0.5 * T, 3 * T]  # a lost sample, an early one, two lost
    rows, _, _, _ = _contact_loop(Runtime(dep), d, steps, tap=40.0, dts=dts, nan_at=(900,))
    ref = Runtime(dep).run(rows[:, 1:2], rows[:, 2:3], rows[:, 0])
    seen = int(np.bitwise_or.reduce(ref.status))
    for bit in (STATUS_START, STATUS_INPUT, STATUS_PERIOD, STATUS_PASSIVITY, STATUS_DAMPER_LIMIT, STATUS_SATURATED,
                STATUS_RATE_LIMITED):
        assert seen & bit, f"{status_names(bit)} never active"
    write_files(tmp_path, render_c(dep))
    exe = _compile(tmp_path, GUARD_DRIVER, "guard", "-O2")
    text = "\n".join(" ".join(f"{v:.17g}" for v in row) for row in rows)
    out = subprocess.run([str(exe)], input=text + "\n", check=True, capture_output=True, text=True).stdout
    got = np.array([[float(v) for v in line.split()] for line in out.strip().splitlines()])
    assert got.shape == (steps, 3)
    scale = np.abs(ref.u).max()
    assert scale == pytest.approx(30.0)  # the saturation is reached
    np.testing.assert_array_equal(got[:, 1].astype(int), ref.status)
    np.testing.assert_allclose(got[:, 0], ref.u[:, 0], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(got[:, 2], ref.energy, rtol=0, atol=1e-12 * np.abs(ref.energy).max())
    # Compiled without the guard, the step is the linear controller with the saturation (DeployedController.run).
    exe0 = _compile(tmp_path, GUARD_DRIVER, "linear", "-O2", "-DADMITTANCE_GUARD=0")
    ok = rows[np.isfinite(rows).all(axis=1)]
    text0 = "\n".join(" ".join(f"{v:.17g}" for v in row) for row in ok)
    out0 = subprocess.run([str(exe0)], input=text0 + "\n", check=True, capture_output=True, text=True).stdout
    got0 = np.array([[float(v) for v in line.split()] for line in out0.strip().splitlines()])
    lin = dep.run(ok[:, 1:2], ok[:, 2:3])
    np.testing.assert_allclose(got0[:, 0], lin[:, 0], rtol=0, atol=1e-12 * np.abs(lin).max())
    np.testing.assert_allclose(Runtime(dep, guard=False).run(ok[:, 1:2], ok[:, 2:3]).u, lin, rtol=0,
                               atol=1e-12 * np.abs(lin).max())


def _free_motion(rt: Runtime, d, duration: float, onset: float) -> float:
    """Section IV's push (4 sin(pi t) N·m) and, from ``onset``, its disturbance; RMS velocity error [rad/s]."""
    P, Dm = d.problem.plant, d.problem.desired
    Phi, Gam = _zoh(P.A, np.hstack([P.B3, P.B2, P.B1[:, :1]]), T)
    PhiD, GamD = _zoh(Dm.Ad, Dm.Bd, T)
    x, xd = np.zeros(2), np.zeros(2)
    steps = round(duration / T)
    err = np.empty(steps)
    for k in range(steps):
        t = k * T
        tau = 4.0 * math.sin(2 * math.pi * 0.5 * t)
        dist = 20 * math.sin(x[0]) - 60.0 + (90.0 if (t % 0.6) < 0.3 else 0.0) if t >= onset else 0.0
        u = rt.step(x[:1], [tau])
        x = Phi @ x + Gam @ np.array([u[0], tau, dist])
        xd = PhiD @ xd + GamD @ np.array([tau])
        err[k] = x[1] - (Dm.Cd @ xd)[0]
    return float(np.sqrt(np.mean(err ** 2)))


@pytest.mark.slow
def test_guard_costs_under_one_percent_in_free_motion(paper):
    d = paper[1]
    dep = deploy(d, 1000.0, measure_float=False)
    plain = _free_motion(Runtime(dep, guard=False), d, 6.0, 3.0)
    rt = Runtime(dep)
    guarded = _free_motion(rt, d, 6.0, 3.0)
    assert plain > 1e-3  # the scenario drives the joint
    assert abs(guarded - plain) <= 0.01 * plain  # measured: 0 (the port's energy never goes negative)
    assert rt.energy > 0


# -- the [guard] table -----------------------------------------------------------------------------------------


def test_guard_table_parsed_and_validated():
    cfg = parse_config(default_config_text() + "\n[guard]\ntorque_limit = 40\ntorque_rate_limit = [1000]\n")
    assert cfg.guard == GuardSettings((40.0,), (1000.0,), 0.5)
    assert parse_config(default_config_text()).guard == GuardSettings()
    for bad, key in (("torque_limit = -1", "guard.torque_limit"), ("period_tolerance = 0", "guard.period_tolerance"),
                     ("period_tolerance = 1.5", "guard.period_tolerance"), ("torque_limit = []", "guard.torque_limit"),
                     ("torque_rate_limit = true", "guard.torque_rate_limit"), ("limit = 3", "guard.limit")):
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            parse_config(default_config_text() + f"\n[guard]\n{bad}\n")


def test_export_cli_carries_the_guard_table(tmp_path, capsys):
    from admittance.cli import main

    cfg = tmp_path / "paper.toml"
    cfg.write_text(default_config_text() + "\n[guard]\ntorque_limit = 40\ntorque_rate_limit = 1000\n")
    assert main(["export", str(cfg), "--rate", "1000", "--out", str(tmp_path / "o"), "--format", "json"]) == 0
    g = json.loads((tmp_path / "o" / JSON_FILE).read_text())["guard"]
    assert g["torque_limit"] == {"u_min": [-40.0], "u_max": [40.0]} and g["torque_rate_limit"] == [1000.0]
    assert g["passivity_observer"]["damping_limit"] == pytest.approx(1.2 / T, rel=1e-12)  # m / T of the joint
    assert main(["export", str(cfg), "--rate", "1000", "--out", str(tmp_path / "c"), "--u-max", "30"]) == 0
    hdr = (tmp_path / "c" / HEADER).read_text()
    assert "u_max = [30] N·m" in hdr and "[1000] N·m/s * dt" in hdr  # the tighter of --u-max and torque_limit
    bad = tmp_path / "bad.toml"
    bad.write_text(default_config_text() + "\n[guard]\ntorque_limit = [1, 2]\n")
    capsys.readouterr()
    assert main(["export", str(bad), "--rate", "1000", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and "guard.torque_limit" in err and not (tmp_path / "x").exists()


@needs_cc
def test_raw_state_space_model_has_no_observer_and_compiles(paper, tmp_path):
    """The paper's plant in other state coordinates: no port map from y, so no observer; the rest of the guard runs."""
    from admittance.builders import state_space_problem

    pb = paper[1].problem
    P = pb.plant
    S = np.array([[1.0, 0.5], [-0.3, 2.0]])  # x' = S x: the velocity is no longer a state
    Si = np.linalg.inv(S)
    raw = state_space_problem(
        A=S @ P.A @ Si, B1=S @ P.B1, B2=S @ P.B2, B3=S @ P.B3, C1=P.C1 @ Si, D13=P.D13, C3=P.C3 @ Si, D31=P.D31,
        Cd=P.Cd @ Si, Ad=pb.desired.Ad, Bd=pb.desired.Bd, C1d=P.C1, Cdd=pb.desired.Cd, gamma=11.0)
    dep = deploy(design(raw, gamma=11.0), 1000.0, measure_float=False,
                 guard=GuardSettings(torque_limit=2.0, torque_rate_limit=100.0))
    assert dep.port is None and dep.wiring["y_offset"] is None and dep.input_units == ["", ""]
    files = render_c(dep)
    assert "#define ADMITTANCE_NP 0 " in files[HEADER] and "no observer" in files[HEADER]
    write_files(tmp_path, files)
    exe = _compile(tmp_path, GUARD_DRIVER, "guard")
    t = np.arange(300) * T
    rows = np.column_stack([np.full(300, T), 0.01 * np.sin(20 * t), 5.0 * np.cos(3 * t)])
    rows[100, 0] = 2 * T
    ref = Runtime(dep).run(rows[:, 1:2], rows[:, 2:3], rows[:, 0])
    assert ref.status[100] == STATUS_PERIOD and not np.any(ref.status & STATUS_PASSIVITY)
    assert np.any(ref.status & STATUS_SATURATED) and np.any(ref.status & STATUS_RATE_LIMITED)
    text = "\n".join(" ".join(f"{v:.17g}" for v in row) for row in rows)
    out = subprocess.run([str(exe)], input=text + "\n", check=True, capture_output=True, text=True).stdout
    got = np.array([[float(v) for v in line.split()] for line in out.strip().splitlines()])
    np.testing.assert_array_equal(got[:, 1].astype(int), ref.status)
    np.testing.assert_allclose(got[:, 0], ref.u[:, 0], rtol=0, atol=1e-12 * np.abs(ref.u).max())
