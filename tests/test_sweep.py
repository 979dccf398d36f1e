"""Sweeps: cases and their validation, the perturbed plant, the fixed-design figures checked against
independent computations, the loop coupled with an environment, and the execution (local pool against a
Dask LocalCluster row for row, resume after SIGKILL). Design mode and URDF pose sweeps: test_sweep_design.py;
sweeps under abuse: test_sweep_abuse.py."""

import csv
import json
import math
import os
import signal
import subprocess
import time

import numpy as np
import pytest

from _problems import ADMITTANCE, EXAMPLES
from admittance.cli import main
from admittance.examples import paper
from admittance.sweep import (
    CaseError,
    Environment,
    FixedDesign,
    PlantFamily,
    SweepSettings,
    evaluate_case,
    grid_cases,
    parse_axis,
    random_cases,
    read_cases,
    run_sweep,
)
from admittance.sweep.evaluate import coupled_loop, coupled_poles, port_position, sampled_coupled_loop
from admittance.sweep.table import read_rows


@pytest.fixture(scope="module")
def nominal():
    from admittance.synthesis import design

    d = design(paper())
    return d, FixedDesign.from_design(d), PlantFamily(paper())


# ---------------------------------------------------------------------------
# Cases
# ---------------------------------------------------------------------------

def test_grid_order_ids_and_neighbours():
    cs = grid_cases({"payload": [-1.0, 0.0, 1.0], "damping_scale": [0.5, 1.5]})
    assert [c.case_id for c in cs.cases] == [f"c{i:05d}" for i in range(6)]
    assert cs.cases[3].params == {"payload": 0.0, "damping_scale": 1.5} and cs.cases[3].grid_index == (1, 1)
    nb = cs.neighbours()
    # the middle payload has neighbours on both sides along payload and one along damping_scale
    assert sorted((n, a, s) for n, a, s in nb["c00002"]) == [("c00000", "payload", -1), ("c00003", "damping_scale", 1),
                                                             ("c00004", "payload", 1)]


def test_random_cases_are_seeded_and_in_range():
    a = random_cases({"payload": (-1.0, 1.0), "rate": (200.0, 2000.0, "log"), "noise": [0.01, 0.02]}, 50, seed=3)
    b = random_cases({"payload": (-1.0, 1.0), "rate": (200.0, 2000.0, "log"), "noise": [0.01, 0.02]}, 50, seed=3)
    c = random_cases({"payload": (-1.0, 1.0), "rate": (200.0, 2000.0, "log"), "noise": [0.01, 0.02]}, 50, seed=4)
    assert a.fingerprint() == b.fingerprint() != c.fingerprint()
    p = np.array([x.params["payload"] for x in a.cases])
    r = np.array([x.params["rate"] for x in a.cases])
    assert p.min() >= -1 and p.max() <= 1 and r.min() >= 200 and r.max() <= 2000
    assert {x.params["noise"] for x in a.cases} == {0.01, 0.02}


def test_parse_axis_forms():
    assert parse_axis("rate=200,1000") == ("rate", [200.0, 1000.0])
    name, vals = parse_axis("rate=100:10000:3:log")
    assert name == "rate" and np.allclose(vals, [100, 1000, 10000], rtol=1e-12)
    assert parse_axis("payload=-1:1", random=True) == ("payload", (-1.0, 1.0))


def test_cases_files_csv_and_toml(tmp_path):
    f = tmp_path / "c.csv"
    f.write_text("# payload and friction\ncase_id,payload,damping_scale\nlight,-0.5,1.0\nheavy,2.0,0.5\n")
    cs = read_cases(f)
    assert [c.case_id for c in cs.cases] == ["light", "heavy"] and cs.cases[1].params == {"payload": 2.0,
                                                                                         "damping_scale": 0.5}
    t = tmp_path / "c.toml"
    t.write_text("[settings]\nlever = 0.5\n[grid]\npayload = {start = 0.0, stop = 2.0, num = 3}\nrate = [200, 1000]\n")
    cs = read_cases(t)
    assert len(cs) == 6 and cs.kind == "grid" and cs.settings.lever == (0.5,)
    t.write_text("[[case]]\npayload = 1.0\n[[case]]\nenv_stiffness = 1e4\nenv_mass = 2.0\n")
    cs = read_cases(t)
    assert cs.parameters == ("payload", "env_stiffness", "env_mass")


