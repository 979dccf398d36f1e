"""Issue 24, item 4: the exported C step (through ctypes) with its run-time guard, in the loop.

* :class:`admittance.export.NativeRuntime` (the generated C compiled on the fly) equals the
  Python model :class:`admittance.export.Runtime` to 1e-12 with the guard active (period
  jitter, lost samples, a NaN input), and compiled without the guard equals it too.
* The paper joint at 1 kHz against 1e4 N·m/rad (an unstable linear loop, spectral radius
  1.0053: tests/test_runtime.py) through the C step: bounded with the guard, divergent
  without; the port gives out at most the tap's work. Free motion: the guard costs < 1 %.
* The nonlinear planar arm (pinocchio, :func:`admittance.robots.guarded.simulate_guarded`)
  against a contact of 8e4 N/m (spectral radius 1.0074 of the linearized sampled loop,
  computed here; the loop is stable below 6.7e4 N/m): bounded with the guard, divergent
  without, also with period jitter and lost samples. Free motion: the guard costs < 1 %.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from admittance.config import load_config
from admittance.exceptions import CompilerUnavailableError, InvalidInputError, MissingExtraError
from admittance.export import GuardSettings, NativeRuntime, Runtime, deploy, runtime_for
from admittance.export.native import find_compiler
from admittance.export.runtime import (
    STATUS_DAMPER_LIMIT,
    STATUS_INPUT,
    STATUS_PASSIVITY,
    STATUS_PERIOD,
    STATUS_RATE_LIMITED,
    STATUS_SATURATED,
    STATUS_START,
    status_names,
)
from admittance.synthesis import design

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
try:
    find_compiler()
    NO_CC = ""
except CompilerUnavailableError as exc:
    NO_CC = str(exc)
needs_cc = pytest.mark.skipif(bool(NO_CC), reason=NO_CC or "-")
T = 1e-3
#: The paper joint's contact [N·m/rad] (unstable at 1 kHz, tests/test_runtime.py).
CONTACT = 1e4
#: The planar arm's contact [N/m] (unstable at 1 kHz: spectral radius 1.0074).
ARM_CONTACT = 8e4


def _design(name: str):
    cfg = load_config(EXAMPLES / f"{name}.toml")
    return cfg, design(cfg.problem, gamma=cfg.problem.gamma, gamma_margin=cfg.gamma_margin)


@pytest.fixture(scope="module")
def paper():
    return _design("paper")[1]


@pytest.fixture(scope="module")
def planar():
    pytest.importorskip("pinocchio")
    cfg, d = _design("planar_arm")
    return cfg, d, deploy(d, 1000.0, measure_float=False)


def _zoh(A, B, h):
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * h, B * h
    E = sla.expm(M)
    return E[:n, :n], E[:n, n:]


def _contact_loop(rt, d, steps, *, tap=10.0, dts=None, nan_at=()):
    """The joint against a spring ``CONTACT`` at q = 0, tapped (unmeasured) for 50 ms; exact ZOH plant."""
    P = d.problem.plant
    Ac = P.A - CONTACT * P.B2 @ np.array([[1.0, 0.0]])
    Phi, Gam = _zoh(Ac, np.hstack([P.B3, P.B1[:, :1]]), T)
    x = np.zeros(2)
    rows, q, energy, work = [], np.empty(steps), np.empty(steps), 0.0
    for k in range(steps):
        dt = T if dts is None else dts[k]
        y = np.array([math.nan]) if k in nan_at else x[:1].copy()
        w2 = -CONTACT * x[:1]
        u = rt.step(y, w2, dt)
        dist = tap if k < 50 else 0.0
        x_next = Phi @ x + Gam @ np.concatenate([u, [dist]])
        work += dist * (x_next[0] - x[0])
        x = x_next
        rows.append(np.concatenate([[dt], y, w2]))
        q[k], energy[k] = x[0], rt.energy
    return np.array(rows), q, work, energy


# -- the ctypes binding ---------------------------------------------------------------------------------------


@needs_cc
def test_c_step_through_ctypes_equals_the_python_runtime(paper):
    """Every guard bit set, jitter, lost samples and a NaN: u, status and energy to 1e-12, step for step."""
    guard = GuardSettings(torque_limit=30.0, torque_rate_limit=5000.0, period_tolerance=0.25)
    dep = deploy(paper, 1000.0, measure_float=False, guard=guard)
    steps = 1200
    rng = np.random.default_rng(3)
    dts = T * (1 + 0.05 * rng.standard_normal(steps))
    dts[[300, 301, 700]] = [2 * T, 0.5 * T, 3 * T]  # a lost sample, an early one, two lost
    native = NativeRuntime(dep)
    rows, _, _, energy = _contact_loop(native, paper, steps, tap=40.0, dts=dts, nan_at=(900,))
    ref = Runtime(dep).run(rows[:, 1:2], rows[:, 2:3], rows[:, 0])
    seen = int(np.bitwise_or.reduce(ref.status))
    for bit in (STATUS_START, STATUS_INPUT, STATUS_PERIOD, STATUS_PASSIVITY, STATUS_DAMPER_LIMIT, STATUS_SATURATED,
                STATUS_RATE_LIMITED):
        assert seen & bit, f"{status_names(bit)} never active"
    native.reset()
    got = native.run(rows[:, 1:2], rows[:, 2:3], rows[:, 0])
    np.testing.assert_array_equal(got.status, ref.status)
    scale = np.abs(ref.u).max()
    assert scale == pytest.approx(30.0)  # saturated
    np.testing.assert_allclose(got.u, ref.u, rtol=0, atol=1e-12 * scale)
    escale = np.abs(ref.energy).max()
    np.testing.assert_allclose(got.energy, ref.energy, rtol=0, atol=1e-12 * escale)
    np.testing.assert_allclose(energy, ref.energy, rtol=0, atol=1e-12 * escale)  # the closed-loop run, too
    np.testing.assert_allclose(got.dissipated, ref.dissipated, rtol=0, atol=1e-12 * ref.dissipated.max())
    py = Runtime(dep)
    py.run(rows[:, 1:2], rows[:, 2:3], rows[:, 0])
    np.testing.assert_allclose(native.x, py.x, rtol=0, atol=1e-12 * np.abs(py.x).max())
    # Compiled without the guard: the linear controller with the saturation (NaN rows left out).
    ok = rows[np.isfinite(rows).all(axis=1)]
    lin = NativeRuntime(dep, guard=False).run(ok[:, 1:2], ok[:, 2:3], ok[:, 0])
    ref0 = Runtime(dep, guard=False).run(ok[:, 1:2], ok[:, 2:3], ok[:, 0])
    np.testing.assert_allclose(lin.u, ref0.u, rtol=0, atol=1e-12 * np.abs(ref0.u).max())
    assert not np.any(lin.status)
    with pytest.raises(InvalidInputError, match="expected y"):
        native.step([0.0, 1.0], [0.0])


@needs_cc
def test_native_instances_are_independent_and_the_build_is_cached(paper):
    dep = deploy(paper, 1000.0, measure_float=False)
    a, b = NativeRuntime(dep), NativeRuntime(dep)
    assert a._lib is b._lib  # one build per source
    ua = [a.step([0.0], [1.0]) for _ in range(5)]
    ub = b.step([0.0], [1.0])
    np.testing.assert_array_equal(ub, ua[0])  # b's state is its own
    assert a.status == 0 and b.status == STATUS_START
    f = NativeRuntime(dep, precision="float")
    uf = [f.step([0.0], [1.0]) for _ in range(5)]
    assert 0 < np.abs(uf[-1] - ua[-1]).max() < 1e-5 * np.abs(ua[-1]).max()  # single precision, close


def test_no_compiler_raises_with_the_reason_and_falls_back(paper, monkeypatch, tmp_path):
    from admittance.export import native

    dep = deploy(paper, 1000.0, measure_float=False)
    monkeypatch.setattr(native, "_LIBRARIES", {})  # no cached build
    monkeypatch.setenv("CC", "no-such-compiler-here")
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(CompilerUnavailableError, match="no C compiler.*no-such-compiler-here") as info:
        NativeRuntime(dep)
    assert isinstance(info.value, MissingExtraError)
    rt, backend = runtime_for(dep)
    assert isinstance(rt, Runtime) and backend.startswith("python (no C compiler")
    with pytest.raises(CompilerUnavailableError):
        runtime_for(dep, native=True)
    assert runtime_for(dep, native=False)[1] == "python"


@pytest.mark.skipif(shutil.which("false") is None, reason="no `false` program to stand in for a failing compiler")
def test_a_failing_compiler_raises_with_its_exit_status(paper, monkeypatch):
    from admittance.export import native

    dep = deploy(paper, 1000.0, measure_float=False)
    monkeypatch.setattr(native, "_LIBRARIES", {})
    monkeypatch.setenv("CC", str(shutil.which("false")))
    with pytest.raises(CompilerUnavailableError, match="failed to build.*exit 1"):
        NativeRuntime(dep)


# -- the paper joint, the C step in the loop -------------------------------------------------------------------


@pytest.mark.slow
@needs_cc
def test_c_guard_bounds_the_stiff_contact_of_the_paper_joint(paper):
    dep = deploy(paper, 1000.0, measure_float=False)
    steps = 4000
    _, q_lin, _, _ = _contact_loop(NativeRuntime(dep, guard=False), paper, steps)
    _, q_g, work, energy = _contact_loop(NativeRuntime(dep), paper, steps)
    assert np.abs(q_lin[-500:]).max() > 1e6 * np.abs(q_lin[:100]).max()  # measured: grows 1.2e9-fold
    assert np.abs(q_g[-500:]).max() < 1e-3 * np.abs(q_g[:100]).max()  # measured: 1e-11 of the tap's peak
    assert work > 0 and energy.min() >= -work  # measured: E_min = -5.1e-4 J, work 1.6e-3 J
    assert abs(energy[-1]) <= 1e-6 * work


@pytest.mark.slow
@needs_cc
def test_c_guard_costs_under_one_percent_in_free_motion_of_the_paper_joint(paper):
    """Section IV's push and its disturbance from 3 s: RMS velocity error with and without the guard."""
    dep = deploy(paper, 1000.0, measure_float=False)
    P, Dm = paper.problem.plant, paper.problem.desired
    Phi, Gam = _zoh(P.A, np.hstack([P.B3, P.B2, P.B1[:, :1]]), T)
    PhiD, GamD = _zoh(Dm.Ad, Dm.Bd, T)

    def rms(rt):
        x, xd, err = np.zeros(2), np.zeros(2), []
        for k in range(6000):
            t = k * T
            tau = 4.0 * math.sin(math.pi * t)
            dist = 20 * math.sin(x[0]) - 60.0 + (90.0 if (t % 0.6) < 0.3 else 0.0) if t >= 3.0 else 0.0
            u = rt.step(x[:1], [tau])
            x = Phi @ x + Gam @ np.array([u[0], tau, dist])
            xd = PhiD @ xd + GamD @ np.array([tau])
            err.append(x[1] - (Dm.Cd @ xd)[0])
        return float(np.sqrt(np.mean(np.square(err))))

    plain, guarded = rms(NativeRuntime(dep, guard=False)), rms(NativeRuntime(dep))
    assert plain > 1e-3
    assert abs(guarded - plain) <= 0.01 * plain  # measured: 0 (the port's energy never goes negative)


