"""Export (issue 16): the generated C99 code against the Python sampled controller, JSON, rate-aware design.

The C files are compiled with the system compiler (``cc -std=c99 -Wall -Werror -pedantic``)
and driven with the sampled inputs of the Section IV scenario (the robot in closed loop
with the deployed controller); their outputs are compared with
:meth:`DeployedController.run` (double: 1e-12 relative; float: the deviation the header
states, measured by the export itself).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from admittance.cli import main
from admittance.config import load_config
from admittance.controller import sampled_controller
from admittance.exceptions import InvalidInputError
from admittance.export import (
    HEADER,
    JSON_FILE,
    SOURCE,
    RateInfeasibleError,
    deploy,
    export_controller,
    problem_hash,
    rate_aware_design,
    scenario_inputs,
)
from admittance.sampled import sampled_passivity
from admittance.simulation import Sampled
from admittance.synthesis import design

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
CC = shutil.which("cc") or shutil.which("gcc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc or gcc) on this machine")

DRIVER = r"""
#include <stdio.h>
#include "admittance_controller.h"
int main(void)
{
    admittance_controller_state s;
    double y[ADMITTANCE_NY], w2[ADMITTANCE_NW2], u[ADMITTANCE_NU];
    int i;
    admittance_controller_init(&s);
    for (;;) {
        for (i = 0; i < ADMITTANCE_NY; ++i) {
            if (scanf("%lf", &y[i]) != 1) {
                return 0;
            }
        }
        for (i = 0; i < ADMITTANCE_NW2; ++i) {
            if (scanf("%lf", &w2[i]) != 1) {
                return 1;
            }
        }
        admittance_controller_step(&s, y, w2, u);
        for (i = 0; i < ADMITTANCE_NU; ++i) {
            printf("%.17g%c", u[i], i + 1 < ADMITTANCE_NU ? ' ' : '\n');
        }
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
def two_link():
    return _design("two_link")


@pytest.fixture(scope="module")
def two_link_deployed(two_link):
    cfg, d = two_link
    return deploy(d, 1000.0, scenario=cfg.scenario)


def _run_c(directory: Path, y: np.ndarray, w2: np.ndarray) -> np.ndarray:
    """Compile the generated code with a driver (strict C99) and run it on the input sequences."""
    (directory / "driver.c").write_text(DRIVER)
    exe = directory / "driver"
    cmd = [CC, "-std=c99", "-Wall", "-Werror", "-pedantic", "-O2", "-o", str(exe),
           str(directory / "driver.c"), str(directory / SOURCE)]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    # Generated code alone, as a user compiles it, with extra warnings.
    subprocess.run([CC, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-c", "-o",
                    str(directory / "alone.o"), str(directory / SOURCE)], check=True, capture_output=True)
    text = "\n".join(" ".join(f"{v:.17g}" for v in row) for row in np.hstack([y, w2]))
    out = subprocess.run([str(exe)], input=text + "\n", check=True, capture_output=True, text=True).stdout
    return np.array([[float(v) for v in line.split()] for line in out.strip().splitlines()])


def _inputs(cfg, d, dep, duration: float | None = None):
    sc = cfg.scenario if duration is None else replace(cfg.scenario, duration=duration)
    return scenario_inputs(dep.rate_design.design, dep, sc)


@pytest.mark.slow
@needs_cc
@pytest.mark.parametrize("name", ["paper", "two_link"])
def test_c_double_equals_python_sampled_controller(name, paper, two_link, two_link_deployed, tmp_path):
    cfg, d = paper if name == "paper" else two_link
    if name == "paper":  # the public path: export_controller writes the files that are compiled
        res = export_controller(d, 1000.0, tmp_path)
        dep = res.controller
        assert sorted(p.name for p in res.files) == sorted([HEADER, SOURCE])
        assert all(p.parent == tmp_path and p.is_file() for p in res.files)
    else:
        from admittance.export import render_c, write_files

        dep = two_link_deployed
        write_files(tmp_path, render_c(dep, "double"))
    y, w2 = _inputs(cfg, d, dep)
    u_c = _run_c(tmp_path, y, w2)
    u_py = dep.run(y, w2, "double")
    assert u_c.shape == u_py.shape == (len(y), d.problem.plant.m)
    scale = np.abs(u_py).max()
    assert scale > 1.0  # the scenario drives the controller (the disturbance needs tens of N·m)
    assert np.abs(u_c - u_py).max() <= 1e-12 * scale
    # And the Python reference is the controller of admittance.controller.sampled_controller at that rate.
    rd = dep.rate_design.design
    S = sampled_controller(rd.problem, rd.nominal.F, rd.nominal.L, rd.feedforward.Fd, rd.feedforward.Fw2,
                           rd.robust.Q, 1e-3)
    for M, N in zip(S, (dep.A, dep.B, dep.C, dep.D)):
        np.testing.assert_array_equal(M, N)


@pytest.mark.slow
@needs_cc
@pytest.mark.parametrize("name", ["paper", "two_link"])
def test_c_float_deviation_is_the_stated_one(name, paper, two_link, two_link_deployed, tmp_path):
    cfg, d = paper if name == "paper" else two_link
    dep = deploy(d, 1000.0, scenario=cfg.scenario) if name == "paper" else two_link_deployed
    from admittance.export import render_c, write_files

    files = render_c(dep, "float")
    write_files(tmp_path, files)
    dev = dep.float_deviation
    assert dev is not None and dev.samples == round(cfg.scenario.duration * 1000)
    stated = re.search(r"max \|u_float - u_double\| = ([0-9.e+-]+), ([0-9.e+-]+) relative", files[HEADER])
    assert stated is not None
    assert float(stated.group(1)) == pytest.approx(dev.max_abs, rel=5e-3)
    y, w2 = _inputs(cfg, d, dep)
    u_c = _run_c(tmp_path, y, w2)
    u_py = dep.run(y, w2, "double")
    err = np.abs(u_c - u_py).max()
    # Single precision is not double: a real deviation, and the one stated (the emulation follows the C order).
    assert err > 1e-9 * np.abs(u_py).max()
    assert err <= 1.05 * float(stated.group(1))
    assert np.abs(u_c - dep.run(y, w2, "float")).max() <= 1e-6 * np.abs(u_py).max()


def test_generated_code_is_plain_c99(paper, tmp_path):
    cfg, d = paper
    res = export_controller(d, 1000.0, tmp_path)
    assert [p.name for p in res.files] == [HEADER, SOURCE]
    src, hdr = (tmp_path / SOURCE).read_text(), (tmp_path / HEADER).read_text()
    assert re.findall(r"^#include\s+(\S+)", src, re.M) == ['"admittance_controller.h"']
    assert not re.findall(r"^\s*#include", hdr, re.M)  # only in the usage comment
    for word in ("malloc", "calloc", "free(", "static admittance_real",
                 *(f"double ADMITTANCE_{m}[" for m in ("A", "B", "C", "D", "X0"))):  # the guard's constants are double
        assert word not in src
    assert src.count("static const admittance_real") == 5
    for name in ("ADMITTANCE_NX", "ADMITTANCE_NY", "ADMITTANCE_NW2", "ADMITTANCE_NU"):
        assert f"#define {name} " in hdr
    for fn in ("init", "reset", "step"):
        assert f"admittance_controller_{fn}(admittance_controller_state *state" in hdr
    assert "Usage" in hdr and res.controller.problem_sha256 in hdr and res.controller.controller_sha256 in hdr


@pytest.mark.slow
@needs_cc
def test_saturation_and_reset(paper, tmp_path):
    cfg, d = paper
    dep = deploy(d, 1000.0, u_max=5.0, measure_float=False)
    from admittance.export import render_c, write_files

    write_files(tmp_path, render_c(dep, "double"))
    y, w2 = _inputs(cfg, d, dep, duration=11.0)
    u_c = _run_c(tmp_path, y, w2)
    assert np.abs(u_c).max() == pytest.approx(5.0, rel=1e-15)
    np.testing.assert_allclose(u_c, dep.run(y, w2), rtol=0, atol=1e-12 * 5)
    with pytest.raises(InvalidInputError, match="u_min"):
        deploy(d, 1000.0, u_max=1.0, u_min=2.0, measure_float=False)


RESET_DRIVER = r"""
#include <stdio.h>
#include "admittance_controller.h"
int main(void)
{
    admittance_controller_state s;
    double y[ADMITTANCE_NY], w2[ADMITTANCE_NW2], u[ADMITTANCE_NU], first[50][ADMITTANCE_NU];
    int i, k, same = 1, moved = 0;
    for (i = 0; i < ADMITTANCE_NY; ++i) y[i] = 0.01 * (i + 1);
    for (i = 0; i < ADMITTANCE_NW2; ++i) w2[i] = 1.0 + i;
    admittance_controller_init(&s);
    for (k = 0; k < 50; ++k) {
        admittance_controller_step(&s, y, w2, u);
        for (i = 0; i < ADMITTANCE_NU; ++i) first[k][i] = u[i];
    }
    admittance_controller_reset(&s);
    for (k = 0; k < 50; ++k) {
        admittance_controller_step(&s, y, w2, u);
        for (i = 0; i < ADMITTANCE_NU; ++i) {
            same = same && u[i] == first[k][i];
            moved = moved || u[i] != first[0][i];
        }
    }
    printf("%s\n", same && moved ? "ok" : "differ");
    return 0;
}
"""


@needs_cc
def test_reset_restarts_from_the_initial_state(two_link_deployed, tmp_path):
    from admittance.export import render_c, write_files

    write_files(tmp_path, render_c(two_link_deployed, "double"))
    (tmp_path / "reset.c").write_text(RESET_DRIVER)
    subprocess.run([CC, "-std=c99", "-Wall", "-Werror", "-pedantic", "-o", str(tmp_path / "reset"),
                    str(tmp_path / "reset.c"), str(tmp_path / SOURCE)], check=True, capture_output=True)
    out = subprocess.run([str(tmp_path / "reset")], check=True, capture_output=True, text=True).stdout
    assert out.strip() == "ok"


def test_json_export(paper, tmp_path):
    cfg, d = paper
    res = export_controller(d, 1000.0, tmp_path, format="json")
    data = json.loads((tmp_path / JSON_FILE).read_text())
    K = data["controller"]
    assert data["rate"] == 1000.0 and data["period"] == 1e-3
    nx = len(K["states"])
    assert np.array(K["A"]).shape == (nx, nx) and np.array(K["B"]).shape == (nx, 2)
    assert K["inputs"] == ["y[0]", "w2[0]"] and K["input_units"] == ["rad", "N·m"]
    assert K["outputs"] == ["u[0]"] and K["x0"] == [0.0] * nx and K["saturation"] is None
    cert = data["certificates"]
    assert cert["gamma"] == d.robust.gamma
    assert cert["sampled_passivity"]["passive"] is True
    assert cert["theorem2"]["nominal_unchanged"] <= cert["theorem2"]["rtol"]
    assert data["problem_sha256"] == problem_hash(d.problem)
    np.testing.assert_array_equal(np.array(K["A"]), res.controller.A)  # exact round trip of doubles
    # The hash identifies the problem: a changed matrix entry changes it, a rebuilt identical one does not,
    # and a design setting (gamma) is no part of it (the certificates state gamma).
    same = load_config(EXAMPLES / "paper.toml").problem
    assert problem_hash(same) == data["problem_sha256"]
    assert problem_hash(replace(same, gamma=12.0)) == data["problem_sha256"]
    bumped = replace(same, plant=replace(same.plant, A=same.plant.A + np.diag([0.0, 1e-12])))
    assert problem_hash(bumped) != data["problem_sha256"]


def test_two_link_exported_loop_is_passive_at_1khz(two_link, two_link_deployed):
    """The continuous optimum sampled at 1 kHz is not passive; the rate-aware design is."""
    cfg, d = two_link
    before = sampled_passivity(d.problem, d.sampled_controller(1000.0), 1000.0)
    assert not before.passive and before.margin < -1e-6
    dep = two_link_deployed
    rd = dep.rate_design
    assert rd.redesigned
    # Independently: the exported matrices, closed with the plant, pass the exact test.
    again = sampled_passivity(d.problem, Sampled(rd.design.sampled_controller(1000.0).system, 1e-3), 1000.0)
    mine = sampled_passivity(d.problem, Sampled(type(d.controller)(dep.A, dep.B, dep.C, dep.D), 1e-3), 1000.0)
    assert again.passive and mine.passive and mine.margin == again.margin
    # Zero at DC, where the velocity admittance vanishes for every gain, or within the verdict's rounding
    # tolerance where the continuous optimum touches the passivity boundary (it is optimal there).
    assert mine.margin >= -max(mine.tolerance, 1e-12) and mine.tolerance <= 1e-8
    # F, L, Q kept: Theorem 1 and 2 untouched; the price in ||T_z1w2|| is small.
    assert rd.design.robust is d.robust and rd.design.nominal is d.nominal
    assert max(rd.design.theorem2_summary()) <= rd.design.theorem2.rtol
    assert d.feedforward.hinf_z1w2 <= rd.design.feedforward.hinf_z1w2 <= 1.01 * d.feedforward.hinf_z1w2


def test_paper_design_kept_when_already_passive(paper):
    cfg, d = paper
    rd = rate_aware_design(d, 1000.0)
    assert not rd.redesigned and rd.design is d and rd.sampled.passive


@pytest.mark.slow
def test_refusal_names_the_lowest_rate(paper, capsys, tmp_path):
    cfg, d = paper
    with pytest.raises(RateInfeasibleError) as info:
        rate_aware_design(d, 5.0)
    lowest = info.value.lowest
    assert lowest is not None and 5.0 < lowest < 20.0
    assert f"{lowest:.4g} Hz" in str(info.value)
    assert rate_aware_design(d, lowest).sampled.passive
    # The continuous design is one candidate: the lowest workable rate is at most its lowest passive rate.
    from admittance.sampled import lowest_passive_rate

    assert lowest <= lowest_passive_rate(d.problem, d.sampled_controller, start=1000.0) * 1.01
    code = main(["export", str(EXAMPLES / "paper.toml"), "--rate", "5", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error:") and err.count("\n") == 1 and "lowest rate" in err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("args, message", [
    (["--rate", "0"], "--rate"),
    (["--rate", "1000", "--format", "rust"], "--format"),
    (["--rate", "1000", "--precision", "half"], "--precision"),
    (["--rate", "1000", "--u-max", "-1"], "--u-max"),
])
def test_cli_export_bad_input(args, message, capsys, tmp_path):
    code = main(["export", *args, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error:") and message in err


@pytest.mark.slow
def test_cli_export_json(capsys, tmp_path):
    code = main(["export", "--rate", "500", "--out", str(tmp_path), "--format", "json"])
    out = capsys.readouterr().out
    assert code == 0 and "passive" in out
    assert json.loads((tmp_path / JSON_FILE).read_text())["rate"] == 500.0


def test_python_run_checks_shapes(paper):
    cfg, d = paper
    dep = deploy(d, 1000.0, measure_float=False)
    with pytest.raises(InvalidInputError, match="expected y"):
        dep.run(np.zeros((3, 2)), np.zeros((3, 1)))
    with pytest.raises(InvalidInputError, match="precision"):
        dep.run(np.zeros((3, 1)), np.zeros((3, 1)), "half")