@pytest.mark.parametrize("name, text, match", [
    ("a.csv", "payload,dampng_scale\n1,1\n", "did you mean 'damping_scale'"),
    ("a.csv", "payload\nheavy\n", "payload must be a number"),
    ("a.csv", "payload,rate\n1,0\n", "rate must be positive"),
    ("a.csv", "payload,rate\n1\n", "1 fields but the header has 2"),
    ("a.csv", "case_id,payload\nx,1\nx,2\n", "used twice"),
    ("a.csv", "payload\nnan\n", "must be finite"),
    ("a.csv", "env_stiffness\n-5\n", "must be >= 0"),
    ("a.csv", "", "empty"),
    ("a.toml", "[grid]\npayload = [1, 2]\n[random]\nsamples = 3\n", "exactly one of"),
    ("a.toml", "[grdi]\npayload = [1, 2]\n", "did you mean 'grid'"),
    ("a.toml", "[grid]\npayload = [1, 1]\n", "repeats a value"),
    ("a.toml", "[grid\n", "TOML syntax error"),
    ("a.toml", "[settings]\nlever = -1\n[grid]\npayload = [1]\n", "lever"),
    ("a.json", "{}", "unknown format"),
])
def test_bad_cases_file_is_one_error_line_before_any_work(tmp_path, capsys, name, text, match):
    f = tmp_path / name
    f.write_text(text)
    out = tmp_path / "out"
    code = main(["sweep", "--cases", str(f), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith("error: ") and err.count("\n") == 1 and match in err, err
    assert not out.exists()


@pytest.mark.parametrize("args, match", [
    (["--grid", "payload=-200"], "not positive definite"),  # a negative payload heavier than the arm
    (["--grid", "payload=1", "--mode", "optimize"], "--mode must be evaluate or design"),
    (["--grid", "payload=1", "--workers", "0"], "workers must be a positive integer"),
    (["--grid", "payload=1:2"], "lo:hi:num"),
    (["--grid", "payload=1", "--heatmap", "payload,rate"], "heat map"),
    (["--grid", "payload=1", "--design", "missing.json"], "design file not found"),
    ([], "no cases"),
    (["--grid", "payload=1", "--scheduler", "tcp://127.0.0.1:9"], "cannot connect to the Dask scheduler"),
    # issue 21: options that would be ignored, and grids too large to start
    (["--grid", "payload=1", "--workers", "2", "--scheduler", "tcp://127.0.0.1:9"],
     "--workers sets the local worker processes; with --scheduler the cluster's workers run the cases"),
    (["--grid", "payload=-1:1:1000", "--grid", "damping_scale=0.5:1.5:1000"],
     "the grid has 1,000,000 cases (1000 x 1000); a sweep takes at most 100,000"),
    (["--grid", "payload=-1:1:100000000"], "100,000,000 points; a sweep takes at most 100,000 cases"),
    (["--grid", "payload=-1:1", "--random", "1000000"], "1,000,000 random samples; a sweep takes at most 100,000"),
])
def test_bad_parameters_are_one_error_line(tmp_path, capsys, args, match):
    out = tmp_path / "out"
    code = main(["sweep", *args, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: ") and err.count("\n") == 1 and match in err, err
    assert not (out / "results.csv").exists()


# ---------------------------------------------------------------------------
# The perturbed plant
# ---------------------------------------------------------------------------

def test_family_rebuilds_nominal_and_applies_perturbations():
    fam = PlantFamily(paper(), SweepSettings(lever=(0.4,), pose=(0.3,)))
    P0 = paper().plant
    for name, mat in P0.matrices().items():
        assert np.array_equal(fam.problem({}).plant.matrices()[name], mat)
    m, b, k = 1.2, 7.232, 10.0
    p = fam.problem({"payload": 2.0, "damping_scale": 0.5, "inertia_scale": 1.1, "noise": 0.05})
    mech = p.metadata["mechanics"]
    # one joint: the payload adds m l^2 and m g l cos(pose)
    assert mech["inertia"][0, 0] == pytest.approx(1.1 * m + 2.0 * 0.4 ** 2, rel=1e-14)
    assert mech["stiffness"][0, 0] == pytest.approx(k + 2.0 * 9.81 * 0.4 * math.cos(0.3), rel=1e-14)
    assert mech["damping"][0, 0] == pytest.approx(0.5 * b, rel=1e-14)
    assert p.plant.D31[0, 1] == 0.05
    with pytest.raises(CaseError, match="not positive definite"):
        fam.problem({"payload": -20.0})


def test_payload_terms_match_finite_differences_of_a_planar_arm():
    # Independent reference: tool position and potential of a 3-link planar arm, differentiated numerically.
    from admittance.builders import planar_payload_terms as _payload_terms

    lever, pose, g = np.array([0.5, 0.4, 0.2]), np.array([0.3, -0.7, 1.1]), 9.81

    def tool(q):
        phi = np.cumsum(q)
        return np.array([np.sum(lever * np.sin(phi)), -np.sum(lever * np.cos(phi))])

    h = 1e-6
    J = np.column_stack([(tool(pose + h * e) - tool(pose - h * e)) / (2 * h) for e in np.eye(3)])
    V = lambda q: g * tool(q)[1]  # noqa: E731 - potential of a unit mass
    h = 1e-4  # second differences: rounding ~ eps / h^2, truncation ~ h^2
    H = np.array([[(V(pose + h * (a + b)) - V(pose + h * (a - b)) - V(pose - h * (a - b)) + V(pose - h * (a + b)))
                   / (4 * h * h) for b in np.eye(3)] for a in np.eye(3)])
    Mi, Kg = _payload_terms(lever, pose, g)
    np.testing.assert_allclose(Mi, J.T @ J, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(Kg, H, rtol=1e-6, atol=1e-6)


# ---------------------------------------------------------------------------
# Fixed design on a perturbed plant
# ---------------------------------------------------------------------------

def test_nominal_case_reproduces_the_design_certificate(nominal):
    from admittance.sampled import sampled_passivity

    d, fixed, fam = nominal
    row = evaluate_case(fixed, fam, {}, rate=1000.0)
    assert row["stable"] and row["passive"] and row["robust"]
    assert row["hinf_z1w1"] == pytest.approx(d.robust.hinf_z1w1, rel=1e-8)
    assert row["hinf_z1w2"] == pytest.approx(d.feedforward.hinf_z1w2, rel=1e-8)
    sp = sampled_passivity(d.problem, d.sampled_controller(1000.0), 1000.0)
    assert row["sampled_passive"] == sp.passive and row["sampled_margin"] == pytest.approx(sp.margin, abs=1e-12)
    # the slowest closed-loop pole is the desired model's (-2.149), inside the controller
    assert row["stability_margin"] == pytest.approx(-np.linalg.eigvals(paper().desired.Ad).real.max(), rel=1e-9)


def _tz2w2_direct(problem, fixed, w):
    """T_z2w2(jw) of plant and controller solved frequency by frequency (no state-space interconnection)."""
    P = problem.plant
    K = fixed.controller()
    s = 1j * w
    Kf = K.C @ np.linalg.solve(s * np.eye(K.A.shape[0]) - K.A, K.B) + K.D
    Ky, Kw = Kf[:, :P.p], Kf[:, P.p:]
    X = np.linalg.solve(s * np.eye(P.n) - P.A, np.eye(P.n))
    # x = X (B2 w2 + B3 (Ky C3 x + Kw w2))  =>  (I - X B3 Ky C3) x = X (B2 + B3 Kw) w2
    x = np.linalg.solve(np.eye(P.n) - X @ P.B3 @ Ky @ P.C3, X @ (P.B2 + P.B3 @ Kw))
    return P.Cd @ x


@pytest.mark.slow
@pytest.mark.parametrize("params", [{"payload": 2.0, "damping_scale": 0.5}, {"payload": -1.0, "damping_scale": 1.5}])
def test_perturbed_passivity_against_a_dense_frequency_grid(nominal, params):
    d, fixed, fam = nominal
    row = evaluate_case(fixed, fam, params, rate=1000.0)
    problem = fam.problem(params)
    ws = np.unique(np.concatenate([np.logspace(-3, 4, 3000),
                                   [row["passivity_frequency"]] if math.isfinite(row["passivity_frequency"]) else []]))
    he = np.array([np.linalg.eigvalsh(T + T.conj().T).min() for T in (_tz2w2_direct(problem, fixed, w) for w in ws)])
    # the exact margin is a lower bound of every grid value and is attained where reported
    assert he.min() >= row["passivity_margin"] - 1e-9 * max(1.0, abs(row["passivity_margin"]))
    if row["passive"]:
        assert he.min() > -1e-9
    else:
        assert he.min() < 0 and he.min() == pytest.approx(row["passivity_margin"], rel=1e-6)


def test_heavy_payload_with_low_friction_breaks_passivity_and_the_verdict_is_tight(nominal):
    d, fixed, fam = nominal
    bad = evaluate_case(fixed, fam, {"payload": 2.0, "damping_scale": 0.5}, rate=1000.0)
    good = evaluate_case(fixed, fam, {"payload": 2.0, "damping_scale": 1.0}, rate=1000.0)
    assert bad["stable"] and not bad["passive"] and bad["passivity_margin"] < -1e-4
    assert good["passive"]


# ---------------------------------------------------------------------------
# The loop coupled with the person / environment
# ---------------------------------------------------------------------------

def _coupled_via_closed_loop(problem, K, env):
    """Second derivation: close T_z2w2 of the robot's loop (w2 -> z2) with w2 = -(Mh s + Bh + Kh/s) z2."""
    from admittance.closedloop import closed_loop

    P = problem.plant
    G = closed_loop(problem, K)
    n = P.n
    keep = np.r_[0:n, 2 * n:G.A.shape[0]]
    A = G.A[np.ix_(keep, keep)]
    Bw = G.B[keep][:, P.q1:]
    Cz = G.C[P.q3:, keep]
    Cp = np.hstack([port_position(problem), np.zeros((P.q2, A.shape[0] - n))])
    E = np.eye(P.q2) + env.mass @ Cz @ Bw
    W = -np.linalg.solve(E, env.mass @ Cz @ A + env.damping @ Cz + env.stiffness @ Cp)
    return A + Bw @ W


@pytest.mark.parametrize("mass, damping, stiffness", [(0.0, 0.0, 0.0), (2.0, 0.0, 0.0), (0.0, 50.0, 0.0),
                                                      (0.5, 5.0, 1e4), (0.0, 0.0, 300.0)])
def test_two_derivations_of_the_coupled_loop_agree(nominal, mass, damping, stiffness):
    d, fixed, fam = nominal
    problem = fam.problem({"payload": 0.5})
    env = Environment.from_params({"env_mass": mass, "env_damping": damping, "env_stiffness": stiffness}, 1)
    a = np.sort_complex(np.linalg.eigvals(coupled_loop(problem, fixed.controller(), env)))
    b = np.sort_complex(np.linalg.eigvals(_coupled_via_closed_loop(problem, fixed.controller(), env)))
    np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-7)


def test_nominal_loop_is_stable_with_every_passive_environment(nominal):
    # Passivity is what makes this hold: the nominal T_z2w2 is passive, every m s + b + k/s is.
    d, fixed, fam = nominal
    problem = paper()
    K = fixed.controller()
    worst = -math.inf
    for m in (0.0, 0.1, 1.0, 10.0, 100.0):
        for b in (0.0, 1.0, 30.0, 1e3):
            for k in (0.0, 1.0, 100.0, 1e3, 1e4):
                env = Environment.from_params({"env_mass": m, "env_damping": b, "env_stiffness": k}, 1)
                lam = np.linalg.eigvals(coupled_loop(problem, K, env))
                worst = max(worst, lam.real.max())
                assert lam.real.max() < 0, (m, b, k, lam.real.max())
    assert worst < -1e-3


def test_sampled_coupled_loop_without_environment_is_the_sampled_admittance_loop(nominal):
    from admittance.sampled import sampled_admittance

    d, fixed, fam = nominal
    problem = fam.problem({"damping_scale": 0.7})
    Kd = fixed.sampled(500.0)
    from admittance.simulation import Sampled

    Phi = sampled_admittance(problem, Sampled(Kd, 1 / 500.0), 500.0).A
    mine = sampled_coupled_loop(problem, Kd, Environment.from_params({}, 1), 500.0)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(mine)), np.sort_complex(np.linalg.eigvals(Phi)),
                               rtol=1e-10, atol=1e-12)


def test_sampled_coupling_converges_to_continuous_and_a_stiff_contact_breaks_slow_sampling(nominal):
    d, fixed, fam = nominal
    problem = paper()
    env = Environment.from_params({"env_mass": 0.1, "env_damping": 2.0, "env_stiffness": 1e4}, 1)
    fast = coupled_poles(problem, fixed.controller(), fixed.sampled(50000.0), env, 50000.0)
    mid = coupled_poles(problem, fixed.controller(), fixed.sampled(5000.0), env, 5000.0)
    assert fast.stable and fast.sampled_stable
    err = [abs(c.sampled_slowest_pole - c.slowest_pole) for c in (mid, fast)]
    assert err[1] < 0.2 * err[0] and err[1] < 2e-2 * abs(fast.slowest_pole)  # first order in the period
    slow = coupled_poles(problem, fixed.controller(), fixed.sampled(200.0), env, 200.0)
    assert slow.stable and not slow.sampled_stable and slow.sampled_slowest_pole > 0


def test_sampled_force_feedforward_limits_the_human_mass(nominal):
    # With a mass m_h on the port the force sample sees the held u one step late: u[k] ~ -Fw2 m_h/(m + m_h) u[k-1].
    # The design feeds the force forward with Fw2 ~ m/m_d - 1 = 4, so the sampled loop diverges at any rate
    # once m_h > m / (Fw2 - 1) ~ 0.4, although the continuous loop is stable (passivity).
    d, fixed, fam = nominal
    problem = paper()
    fw2 = float(d.feedforward.Fw2[0, 0])
    threshold = 1.2 / (fw2 - 1)
    for mh, expect in ((0.9 * threshold, True), (1.1 * threshold, False)):
        env = Environment.from_params({"env_mass": mh}, 1)
        for rate in (2000.0, 20000.0):
            cp = coupled_poles(problem, fixed.controller(), fixed.sampled(rate), env, rate)
            assert cp.stable and cp.sampled_stable is expect, (mh, rate, cp)


# ---------------------------------------------------------------------------
# Execution
# ---------------------------------------------------------------------------

def _strip(rows):
    return [{k: v for k, v in r.items() if k != "wall_time"} for r in rows]


@pytest.mark.slow
def test_local_and_dask_localcluster_give_identical_rows(tmp_path):
    distributed = pytest.importorskip("distributed")
    cs = grid_cases({"payload": [-1.0, 2.0], "damping_scale": [0.5, 1.0], "rate": [200.0, 2000.0],
                     "env_stiffness": [0.0, 1e4]})
    local = run_sweep(None, cs, out=tmp_path / "local", workers=2, batch=3, figures=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        dask = run_sweep(None, cs, out=tmp_path / "dask", scheduler=cluster.scheduler_address, batch=3,
                         figures=False)
    assert len(local.rows) == len(dask.rows) == 16
    assert _strip(local.rows) == _strip(dask.rows)  # every figure, bit for bit
    assert not any(r["error"] for r in local.rows)


def test_the_backend_is_picked_by_name_from_the_table_and_closed_however_the_run_ends(monkeypatch, tmp_path):
    # the run sees only the Backend interface: one registered under "local" runs every task, here in this process
    from admittance.sweep import execute
    from admittance.sweep.backend import Backend
    from admittance.sweep.options import Mode

    calls = []

    class InProcess(Backend):
        fail = False

        @classmethod
        def from_options(cls, options):
            calls.append(("from_options", options.backend, options.workers, options.mode, options.batch))
            return cls()

        def prepare(self):
            calls.append("prepare")

        def open(self):
            calls.append("open")

        def map(self, fn, argsets, done, *, then=None):
            calls.append(("map", fn.__name__, len(argsets)))
            if InProcess.fail:
                raise RuntimeError("the cluster went away")
            for i, args in enumerate(argsets):
                done(i, fn(*args))

        def close(self, cancel=False):
            calls.append(("close", cancel))

    monkeypatch.setitem(execute.BACKENDS, "local", InProcess)
    cs = grid_cases({"payload": [0.0, 1.0, 2.0]})
    res = run_sweep(None, cs, out=tmp_path / "a", workers=1, batch=2, figures=False)
    assert calls == [("from_options", "local", 1, Mode.EVALUATE, 2), "prepare", "open", ("map", "run_batch", 2),
                     ("close", False)]
    assert [r["payload"] for r in res.rows] == [0.0, 1.0, 2.0] and not any(r["error"] for r in res.rows)
    calls.clear()
    InProcess.fail = True
    with pytest.raises(RuntimeError, match="the cluster went away"):
        run_sweep(None, cs, out=tmp_path / "b", workers=1, figures=False)
    assert calls[-2:] == [("map", "run_batch", 1), ("close", True)]  # closed without waiting


def test_the_cross_check_mode_is_no_mode_of_a_user_sweep(tmp_path):
    from admittance.exceptions import InvalidInputError
    from admittance.sweep.options import DEFAULT_BATCH, Mode

    cs = grid_cases({"payload": [0.0]})
    for mode in ("cross", Mode.CROSS, "Evaluate", None):
        with pytest.raises(InvalidInputError, match="mode must be 'evaluate' or 'design'"):
            run_sweep(None, cs, mode=mode, out=tmp_path / "o")
    assert not (tmp_path / "o").exists()
    assert DEFAULT_BATCH["evaluate"] == 20 and DEFAULT_BATCH[Mode.DESIGN] == 1  # the names still index the table


@pytest.mark.slow
def test_resume_after_sigkill_loses_no_case_and_repeats_none(tmp_path):
    out = tmp_path / "s"
    # 30 cases of ~10 ms each, killed after the first rows (the workers are ready at once: rows come fast)
    args = [ADMITTANCE, "sweep", "--grid", "payload=-1:2:6", "--grid", "damping_scale=0.5:1.5:5", "--workers", "1",
            "--batch", "1", "--out", str(out)]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, start_new_session=True)
    results = out / "results.csv"
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline:
            if results.exists() and results.read_text().count("\n") >= 1 + 2:
                break
            if proc.poll() is not None:
                pytest.fail(f"the sweep ended before it was killed: {proc.stderr.read().decode()}")
            time.sleep(0.005)
        else:
            pytest.fail("the sweep wrote no rows in 300 s")
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its worker processes
    finally:
        proc.wait(timeout=60)
    before = [r["case_id"] for r in read_rows(results)]
    assert 2 <= len(before) < 30
    code = subprocess.run(args + ["--resume"], capture_output=True, text=True, env=env, timeout=600)
    assert code.returncode == 0, code.stderr
    rows = read_rows(results)
    ids = [r["case_id"] for r in rows]
    assert sorted(ids) == [f"c{i:05d}" for i in range(30)]  # none lost, none twice
    assert ids[:len(before)] == before  # the rows written before the kill were kept as they were
    # a fresh run of the same sweep gives the same figures
    fresh = run_sweep(None, grid_cases({"payload": list(np.linspace(-1, 2, 6)),
                                        "damping_scale": list(np.linspace(0.5, 1.5, 5))}),
                      out=tmp_path / "fresh", workers=1, figures=False)
    key = lambda r: r["case_id"]  # noqa: E731
    assert _strip(sorted(rows, key=key)) == _strip(sorted(fresh.rows, key=key))


@pytest.mark.slow
def test_random_cases_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["sweep", "--grid", "payload=-1:1", "--grid", "rate=200:2000:log", "--random", "3", "--seed", "7",
                 "--workers", "1", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    rows = read_rows(out / "results.csv")
    assert summary["cases"] == 3 and len(rows) == 3 and "grid_index" not in rows[0]
    expected = random_cases({"payload": (-1.0, 1.0), "rate": (200.0, 2000.0, "log")}, 3, seed=7)
    assert [r["rate"] for r in sorted(rows, key=lambda r: r["case_id"])] == [c.params["rate"] for c in expected.cases]


@pytest.mark.slow
def test_resume_refuses_another_sweep_and_a_rerun_needs_resume(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["sweep", "--grid", "payload=0,1", "--workers", "1", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["sweep", "--grid", "payload=0,1", "--workers", "1", "--out", str(out)]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main(["sweep", "--grid", "payload=0,2", "--workers", "1", "--out", str(out), "--resume"]) == 2
    assert "another sweep" in capsys.readouterr().err
    assert main(["sweep", "--grid", "payload=0,1", "--workers", "1", "--out", str(out), "--resume", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["cases"] == 2 and summary["fractions"]["passive"] == 1.0


@pytest.mark.slow
def test_saved_design_is_evaluated_like_the_nominal_one(tmp_path, capsys):
    saved = tmp_path / "d.json"
    assert main(["design", "--save", str(saved), "--json"]) == 0
    capsys.readouterr()
    grid = ["--grid", "payload=0,2", "--grid", "damping_scale=0.5", "--workers", "1"]
    assert main(["sweep", *grid, "--design", str(saved), "--out", str(tmp_path / "a"), "--json"]) == 0
    a = json.loads(capsys.readouterr().out)
    assert main(["sweep", *grid, "--out", str(tmp_path / "b"), "--json"]) == 0
    b = json.loads(capsys.readouterr().out)
    assert a["counts"] == b["counts"] and a["counts"]["passive"] == 1  # payload 2 with half the friction is not
    ra = read_rows(tmp_path / "a" / "results.csv")
    rb = read_rows(tmp_path / "b" / "results.csv")
    for x, y in zip(sorted(ra, key=lambda r: r["case_id"]), sorted(rb, key=lambda r: r["case_id"])):
        assert x["hinf_z1w1"] == pytest.approx(y["hinf_z1w1"], rel=1e-9)


@pytest.mark.slow
def test_summary_files_and_figures(tmp_path):
    cs = grid_cases({"payload": [-1.0, 0.0, 2.0], "damping_scale": [0.5, 1.0]})
    res = run_sweep(None, cs, out=tmp_path / "o", workers=1)
    names = {p.name for p in res.files}
    assert {"sweep.json", "results.csv", "summary.json", "passivity_map.png", "histograms.png"} <= names
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["worst"]["params"] == {"payload": 2.0, "damping_scale": 0.5}
    assert s["ranges_alone"]["passive"]["payload"] == {"lo": -1.0, "hi": 2.0, "all": True, "nominal": 0.0,
                                                       "others": {"damping_scale": 1.0}}
    assert s["ranges"]["passive"]["payload"]["hi"] == 0.0  # at payload 2 some friction value fails
    with open(tmp_path / "o" / "results.csv") as fh:
        header = next(csv.reader(fh))
    assert header[:4] == ["case_id", "grid_index", "payload", "damping_scale"] and header[-2:] == ["wall_time", "error"]


@pytest.mark.slow
def test_simulate_adds_the_time_domain_metrics_of_simulate(tmp_path, nominal):
    from admittance.simulation import Sampled, Scenario, simulate

    d, fixed, fam = nominal
    res = run_sweep(None, grid_cases({"payload": [0.0, 2.0], "rate": [500.0]}), out=tmp_path / "s", workers=1,
                    design=fixed, simulate=True, figures=False)
    sim = simulate(paper(), {"complementary": Sampled(fixed.sampled(500.0), 1 / 500.0)}, Scenario(rate=500.0))
    row = res.rows[0]
    for key, value in sim.metrics["complementary"].items():
        assert row[f"sim_{key}"] == pytest.approx(value, rel=1e-12)
    assert res.rows[1]["sim_rms_position_before"] > 10 * row["sim_rms_position_before"]  # the payload shows


def test_single_thread_limits_blas_and_restores_it():
    # The session already runs one BLAS thread (conftest): set a known other count first, so that a
    # single_thread that did nothing, or did not restore, is seen.
    from threadpoolctl import threadpool_info, threadpool_limits

    from admittance._threads import single_thread

    def counts():
        return [d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas"]

    with threadpool_limits(limits=2, user_api="blas"):
        before = counts()
        if 2 not in before:  # a library built single-threaded (cvxopt's OpenBLAS) stays at 1; one at 2 suffices
            pytest.skip(f"no BLAS library here takes a limit of 2 threads (counts {before})")
        with single_thread():
            assert all(c == 1 for c in counts())
        assert counts() == before
        with pytest.raises(RuntimeError), single_thread():  # restored when the block raises, too
            assert all(c == 1 for c in counts())
            raise RuntimeError("inside")
        assert counts() == before


# ---------------------------------------------------------------------------
# Free-drive models (an eigenvalue 0 of Ad: the drift of the desired pose)
# ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def free_elbow():
    from admittance.config import load_config
    from admittance.synthesis import design

    cfg = load_config(EXAMPLES / "two_link_free_elbow.toml")
    d = design(cfg.problem, gamma=cfg.problem.gamma, gamma_margin=cfg.gamma_margin)
    return d, FixedDesign.from_design(d), PlantFamily(cfg.problem)


def test_free_drive_nominal_case_reproduces_the_design_certificate(free_elbow):
    # the drift of the free-drive desired pose (an eigenvalue 0 of Ad, in the controller's copy) is no instability
    d, fixed, fam = free_elbow
    row = evaluate_case(fixed, fam, {}, rate=1000.0)
    assert row["stable"] and row["passive"] and row["robust"], row
    assert row["hinf_z1w1"] == pytest.approx(d.robust.hinf_z1w1, rel=1e-8)
    assert row["hinf_z1w2"] == pytest.approx(d.feedforward.hinf_z1w2, rel=1e-8)
    assert row["passivity_margin"] == pytest.approx(d.admittance_passivity.margin, abs=1e-9)


@pytest.mark.parametrize("params", [{"payload": 1.0}, {"damping_scale": 0.6, "stiffness_scale": 1.3}])
def test_free_drive_perturbed_admittance_against_a_dense_frequency_grid(free_elbow, params):
    d, fixed, fam = free_elbow
    row = evaluate_case(fixed, fam, params, rate=1000.0)
    problem = fam.problem(params)
    assert row["stable"]
    ws = np.unique(np.concatenate([np.logspace(-3, 4, 2000),
                                   [row["passivity_frequency"]] if 0 < row["passivity_frequency"] < np.inf else []]))
    he = np.array([np.linalg.eigvalsh(T + T.conj().T).min() for T in (_tz2w2_direct(problem, fixed, w) for w in ws)])
    # the admittance of the loop with the drift removed is that of plant and controller solved directly
    assert he.min() >= row["passivity_margin"] - 1e-9 * max(1.0, abs(row["passivity_margin"]))
    if not row["passive"]:
        assert he.min() == pytest.approx(row["passivity_margin"], rel=1e-6)
    # a plant whose drifted pose needs another holding torque tracks the drifting desired pose with a growing error
    assert row["hinf_z1w2"] == math.inf


@pytest.mark.parametrize("params", [{}, {"payload": 1.0}, {"damping_scale": 0.6, "stiffness_scale": 1.3}])
def test_free_drive_sampled_admittance_against_the_unit_circle(free_elbow, params):
    from admittance._lti import Sampled
    from admittance.sampled import sampled_admittance, sampled_passivity

    d, fixed, fam = free_elbow
    rate = 1000.0
    row = evaluate_case(fixed, fam, params, rate=rate)
    problem = fam.problem(params)
    assert row["sampled_stable"] and math.isfinite(row["sampled_margin"]), row
    if not params:  # the nominal plant: what the design's own sampled-data test says
        sp = sampled_passivity(problem, Sampled(fixed.sampled(rate), 1.0 / rate), rate)
        assert row["sampled_passive"] == sp.passive and row["sampled_margin"] == pytest.approx(sp.margin, abs=1e-9)
    # the loop with the drift is evaluated on the unit circle directly (the drift's pole at z = 1 excluded)
    Phi, Gam, H, J = sampled_admittance(problem, Sampled(fixed.sampled(rate), 1.0 / rate), rate)
    thetas = np.unique(np.concatenate([np.geomspace(1e-4, np.pi, 3000),
                                       [row["sampled_frequency"] / rate] if 0 < row["sampled_frequency"] < np.inf else []]))
    he = np.array([np.linalg.eigvalsh(T + T.conj().T).min() for T in
                   (H @ np.linalg.solve(np.exp(1j * t) * np.eye(Phi.shape[0]) - Phi, Gam) + J for t in thetas)])
    assert he.min() >= row["sampled_margin"] - 1e-8 * max(1.0, abs(row["sampled_margin"]))
    if not row["sampled_passive"]:
        assert he.min() == pytest.approx(row["sampled_margin"], rel=1e-5)