# -- the nonlinear robot ---------------------------------------------------------------------------------------


@pytest.mark.slow
def test_the_arm_contact_is_unstable_for_the_linear_sampled_loop(planar):
    """Reference for the next test: the linearized sampled loop's spectral radius against the contact."""
    import re

    from admittance._lti import SS
    from admittance.envelope.box import Deployment
    from admittance.envelope.loop import spectral_radius

    cfg, _, dep = planar
    K = SS(dep.A, dep.B, dep.C, dep.D)
    # The deployed gains are a point of the non-unique optimal set of (14), so the radius depends on the CPU's
    # kernels: measured 1.007434 (Haswell), 1.007341 (Sandybridge), 1.007190 (Prescott); the README says so (4
    # decimals: each end to half its last digit).
    prose = " ".join((EXAMPLES.parent / "README.md").read_text(encoding="utf-8").split())
    rho, rho_p = re.search(r"\| planar arm \| 8e4 N/m contact \(([0-9.]+), ([0-9.]+) under `OPENBLAS_CORETYPE=Prescott`;",
                           prose).groups()
    radius = spectral_radius(cfg.problem, K, Deployment(1000.0), stiffness=ARM_CONTACT)
    assert radius > 1.0 and float(rho_p) - 5e-5 <= radius <= float(rho) + 5e-5, (rho, rho_p, radius)
    assert spectral_radius(cfg.problem, K, Deployment(1000.0), stiffness=5e4) < 1.0


