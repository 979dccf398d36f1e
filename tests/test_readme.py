"""The README against the program: its set-up commands are the ones the Makefile and CI run, and its numbers are
what the commands it shows compute (section below)."""

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_readme_starts_with_the_two_commands():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    first_block = re.search(r"```sh\n(.*?)```", text, re.S).group(1)
    commands = [line.split("#")[0].strip() for line in first_block.strip().splitlines()]
    assert commands == ["make demo", "make test"]
    assert text.index("```sh") < text.index("## ")  # before any section


def test_ci_runs_the_readme_test_command():
    """CI runs the README's `make test`, then the fast subset under another CPU's BLAS kernels."""
    ci = (ROOT / ".ci" / "run").read_text()
    commands = [ln.strip() for ln in ci.splitlines() if ln.strip() and not ln.startswith("#")]
    assert commands[-2:] == ["make test", "make test-other-cpu"]
    proc = subprocess.run(["make", "-n", "test-other-cpu"], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "OPENBLAS_CORETYPE=" in proc.stdout and '-m "not slow"' in proc.stdout


def test_other_coretype_differs_from_the_machines():
    """The second CI run's core type is not the one the first ran (threadpoolctl's report)."""
    script = str(ROOT / "scripts" / "other_coretype.py")
    for forced, expected in (("Prescott", "Haswell"), ("Haswell", "Prescott")):
        env = {**os.environ, "OPENBLAS_CORETYPE": forced}
        out = subprocess.run([sys.executable, script], capture_output=True, text=True, env=env, check=True)
        assert out.stdout.strip() == expected


def test_makefile_targets_exist_and_demo_writes_figures():
    proc = subprocess.run(["make", "-n", "demo", "test", "bench"], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "admittance design" in proc.stdout and "admittance simulate --out out" in proc.stdout
    assert "pytest" in proc.stdout


def test_readme_documents_every_command_and_example():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    for needle in ("admittance design", "admittance simulate", "admittance plot", "examples/paper.toml",
                   "examples/two_link.toml", "examples/unstable.toml", "make bench"):
        assert needle in text, needle
    for example in ("paper.toml", "two_link.toml", "unstable.toml"):
        assert (ROOT / "examples" / example).is_file()


def test_readme_design_output_matches_the_cli(capsys, monkeypatch):
    # The README shows the human output of `admittance design`: every line must be what the CLI prints, but
    # for the rows the README names: the rounding-level figures (gap, Theorem 2 and Riccati residuals) only
    # below 1e-10 in both, the feed-forward gains (not unique: the optimal set of (14) is not a point) to 1e-5
    # relative, and the design time (a measured time; `make bench`, row `complete design + all checks`).
    from admittance.cli import main

    monkeypatch.setenv("COLUMNS", "120")
    assert main(["design"]) == 0
    actual = capsys.readouterr().out.rstrip("\n").splitlines()
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text.split("$ admittance design\n", 1)[1].split("```", 1)[0].rstrip("\n").splitlines()
    assert len(block) == len(actual)
    number = r"-?[0-9]+(?:\.[0-9]+)?(?:e[-+][0-9]+)?"
    gains = rounding = 0
    for ours, theirs in zip(block, actual):
        if ours == theirs:
            continue
        label = theirs.split("│")[2].strip() if theirs.count("│") >= 3 else ""
        assert ours.split("│")[:3] == theirs.split("│")[:3], (ours, theirs)
        a, b = ([float(x) for x in re.findall(number, row.split("│")[3])] for row in (ours, theirs))
        if label in ("F_d", "F_w2", ""):  # "" : the second line of a matrix
            np.testing.assert_allclose(a, b, rtol=1e-5)
            gains += 1
        elif label == "certified lower bound":
            assert a[0] == b[0] and a[1] < 1e-10 and b[1] < 1e-10, (ours, theirs)
            rounding += 1
        elif label.startswith(("(i) ", "(ii) ", "largest Riccati residual")):
            assert a[0] < 1e-10 and b[0] < 1e-10 and a[1:] == b[1:], (ours, theirs)
            rounding += 1
        else:
            assert label == "design time", (ours, theirs)
    assert gains <= 3 and rounding <= 4



# ------------------------------------------------------------------------------------------
# The numbers the README states (issue 21 section 5). Each is produced by a command the README
# shows and compared here with what the program computes now, to the digits the README prints
# (`printed`: the computed value rounds to the stated text, half a unit of its last digit), or,
# for a figure decided by rounding (a certified gap, a Theorem 2 residual, a margin that is zero
# to rounding), as the bound the README states. Times are the README's measured figures with
# their `make bench` rows and are not checked here. The commands run through the functions the
# CLI calls (shared by several checks, so that each design and simulation runs once).
# ------------------------------------------------------------------------------------------

EXAMPLES = ROOT / "examples"
#: The README's prose, whitespace collapsed (a number may sit across a line break).
PROSE = " ".join((ROOT / "README.md").read_text(encoding="utf-8").split())


def stated(pattern: str) -> tuple[str, ...]:
    """The groups of the one README passage that matches ``pattern`` (a regex on :data:`PROSE`)."""
    found = re.findall(pattern, PROSE)
    assert len(found) == 1, f"{pattern!r} matches {len(found)} passages of the README"
    return found[0] if isinstance(found[0], tuple) else (found[0],)


def printed(text: str, value: float, scale: float = 1.0) -> None:
    """``value * scale`` rounds to ``text`` (``"1.54795596"``, ``"-2.1e-5"``, ``"2,827"``): within half its last digit."""
    text = text.replace(",", "")
    mantissa, _, exponent = text.lower().partition("e")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    half_unit = 0.5 * 10.0 ** (int(exponent or 0) - decimals)
    actual = value * scale
    assert abs(actual - float(text)) <= half_unit * (1 + 1e-9), f"README says {text}, the program gives {actual!r}"


def among(texts: tuple[str, ...], value: float, scale: float = 1.0) -> None:
    """``value * scale`` lies between the figures ``texts`` (each to half its last digit, as :func:`printed`).

    For a figure the CPU's kernels decide (a point of the non-unique optimal set of (14)): the README states it with
    its value under the other ``OPENBLAS_CORETYPE`` kernels measured, and the program must give one in that range.
    """
    ends = []
    for text in texts:
        text = text.replace(",", "")
        mantissa, _, exponent = text.lower().partition("e")
        decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
        half_unit = 0.5 * 10.0 ** (int(exponent or 0) - decimals) * (1 + 1e-9)
        ends += [float(text) - half_unit, float(text) + half_unit]
    actual = value * scale
    assert min(ends) <= actual <= max(ends), f"README says {' to '.join(texts)}, the program gives {actual!r}"


def _design(path):
    from admittance.config import load_config
    from admittance.frontend import run_design

    cfg = load_config(path)
    return cfg, run_design(cfg)


@pytest.fixture(scope="module")
def paper_design():
    return _design(EXAMPLES / "paper.toml")


def test_readme_paper_design_prose(paper_design):
    _, d = paper_design
    ff, r = d.feedforward, d.robust
    (hinf,) = stated(r"gains reach `\|\|T_z1w2\|\|_inf = ([0-9.]+)`, certified optimal")
    printed(hinf, ff.hinf_z1w2)
    (gap,) = stated(r"certified optimal to a relative gap below ([0-9.e-]+) \(the paper")
    assert ff.gap < float(gap)
    without, with_q, gamma, gamma_opt = stated(
        r"brings `\|\|T_z1w1\|\|_inf` from ([0-9.]+) to ([0-9.]+) < gamma = ([0-9.]+) \(the smallest feasible gamma is ([0-9.]+)\)")
    printed(without, r.hinf_z1w1_without_q)
    printed(with_q, r.hinf_z1w1)
    printed(gamma, r.gamma)
    printed(gamma_opt, r.gamma_opt)


def test_readme_pd_gains_and_size_estimate():
    from admittance.baselines import pd_gains
    from admittance.config import load_config
    from admittance.resources import estimate

    Kp, Kd = stated(r"`Kp = ([0-9.]+)`, `Kd = ([0-9.]+)` for the paper's joint")
    kp, kd = pd_gains(load_config(EXAMPLES / "paper.toml").problem)
    printed(Kp, float(kp[0, 0]))
    printed(Kd, float(kd[0, 0]))
    gib, days = stated(r"\(`chain:1000`: about ([0-9.]+) GiB and ([0-9.]+) days\)")
    e = estimate(2000)  # chain:1000: 2 states per joint
    printed(gib, e.memory / 2**30)
    printed(days, e.seconds / 86400)


@pytest.mark.slow
def test_readme_simulation_figures(paper_design):
    """Tustin's map against the observer-consistent discretization, and the lowest passive rate."""
    from admittance.sampled import lowest_passive_rate
    from admittance.simulation import simulate

    cfg, d = paper_design
    (factor,) = stated(r"change the nominal tracking by a factor ([0-9.]+) at 1 kHz")
    m = simulate(cfg.problem, {"c": d.controller, "n": d.nominal_controller}, cfg.scenario, method="tustin").metrics
    printed(factor, m["n"]["rms_position_before"] / m["c"]["rms_position_before"])
    (lowest,) = stated(r"whatever `--rate` the search started from \(([0-9.]+) Hz for the paper's design\)")
    rate = lowest_passive_rate(cfg.problem, d.sampled_controller, cfg.scenario.rate)
    printed(lowest, rate)


@pytest.mark.slow
def test_readme_free_drive_figures():
    from admittance import design, joint_problem

    p = joint_problem(inertia=1.2, damping=7.232, stiffness=10.0, desired_inertia=0.24, desired_damping=1.4464,
                      desired_stiffness=0.0)
    d = design(p, gamma=11.0)
    hinf, gap, gamma_opt, with_q = stated(
        r"`stiffness = 0.0`: `\|\|T_z1w2\|\|_inf = ([0-9.]+)` \(the same as with the spring: the effort beyond "
        r"holding at DC is still `4 τ`\), certified gap below `([0-9.e-]+)`, `T_z2w2` passive \(margin 0 at "
        r"infinity\), `gamma_opt = ([0-9.]+)`, `\|\|T_z1w1\|\|_inf = ([0-9.]+) < 11`")
    printed(hinf, d.feedforward.hinf_z1w2)
    assert d.feedforward.gap < float(gap)
    assert d.admittance_passivity.passive and d.admittance_passivity.margin == 0 and d.admittance_passivity.frequency == math.inf
    printed(gamma_opt, d.robust.gamma_opt)
    printed(with_q, d.robust.hinf_z1w1)

    _, d = _design(EXAMPLES / "two_link_free_elbow.toml")
    hinf, gap, gamma_opt, with_q, gamma = stated(
        r"free elbow\): `\|\|T_z1w2\|\|_inf = ([0-9.]+)`, certified gap `([0-9.e-]+)`, `T_z2w2` passive, "
        r"`gamma_opt = ([0-9.]+)`, `\|\|T_z1w1\|\|_inf = ([0-9.]+) < gamma = ([0-9.]+)`")
    printed(hinf, d.feedforward.hinf_z1w2)
    # The gap of the sampled relaxation's dual bound is decided by the solver's rounding: within a factor 3.
    assert float(gap) / 3 <= d.feedforward.gap <= 3 * float(gap), d.feedforward.gap
    assert d.admittance_passivity.passive
    printed(gamma_opt, d.robust.gamma_opt)
    printed(with_q, d.robust.hinf_z1w1)
    printed(gamma, d.robust.gamma)


@pytest.mark.slow
def test_readme_export_figures(paper_design):
    from admittance.export import deploy
    from admittance.export.rate import lowest_workable_rate
    from admittance.sampled import sampled_passivity

    _, d = paper_design
    cfg2, d2 = _design(EXAMPLES / "two_link.toml")
    # --precision float: the deviation the header states, for the paper's joint and the two-link arm. Measured
    # under OPENBLAS_CORETYPE = Haswell (default), Zen, Prescott, Sandybridge: the paper's joint 1.291e-3 to
    # 1.314e-3 N·m (1.402e-5 to 1.426e-5), within its printed digits; the two-link arm 2.819e-3 to 2.928e-3 N·m
    # (3.242e-5 to 3.368e-5, Sandybridge the lowest), which the README states as that range.
    (pa, pr, ta, tr, ta_other, tr_other) = stated(
        r"`max \|u_float - u_double\|` = ([0-9.e-]+) N·m \(([0-9.e-]+) of `max \|u\|`\) for the paper's joint, "
        r"([0-9.e-]+) N·m \(([0-9.e-]+)\) for `examples/two_link.toml`, at 1 kHz \(single-precision rounding of gains "
        r"that are a point of the non-unique optimal set of \(14\), so the two-link digits depend on the CPU's "
        r"kernels: ([0-9.e-]+) N·m \(([0-9.e-]+)\) under `OPENBLAS_CORETYPE=Sandybridge`\)")
    dev = deploy(d, 1000.0).float_deviation
    dep2 = deploy(d2, 1000.0)
    printed(pa, dev.max_abs)
    printed(pr, dev.max_relative)
    among((ta, ta_other), dep2.float_deviation.max_abs)
    among((tr, tr_other), dep2.float_deviation.max_relative)
    # The continuous optimum sampled at 1 kHz, and the rate-aware redesign.
    margin, freq = stated(r"`examples/two_link.toml` sampled at 1 kHz has margin ([0-9.e-]+) at ([0-9]+) rad/s")
    s = sampled_passivity(cfg2.problem, d2.sampled_controller(1000.0), 1000.0)
    assert s.stable and not s.passive
    # the margin of a point of the (non-unique) optimal set: its digits move with the CPU's kernels (README);
    # measured -2.1167e-5 to -2.1503e-5 (2.4 %) at 507.1 to 525.4 rad/s (3.4 %) across the four kernels
    assert abs(s.margin - float(margin)) <= 0.05 * abs(float(margin)), (margin, s.margin)
    assert abs(s.frequency - float(freq)) <= 0.1 * float(freq), (freq, s.frequency)
    # The redesign's margin is zero to rounding: the test's three-way verdict says "passive within tolerance T"
    # (-T <= margin < 0). Which point of the optimal set it lands on depends on the kernels: measured -7.3e-13
    # (Haswell, Zen) and -4.2e-13 (Sandybridge) at 8e-7 rad/s with T = 1.0e-10, -9.7e-10 at 1,612 rad/s with
    # T = 9.9e-10 (Prescott); the cost 4.7779943 -> 4.7782005 (Haswell, Zen, Prescott to 5e-7) and
    # 4.7779977 -> 4.7781512 (Sandybridge, certified gap 8.3e-7; the others 2.4e-8 and 3.2e-8).
    (m_dc, tol_dc, before, after, m_other, tol_other, f_other, before_other, after_other) = stated(
        r"the sampled margin becomes zero to rounding: ([0-9.e-]+) within the exact test's rounding tolerance of "
        r"([0-9.e-]+), near DC .*?at a cost of `\|\|T_z1w2\|\|_inf` ([0-9.]+) -> ([0-9.]+)\. The redesign is a point "
        r"of a non-unique optimal set too, so these digits depend on the CPU's kernels: under "
        r"`OPENBLAS_CORETYPE=Prescott` the margin is ([0-9.e-]+) within a tolerance of ([0-9.e-]+) at ([0-9,]+) rad/s, "
        r"under `OPENBLAS_CORETYPE=Sandybridge` the cost is ([0-9.]+) -> ([0-9.]+) \(the continuous optimum, to its "
        r"certified gap below 1e-6\)")
    sp = dep2.rate_design.sampled
    assert sp.passive and dep2.rate_design.redesigned
    assert -sp.tolerance <= sp.margin <= 0, sp
    if sp.frequency < 1e-3:  # near DC: a margin of the stated order, within the stated tolerance
        assert abs(sp.margin) <= 10 * abs(float(m_dc)), sp
        printed(tol_dc, sp.tolerance)
    else:
        printed(m_other, sp.margin)
        printed(tol_other, sp.tolerance)
        printed(f_other, sp.frequency)
    assert d2.feedforward.gap < 1e-6
    among((before, before_other), dep2.rate_design.hinf_z1w2_continuous_design)
    among((after, after_other), dep2.rate_design.design.feedforward.hinf_z1w2)
    (lowest,) = stated(r"says `the lowest rate at which a passive design exists is ([0-9.]+) Hz`")
    printed(lowest, lowest_workable_rate(d, 5.0))


def _robot_run(path, nominal=True, **scenario_changes):
    """``admittance simulate CONFIG`` for a URDF robot, as :func:`admittance.robots.cli.simulate_robot_command` runs it."""
    from dataclasses import replace

    from admittance.export.simulated import simulation_controllers
    from admittance.robots.simulate import simulate_robot
    from admittance.sampled import sampled_passivity

    cfg, d = _design(path)
    sc = replace(cfg.scenario, **scenario_changes)
    ran = simulation_controllers(d, sc.rate)  # the exported controller, as simulate runs it
    controllers = {"complementary": ran.controllers["complementary"]}
    if nominal:
        controllers["nominal"] = ran.controllers["nominal"]
    sim = simulate_robot(cfg.problem, controllers, sc)
    # The README's sampled-data margins are the continuous design's (the reason export re-chooses the feed-forward).
    return cfg, d, sim, sampled_passivity(cfg.problem, d.sampled_controller(sc.rate), sc.rate)


@pytest.mark.slow
def test_readme_robot_figures():
    pytest.importorskip("pinocchio")
    cfg, d, sim, at = _robot_run(EXAMPLES / "panda_cartesian.toml")
    ff, r = d.feedforward, d.robust
    hinf, peak, gap = stated(r"design: `\|\|T_z1w2\|\|_inf = ([0-9.]+)` \(at ([0-9.]+) rad/s\), certified gap below ([0-9.e-]+)")
    printed(hinf, ff.hinf_z1w2)
    printed(peak, ff.peak_frequency)
    assert ff.gap < float(gap)
    assert "free drive: 2 drift direction(s) of the desired model removed" in (ff.note or "")
    assert "cutting" in ff.method, ff.method
    gamma_opt, gamma, without, with_q, m_dc, tol_dc, t2 = stated(
        r"`gamma_opt = ([0-9.]+)` \(design at `gamma = ([0-9.]+)`\); `\|\|T_z1w1\|\|_inf` ([0-9.]+) without `Q`, "
        r"([0-9.]+) with `Q`; `T_z2w2` passive \(exact test, margin 0 at infinity; ([0-9.e-]+) at DC within its "
        r"tolerance of ([0-9.e-]+) under `OPENBLAS_CORETYPE=Prescott`\); Theorem 2 residuals below ([0-9.e-]+);")
    printed(gamma_opt, r.gamma_opt)
    printed(gamma, r.gamma)
    printed(without, r.hinf_z1w1_without_q)
    printed(with_q, r.hinf_z1w1)
    # Zero to rounding: the exact test's three-way verdict (passive, passive within tolerance T, not passive).
    # Measured: margin 0 at infinity (Haswell, Zen, Sandybridge), -7.54e-15 at w = 0 with T = 7.52e-12 (Prescott).
    pas = d.admittance_passivity
    assert pas.passive and -pas.tolerance <= pas.margin <= 0, pas
    if pas.margin == 0:
        assert pas.frequency == math.inf, pas
    else:
        printed(m_dc, pas.margin)
        printed(tol_dc, pas.tolerance)
        assert pas.frequency == 0.0, pas
    assert max(d.theorem2_summary()) < float(t2)
    c, n = sim.metrics["complementary"], sim.metrics["nominal"]
    before, rel, nom_before, after, nom_after = stated(
        r"simulation: RMS admittance error ([0-9.]+) mm before the payload \(([0-9]+) % of the desired motion; nominal "
        r"([0-9.]+) mm\), ([0-9.]+) mm after \(nominal ([0-9.]+) mm\)")
    # The gains are a point of the non-unique optimal set of (14), so the simulation moves with the kernels;
    # the deployed controller (simulate runs it), measured across Haswell, Zen, Prescott, Sandybridge: 5.689 to
    # 5.712 mm (15.57 to 15.64 %), nominal 5.7306 to 5.7540 mm (Prescott the lowest), 8.726 to 8.728 mm (nominal
    # 9.761 to 9.762 mm), joint 1 peak torque 1.248 to 1.260 N·m (Prescott the lowest), the others within their
    # printed digits; the README states the two that cross a printed digit with their Prescott value.
    nom_low, torque_low = stated(r"so the simulation's digits depend on the CPU's kernels: nominal ([0-9.]+) mm and a "
                                 r"joint 1 peak torque of ([0-9.]+) N·m under `OPENBLAS_CORETYPE=Prescott`")
    printed(before, c["rms_position_before"], 1e3)
    printed(rel, c["relative_position_error"], 100)
    among((nom_before, nom_low), n["rms_position_before"], 1e3)
    printed(after, c["rms_position_after"], 1e3)
    printed(nom_after, n["rms_position_after"], 1e3)
    torques, limits, ratio, joint, g, hand, joints = stated(
        r"peak torques \[([0-9. ]+)\] N·m against the effort limits \[([0-9 ]+)\] \(largest ratio ([0-9.]+), joint "
        r"([0-9]), of which g\(q0\) = ([0-9.]+) N·m\); the hand moved up to ([0-9]+) cm, the joints up to ([0-9.]+) rad")
    assert len(torques.split()) == len(c["peak_torque"])
    among((torques.split()[0], torque_low), c["peak_torque"][0])
    for text, value in zip(torques.split()[1:], c["peak_torque"][1:]):
        printed(text, value)
    assert [float(v) for v in limits.split()] == list(c["effort_limit"])
    printed(ratio, c["peak_torque_ratio"])
    k = int(np.argmax(np.asarray(c["peak_torque"]) / np.asarray(c["effort_limit"])))
    assert int(joint) == k + 1
    printed(g, float(np.asarray(cfg.problem.metadata["gravity_torque"])[k]))
    printed(hand, c["max_frame_excursion"], 100)
    printed(joints, c["max_joint_excursion"])
    # The sampled-data loop at 1 kHz, Panda and planar arm.
    # The sampled margins of a point of the optimal set, measured: the Panda -1.86e-5 (Sandybridge) to -4.03e-5
    # (Prescott) at 2,805 to 2,842 rad/s (Haswell, Zen -2.10e-5 at 2,827), the planar arm -1.19e-6 (Prescott) to
    # -1.38e-6 (Haswell, Zen) at 2,965 to 2,968 rad/s; the README states each end's kernel.
    nyquist, pm, pf, am, af, pm_p, pf_p, am_p, af_p, pm_s, pf_s = stated(
        r"near the Nyquist frequency \(([0-9,]+) rad/s\): ([0-9.e-]+) at ([0-9,]+) rad/s for the Panda, ([0-9.e-]+) at "
        r"([0-9,]+) rad/s for the planar arm \(these digits depend on the CPU's kernels, "
        r"as the gains are a point of a non-unique optimal set: ([0-9.e-]+) at ([0-9,]+) rad/s and ([0-9.e-]+) at "
        r"([0-9,]+) rad/s under `OPENBLAS_CORETYPE=Prescott`, ([0-9.e-]+) at ([0-9,]+) rad/s for the Panda under "
        r"`OPENBLAS_CORETYPE=Sandybridge`\)")
    printed(nyquist, math.pi * 1000.0)
    assert at.stable and not at.passive
    among((pm, pm_p, pm_s), at.margin)
    among((pf, pf_p, pf_s), at.frequency)
    _, _, arm, arm_at = _robot_run(EXAMPLES / "planar_arm.toml", nominal=False)
    assert arm_at.stable and not arm_at.passive
    among((am, am_p), arm_at.margin)
    among((af, af_p), arm_at.frequency)
    # measured 14.591 to 14.606 % (6.2651 to 6.2673 cm), and 5.837 (Prescott) to 5.892 % (Haswell, Zen) with small pushes
    big, motion, small, small_p = stated(
        r"`examples/planar_arm.toml` follows the desired model to ([0-9.]+) % with its 5 N pushes \(([0-9.]+) cm of "
        r"motion\) and to ([0-9.]+) % with 10 times smaller ones \(`force_amplitude = 0.5` in its `\[scenario\]`; "
        r"([0-9.]+) % under `OPENBLAS_CORETYPE=Prescott`\)")
    printed(big, arm.metrics["complementary"]["relative_position_error"], 100)
    printed(motion, arm.metrics["complementary"]["max_frame_excursion"], 100)
    _, _, gentle, _ = _robot_run(EXAMPLES / "planar_arm.toml", nominal=False, force_amplitude=0.5)
    among((small, small_p), gentle.metrics["complementary"]["relative_position_error"], 100)


@pytest.mark.slow
def test_readme_paper_sweep_figures(tmp_path):
    """The paper's 1,000-case sweep (`admittance sweep --grid payload=-2:2:10 --grid damping_scale=0.5:1.5:10
    --grid rate=200:2000:10:log --workers 2`), run through :func:`admittance.sweep.run_sweep` as the command does."""
    from admittance.sweep import grid_cases, run_sweep
    from admittance.sweep.cases import parse_axis

    (command,) = stated(r"\*\*The paper's example.\*\* `(admittance sweep [^`]+)` \(1,000 cases, payload at 0.3 m\)")
    axes = dict(parse_axis(g) for g in re.findall(r"--grid (\S+)", command))
    rows = run_sweep(None, grid_cases(axes), out=tmp_path / "sweep", workers=2, progress=False, figures=False).rows
    assert len(rows) == 1000 and not any(r.get("error") for r in rows)
    assert all(r["stable"] and r["coupled_stable"] for r in rows)
    payload_ok, damping_ok, worst_payload, worst_margin, worst_freq = stated(
        r"every case with payload <= ([0-9.]+) kg is passive at every friction scale in \[0.5, 1.5\], every case with "
        r"damping scale >= ([0-9.]+) at every payload in \[-2, 2\]; the worst case is payload ([0-9]+) kg with half the "
        r"friction \(margin ([0-9.e-]+) at ([0-9]+) rad/s\)")
    payloads = sorted({r["payload"] for r in rows})
    scales = sorted({r["damping_scale"] for r in rows})
    # The largest payload (smallest damping scale) of the grid up to which every case is passive.
    passing = [p for p in payloads if all(r["passive"] for r in rows if r["payload"] <= p)]
    printed(payload_ok, max(passing))
    assert not all(r["passive"] for r in rows)  # and beyond it, not
    passing = [s for s in scales if all(r["passive"] for r in rows if r["damping_scale"] >= s)]
    printed(damping_ok, min(passing))
    worst = min(rows, key=lambda r: r["passivity_margin"])
    assert worst["payload"] == float(worst_payload) and worst["damping_scale"] == 0.5
    printed(worst_margin, worst["passivity_margin"])
    printed(worst_freq, worst["passivity_frequency"])
    first, m_first, m_last, last_passive = stated(
        r"fail only from ([0-9]+) Hz up \(margins ([0-9.e-]+) at [0-9]+ Hz to ([0-9.e-]+) at 2 kHz, nearing the "
        r"continuous one\); at ([0-9]+) Hz and below the sample-and-hold delay makes them passive")
    corner = sorted((r for r in rows if r["payload"] == 2.0 and r["damping_scale"] == 0.5), key=lambda r: r["rate"])
    failing = [r for r in corner if not r["sampled_passive"]]
    assert failing and all(not r["sampled_passive"] for r in corner if r["rate"] >= failing[0]["rate"])
    printed(first, failing[0]["rate"])
    printed(m_first, failing[0]["sampled_margin"])
    printed(m_last, corner[-1]["sampled_margin"])
    passive = [r for r in corner if r["sampled_passive"]]
    printed(last_passive, passive[-1]["rate"])
    assert passive[-1]["rate"] < failing[0]["rate"]
    assert all(abs(r["sampled_frequency"]) < 1e-3 or r["sampled_margin"] >= 0 for r in passive)  # 0 to rounding, at DC
    (robust,) = stated(r"`\|\|T_z1w1\|\|_inf < 11` holds in ([0-9]+) % of the cases")
    printed(robust, 100 * sum(bool(r["robust"]) for r in rows) / len(rows))


@pytest.mark.slow
def test_readme_finer_grid_and_person_on_the_port(tmp_path, paper_design):
    from admittance.sweep import grid_cases, run_sweep
    from admittance.sweep.cases import parse_axis

    def sweep(command, name):
        axes = dict(parse_axis(g) for g in re.findall(r"--grid (\S+)", command))
        rows = run_sweep(None, grid_cases(axes), out=tmp_path / name, workers=2, progress=False, figures=False).rows
        assert rows and not any(r.get("error") for r in rows)
        return rows

    # The finer grid: the largest payload passing at each friction scale.
    (command, passes) = stated(r"A finer grid \((`--grid payload=0:6:13 --grid damping_scale=0.2:1:9`), 1 kHz\) puts "
                               r"the passivity boundary near payload = 5 \(damping_scale - 0.2\) kg: (.+?) \(the friction")
    rows = sweep(command.strip("`"), "finer")

    def largest_passing(scale):
        at = sorted((r for r in rows if r["damping_scale"] == pytest.approx(scale)), key=lambda r: r["payload"])
        ok = [r["payload"] for i, r in enumerate(at) if all(q["passive"] for q in at[: i + 1])]
        return max(ok) if ok else None

    claims = re.findall(r"([0-9.]+) kg (?:passes )?with (?:the nominal friction|half of it|([0-9]+) %)", passes)
    scales = {0: 1.0, 1: 0.5}
    for i, (kg, percent) in enumerate(claims):
        scale = float(percent) / 100 if percent else scales[i]
        printed(kg, largest_passing(scale))
    assert len(claims) == 3 and passes.endswith("nothing with 20 %") and largest_passing(0.2) is None
    for scale in sorted({r["damping_scale"] for r in rows}):
        p = largest_passing(scale)
        assert p is None or abs(p - 5 * (scale - 0.2)) <= 1.0, (scale, p)  # "near": within two grid steps of 0.5 kg

    # A person on the port.
    (command,) = stated(r"With a person on the port \((`--grid env_mass=[^`]+`)\)")
    rows = sweep(command.strip("`"), "person")
    assert all(r["coupled_stable"] for r in rows)  # continuous: stable in every case

    def sampled_stable(mass, stiffness, rate):
        (r,) = [r for r in rows if (r["env_mass"], r["env_stiffness"], r["rate"]) == (mass, stiffness, rate)]
        return bool(r["sampled_coupled_stable"])

    rates = sorted({r["rate"] for r in rows})
    k3, below, k4 = stated(r"a stiff contact without mass \(([0-9e]+) N·m/rad below ([0-9]+) Hz, ([0-9e]+) at every rate "
                           r"up to 2 kHz")
    assert [sampled_stable(0.0, float(k3), f) for f in rates] == [f >= float(below) for f in rates]
    assert not any(sampled_stable(0.0, float(k4), f) for f in rates)
    ratio, fw2, stable_mass = stated(r"an arm inertia above `m / \(F_w2 - 1\)` \(([0-9.]+) kg·m² here\) at \*any\* rate, "
                                     r"because the force feed-forward `F_w2 ≈ ([0-9]+)` then amplifies the one-sample-late "
                                     r"reaction of that mass \(between the two, ([0-9.]+) kg·m² is stable with every spring")
    _, d = paper_design
    m = float(np.asarray(d.problem.metadata["mechanics"]["inertia"])[0, 0])  # the joint's inertia, 1.2
    Fw2 = float(d.feedforward.Fw2[0, 0])
    printed(fw2, Fw2)
    printed(ratio, m / (Fw2 - 1))
    masses = sorted({r["env_mass"] for r in rows})
    stiffnesses = sorted({r["env_stiffness"] for r in rows})
    for mass in masses:
        if mass > float(ratio):
            assert not any(sampled_stable(mass, k, f) for k in stiffnesses for f in rates), mass
    assert all(sampled_stable(float(stable_mass), k, f) for k in stiffnesses for f in rates)


def test_readme_accepted_ranges_are_the_checks():
    """The table of accepted ranges against the checks of :mod:`admittance.limits` (boundary in, beyond out)."""
    from admittance import limits, resources
    from admittance.exceptions import InvalidInputError
    from admittance.simulation import Scenario

    table = PROSE.split("### Accepted ranges", 1)[1].split("## Python API", 1)[0]
    lo, hi = (float(x) for x in re.search(r"`([0-9e.-]+) <= gamma <= ([0-9e.-]+)`", table).groups())
    assert limits.check_gamma(lo) == lo and limits.check_gamma(hi) == hi
    for beyond in (lo / 10, hi * 10):
        with pytest.raises(InvalidInputError):
            limits.check_gamma(beyond)
    (m,) = re.search(r"`0 < M <= ([0-9e.]+)`", table).groups()
    assert limits.check_gamma_margin(float(m)) == float(m)
    for beyond in (0.0, float(m) * (1 + 1e-9)):
        with pytest.raises(InvalidInputError):
            limits.check_gamma_margin(beyond)
    pmin, pmax = re.search(r"noise, weights \| `([0-9e.-]+) \.\.\. ([0-9e.-]+)` \(SI units\)", table).groups()
    assert (float(pmin), float(pmax)) == (limits.PARAMETER_MIN, limits.PARAMETER_MAX)
    inertia, ratio = re.search(r"inertia `>= ([0-9e.-]+)`; position and velocity weights `<= ([0-9e.-]+)` times", table).groups()
    assert (float(inertia), float(ratio)) == (limits.INERTIA_MIN, limits.WEIGHT_RATIO_MAX)
    (entries,) = re.search(r"damping, stiffness \(entries\) \| magnitude `<= ([0-9e.-]+)`", table).groups()
    assert float(entries) == limits.PARAMETER_MAX
    (ss,) = re.search(r"state-space entries \| magnitude `<= ([0-9e.-]+)`", table).groups()
    assert float(ss) == limits.ENTRY_MAX
    (noise,) = re.search(r"`scenario.noise` \| `0 \.\.\. ([0-9e.-]+)` rad", table).groups()
    Scenario(noise=float(noise))
    with pytest.raises(InvalidInputError):
        Scenario(noise=float(noise) * 1.001)
    base, per, sec = re.search(r"memory `≈ ([0-9.]+) GB \+ ([0-9]+) n²` bytes .* time `≈ ([0-9.e-]+) n³` s", table).groups()
    assert (float(base) * 1e9, float(per), float(sec)) == (
        resources.MEMORY_BASE, resources.MEMORY_PER_STATE2, resources.SECONDS_PER_STATE3)


@pytest.mark.slow
def test_readme_envelope_output_and_prose(capsys, monkeypatch, tmp_path):
    """The deployed-loop section: its output block is what `admittance envelope` prints (120 columns), numbers
    to 1e-3 relative (the feed-forward gains are not unique: the limits move in the sixth digit) and the
    rounding-level held-force margin and tolerance below 1e-10 in both; its prose numbers are the block's."""
    from admittance.cli import main

    command = "admittance envelope --mass 0:1 --damping 0:5 --stiffness 0:1e3 --out out/envelope"
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text.split(f"$ {command}\n", 1)[1].split("```", 1)[0].rstrip("\n").splitlines()
    monkeypatch.setenv("COLUMNS", "120")
    monkeypatch.chdir(tmp_path)
    assert main(command.split()[1:]) == 0
    actual = capsys.readouterr().out.rstrip("\n").splitlines()

    def without_held_row(lines):
        """The lines without the held-force row, and that row's verdict cell. Its margin is at rounding level
        (-1.28e-13 within its tolerance here, +1.5e-13 under Prescott), so its wording is the three-way rule's
        "passive within tolerance" or "passive", and the row one line or two: only "passive" is compared."""
        start = next(i for i, line in enumerate(lines) if line.startswith("│ held-force sampled passivity"))
        end = start + 1
        while lines[end].startswith("│ ") and lines[end].split("│")[1].strip() == "":
            end += 1
        cell = " ".join(line.split("│")[2].strip() for line in lines[start:end])
        return lines[:start] + lines[end:], cell

    block, held_ours = without_held_row(block)
    actual, held_theirs = without_held_row(actual)
    assert held_ours.startswith("passive") and held_theirs.startswith("passive"), (held_ours, held_theirs)
    assert len(block) == len(actual)
    number = r"-?[0-9]+(?:\.[0-9]+)?(?:e[-+][0-9]+)?"
    for ours, theirs in zip(block, actual):
        if ours == theirs:
            continue
        assert re.sub(number, "#", ours) == re.sub(number, "#", theirs), (ours, theirs)
        for a, b in zip(*(map(float, re.findall(number, row)) for row in (ours, theirs))):
            if abs(a) < 1e-10 or abs(b) < 1e-10:
                assert abs(a) < 1e-10 and abs(b) < 1e-10, (ours, theirs)
            else:
                assert b == pytest.approx(a, rel=1e-3), (ours, theirs)
    shown = " ".join(" ".join(block).split())
    radius, crossing_m, crossing_k, certified_m = stated(
        r"the spectral radius is ([0-9.]+) — the force feed-forward amplifies .*?`admittance.envelope.stability_limit`: "
        r"([0-9.]+) kg·m² and ([0-9]+) N·m/rad\).*? a limb of up to ([0-9.]+) kg·m² alone")
    assert f"spectral radius {radius})" in shown
    assert f"unstable from {crossing_m} kg·m²" in shown and f"unstable from {crossing_k} N·m/rad" in shown
    assert f"certified stable on [0, {certified_m}] kg·m²" in shown
    assert "certified stable on [0, 1000] N·m/rad" in shown
    margin, freq = stated(r"It fails here \(lifted margin ([0-9.-]+) at ([0-9.]+) rad/s, a force held over `T/4`")
    assert f"(lifted margin {margin} at {freq} rad/s)" in shown
    assert (tmp_path / "out" / "envelope" / "zwidth.svg").is_file()