@pytest.mark.slow
def test_guard_keeps_the_nonlinear_arm_bounded_on_a_stiff_contact(planar):
    """Jitter of 5 % and 1 % lost samples: guarded bounded and decaying, unguarded diverges."""
    from admittance.robots.guarded import GuardedScenario, PortEnvironment, guarded_controllers, simulate_guarded

    cfg, _, dep = planar
    ctrls, backend = guarded_controllers(dep)
    sc = GuardedScenario(duration=1.5, environment=PortEnvironment(stiffness=ARM_CONTACT), tap=5.0, jitter=0.05,
                         lost=0.01, seed=1)
    runs = simulate_guarded(cfg.problem, ctrls, sc, backend=backend)
    g, u = runs["guarded"].metrics, runs["unguarded"].metrics
    assert u["diverged"] and u["max_joint_excursion"] > 1.0  # measured: 1 rad after 0.91 s
    assert not g["diverged"] and g["lost_calls"] > 0 and g["held_calls"] >= g["lost_calls"]
    assert g["passivity_calls"] > 0
    assert g["max_port_excursion"] < 1e-3  # measured: 2.6e-4 m
    assert g["final_port_excursion"] < 0.6 * g["max_port_excursion"]  # measured: 5.6e-5 m in the last 0.15 s
    assert np.all(np.diff(runs["guarded"].time) > 0)


@pytest.mark.slow
def test_guard_costs_under_one_percent_in_free_motion_of_the_arm(planar):
    from admittance.robots.guarded import GuardedScenario, guarded_controllers, simulate_guarded

    cfg, _, dep = planar
    ctrls, backend = guarded_controllers(dep)
    runs = simulate_guarded(cfg.problem, ctrls, GuardedScenario(duration=2.0, force_amplitude=5.0, jitter=0.05),
                            backend=backend)
    g, u = runs["guarded"].metrics, runs["unguarded"].metrics
    assert u["rms_position_error"] > 1e-3  # the push moves the tool
    for key in ("rms_position_error", "rms_velocity_error"):
        assert abs(g[key] - u[key]) <= 0.01 * u[key]  # measured: 0 (the port's energy never goes negative)
    assert g["passivity_calls"] == 0 and g["min_energy"] >= 0


def test_scenario_spec_and_validation():
    from admittance.robots.guarded import GuardedScenario, PortEnvironment, parse_scenario_spec

    sc = parse_scenario_spec("person=0.5,5,100; push=3 frequency=1 jitter=0.05 lost=0.01 seed=4 duration=1", 500.0)
    assert sc.environment == PortEnvironment(0.5, 5.0, 100.0) and sc.rate == 500.0
    assert (sc.force_amplitude, sc.force_frequency, sc.jitter, sc.lost, sc.seed, sc.duration) == (3, 1, 0.05, 0.01, 4, 1)
    assert parse_scenario_spec("free", 1000.0) == GuardedScenario()
    for bad, match in (("contact", "key=value"), ("stiff=3", "key=value"), ("contact=abc", "number"),
                       ("person=1,2", "M,B,K"), ("seed=1.5", "integer"), ("jitter=0.9", "jitter"),
                       ("lost=1", "lost"), ("contact=-1", "stiffness"), ("tap=1,2", "one number")):
        with pytest.raises(InvalidInputError, match=match):
            parse_scenario_spec(bad, 1000.0)


def test_simulate_guarded_refuses_a_problem_without_a_robot(paper):
    from admittance.robots.guarded import simulate_guarded

    pytest.importorskip("pinocchio")
    rt = Runtime(deploy(paper, 1000.0, measure_float=False))
    with pytest.raises(InvalidInputError, match="no robot model"):
        simulate_guarded(paper.problem, {"guarded": rt})
    with pytest.raises(InvalidInputError, match="no controller"):
        simulate_guarded(paper.problem, {})


def test_simulate_guarded_cli_refuses_a_model_without_a_robot(capsys):
    from admittance.cli import main

    assert main(["simulate", "--guarded", "push=5"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and "URDF robot" in err


@pytest.mark.slow
def test_simulate_guarded_cli_on_the_planar_arm(capsys):
    import json

    from admittance.cli import main

    pytest.importorskip("pinocchio")
    cfg = str(EXAMPLES / "planar_arm.toml")
    assert main(["simulate", cfg, "--guarded", "contact=8e4 tap=5 lost=0.01", "--duration", "0.3", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["backend"] == ("python" if NO_CC else "c")
    assert report["scenario"]["environment"]["stiffness"] == ARM_CONTACT and report["scenario"]["duration"] == 0.3
    g, u = report["controllers"]["guarded"], report["controllers"]["unguarded"]
    assert g["passivity_calls"] > 0 and u["passivity_calls"] == 0 and g["calls"] + g["lost_calls"] == 300
    assert main(["simulate", cfg, "--guarded", "contact=abc"]) == 2
    assert "contact must be a number" in capsys.readouterr().err


def test_readme_states_the_linear_limits_of_the_paper_joint(paper):
    """The README's guard table: the contact's spectral radius and the stability limits it quotes."""
    import re

    from admittance._lti import SS
    from admittance.envelope.box import Deployment
    from admittance.envelope.loop import spectral_radius
    from admittance.envelope.zwidth import stability_limit

    prose = " ".join((EXAMPLES.parent / "README.md").read_text(encoding="utf-8").split())
    rho, limit = re.search(r"\| paper joint \| 1e4 N·m/rad contact \(([0-9.]+); stable below ([0-9]+)\)", prose).groups()
    inertia, rho_limb, below = re.search(r"a rigid limb of ([0-9.]+) kg·m² \(spectral radius ([0-9.]+); the loop is "
                                         r"stable below ([0-9.]+)\)", prose).groups()
    dep = deploy(paper, 1000.0, measure_float=False)
    K, at = SS(dep.A, dep.B, dep.C, dep.D), Deployment(1000.0)
    pb = paper.problem
    assert f"{spectral_radius(pb, K, at, stiffness=CONTACT):.4f}" == rho
    assert f"{stability_limit(pb, K, at, 'stiffness', 1e5):.0f}" == limit
    assert f"{spectral_radius(pb, K, at, mass=float(inertia)):.3f}" == rho_limb
    assert f"{stability_limit(pb, K, at, 'mass', 10.0):.3f}" == below


@pytest.mark.slow
def test_the_port_models_cross_the_linear_stability_limits(planar):
    """Unguarded, the nonlinear arm is stable or not where the linearized sampled loop says.

    envelope.loop (its own interconnection) puts the limits at 0.0283 kg and 6.71e4 N/m: a hand of
    0.02 kg and a 5e4 N/m contact decay, a hand of 0.035 kg (spectral radius 1.133) diverges. This
    checks the limb model (the rigid mass, the force sample's late reaction) and the contact.
    """
    from admittance.robots.guarded import GuardedScenario, PortEnvironment, guarded_controllers, simulate_guarded

    cfg, _, dep = planar
    ctrls, backend = guarded_controllers(dep)
    lin = {"unguarded": ctrls["unguarded"]}
    for env, diverges in ((PortEnvironment(mass=0.02), False), (PortEnvironment(stiffness=5e4), False),
                          (PortEnvironment(mass=0.035), True)):
        m = simulate_guarded(cfg.problem, lin, GuardedScenario(duration=1.0, environment=env, tap=2.0),
                             backend=backend)["unguarded"].metrics
        assert m["diverged"] is diverges, env
        if not diverges:
            assert m["final_port_excursion"] < 0.2 * m["max_port_excursion"], env
