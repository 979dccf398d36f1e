"""``admittance envelope`` and the export's envelope options (issue #23, items 2, 4 and 6, the front end).

The limits the command names are checked against :func:`admittance.envelope.spectral_radius` just below
and above them; bad options each give one ``error:`` line and exit 2 before any design; the export
without envelope options writes what it wrote before (the envelope adds its block and nothing else).
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from admittance._lti import SS
from admittance.cli import main
from admittance.cli.envelope import envelope_from_options, parse_ranges
from admittance.envelope import Deployment, EnvironmentBox, spectral_radius
from admittance.examples import paper
from admittance.exceptions import InvalidInputError

RATE = 1000.0


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def one_error(code: int, err: str, pattern: str) -> None:
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert re.search(pattern, lines[0]), lines[0]


# --------------------------------------------------------------------------------------------
# Options -> EnvironmentBox and Deployment.
# --------------------------------------------------------------------------------------------

def test_ranges_every_port_one_per_port_and_a_point():
    assert parse_ranges("--mass", "0:1", 2) == ((0.0, 1.0), (0.0, 1.0))
    assert parse_ranges("--mass", "0:1, 0:2", 2) == ((0.0, 1.0), (0.0, 2.0))
    assert parse_ranges("--stiffness", "1e3", 1) == ((1e3, 1e3),)
    with pytest.raises(InvalidInputError, match="2 ranges; the problem has 3"):
        parse_ranges("--mass", "0:1,0:2", 3)
    with pytest.raises(InvalidInputError, match="--damping must be LO:HI"):
        parse_ranges("--damping", "0:1:2", 1)


def test_options_override_the_declared_box_and_deployment():
    declared = (EnvironmentBox(mass=(0.0, 2.0), damping=(0.0, 3.0), stiffness=(0.0, 50.0)),
                Deployment(500.0, delay_samples=1, filter_cutoff=100.0, filter_order=3))
    opts = envelope_from_options(1, mass="0:0.5", filter_cutoff=80.0, declared=declared)
    assert opts.given
    assert opts.box == EnvironmentBox(mass=(0.0, 0.5), damping=(0.0, 3.0), stiffness=(0.0, 50.0))
    assert opts.deployment == Deployment(500.0, delay_samples=1, filter_cutoff=80.0, filter_order=3)
    opts = envelope_from_options(1, rate=1000.0, delay=0, declared=declared)
    assert opts.deployment == Deployment(1000.0, delay_samples=0, filter_cutoff=100.0, filter_order=3)
    # Nothing declared, nothing given: no box, the default deployment at the rate, and nothing to certify.
    bare = envelope_from_options(1, default_rate=RATE)
    assert bare.box is None and bare.deployment == Deployment(RATE) and not bare.given
    only = envelope_from_options(1, stiffness="0:10", rate=RATE)
    assert only.box == EnvironmentBox(mass=(0.0, 0.0), damping=(0.0, 0.0), stiffness=(0.0, 10.0)) and only.given
    with pytest.raises(InvalidInputError, match="declared environment box has 2 ports"):
        envelope_from_options(1, rate=RATE, declared=(EnvironmentBox.uniform(2), None))
    with pytest.raises(InvalidInputError, match="no deployment rate"):
        envelope_from_options(1)


@pytest.mark.parametrize("argv, pattern", [
    (["--mass", "1:0.5"], r"mass\[0\] must satisfy 0 <= low <= high"),
    (["--stiffness", "-1:5"], r"stiffness\[0\] must satisfy 0 <= low <= high"),
    (["--delay", "2"], r"delay_samples must be 0 or 1; found 2"),
    (["--filter-cutoff", "600"], r"filter_cutoff = 600 Hz is at or above the Nyquist frequency 500 Hz"),
    (["--rate", "200", "--filter-cutoff", "100"], r"at or above the Nyquist frequency 100 Hz of rate = 200 Hz"),
    (["--filter-order", "9", "--filter-cutoff", "50"], r"filter_order must be an integer from 1 to 8"),
    (["--filter-order", "3"], r"--filter-order needs a force filter"),
    (["--mass", "0:1,0:1"], r"--mass gives 2 ranges; the problem has 1 interaction port"),
    (["--damping", "soft"], r"--damping must be LO:HI"),
    (["--rate", "-5"], r"rate must be a positive number of Hz"),
    (["--max-cells", "0"], r"--max-cells must be an integer >= 1"),
])
def test_bad_envelope_options_are_one_error_line(capsys, tmp_path, argv, pattern):
    out = tmp_path / "never"
    code, stdout, err = run(capsys, "envelope", *argv, "--out", str(out))
    one_error(code, err, pattern)
    assert not out.exists()  # refused before anything was created or designed


@pytest.mark.parametrize("argv, pattern", [
    (["--delay", "2"], r"delay_samples must be 0 or 1"),
    (["--filter-cutoff", "500"], r"Nyquist"),
    (["--mass", "0:1,0:1"], r"--mass gives 2 ranges"),
    (["--max-cells", "10"], r"--max-cells applies to the envelope"),
])
def test_bad_export_envelope_options_are_one_error_line(capsys, tmp_path, argv, pattern):
    out = tmp_path / "never"
    code, _, err = run(capsys, "export", "--rate", "1000", "--out", str(out), *argv)
    one_error(code, err, pattern)
    assert not out.exists()


# --------------------------------------------------------------------------------------------
# The command on the paper joint.
# --------------------------------------------------------------------------------------------

def cells(stdout: str) -> str:
    """The table's text with its rules as ``|``, whitespace collapsed (a wide console: one line per row)."""
    return " ".join(re.sub(r"\s*[│┃]\s*", " | ", stdout).split())


def svg_texts(path) -> list[str]:
    """The texts of a matplotlib SVG (drawn as paths, each preceded by a comment holding its text)."""
    return re.findall(r"<!-- (.*?) -->", path.read_text(encoding="utf-8"))


def test_a_stable_limb_box_and_its_figure(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("COLUMNS", "400")
    out = tmp_path / "env"
    code, stdout, err = run(capsys, "envelope", "--mass", "0:0.2", "--out", str(out), "--points", "6")
    assert code == 0, err
    text = cells(stdout)
    assert "| coupled stability over the box | stable with every environment of the box" in text
    assert "| port passivity of the sampled robot | not passive for continuous forces" in text
    assert "implies stability with every passive person |" in text
    assert "| held-force sampled passivity | passive" in text and "| for forces held over each sample |" in text
    assert "largest limb inertia" not in text  # named only when the box fails
    svg = out / "zwidth.svg"
    assert svg.is_file() and (out / "zwidth.png").stat().st_size > 0
    texts = svg_texts(svg)
    assert "environment stiffness [N·m/rad]" in texts and "environment mass [kg·m²]" in texts
    assert "declared box" in texts
    assert [t for t in texts if t.startswith("damping ")] == ["damping 0; green: stable at 1000 Hz"]


@pytest.fixture(scope="module")
def paper_controller() -> SS:
    """The controller ``admittance export --rate 1000`` writes for the default configuration."""
    from admittance.config import load_config
    from admittance.export import deploy
    from admittance.frontend import run_design

    dep = deploy(run_design(load_config(None)), RATE, measure_float=False)
    return SS(dep.A, dep.B, dep.C, dep.D)


@pytest.mark.slow
def test_the_paper_limb_box_fails_and_the_limits_are_tight(capsys, tmp_path, paper_controller, monkeypatch):
    monkeypatch.setenv("COLUMNS", "400")
    box = ["--mass", "0:1", "--damping", "0:5", "--stiffness", "0:1e3"]
    code, stdout, err = run(capsys, "envelope", *box, "--json", "--out", str(tmp_path / "env"))
    assert code == 0, err
    report = json.loads(stdout)
    env = report["envelope"]
    assert env["rate"] == RATE and env["delay_samples"] == 0 and env["filter"] is None
    assert env["environment"] == {"mass": [[0.0, 1.0]], "damping": [[0.0, 5.0]], "stiffness": [[0.0, 1000.0]]}
    c = env["coupled_stability"]
    assert c["verdict"] == "unstable"
    p = c["unstable_point"]
    dep = Deployment(RATE)
    rho = spectral_radius(paper(), paper_controller, dep, mass=p["mass"][0], damping=p["damping"][0],
                          stiffness=p["stiffness"][0])
    assert rho == pytest.approx(c["unstable_spectral_radius"], rel=1e-9) and rho > 1
    # The limits: stable just below the measured crossing, unstable just above; certified 1 % below it.
    m, k = c["limits"]["mass"], c["limits"]["stiffness"]
    assert 0.39 < m["crossing"] < 0.41  # issue #23: stable at 0.39, unstable at 0.41
    assert spectral_radius(paper(), paper_controller, dep, mass=0.999 * m["crossing"]) < 1
    assert spectral_radius(paper(), paper_controller, dep, mass=1.001 * m["crossing"]) > 1
    assert m["certified_verdict"] == "stable"
    assert m["certified_range"] == [[0.0, pytest.approx(0.99 * m["crossing"], rel=1e-12)]]
    assert spectral_radius(paper(), paper_controller, dep, stiffness=0.999 * k["crossing"]) < 1
    assert spectral_radius(paper(), paper_controller, dep, stiffness=1.001 * k["crossing"]) > 1
    assert k["crossing"] > 1e3 and k["certified_range"] == [[0.0, 1000.0]] and k["certified_verdict"] == "stable"
    assert env["port_passivity"]["verdict"] == "not passive" and env["port_passivity"]["margin"] < 0
    assert env["held_force_passivity"]["verdict"].startswith("passive")
    assert "for forces held over each sample" in env["held_force_passivity"]["assumes"]
    svg = tmp_path / "env" / "zwidth.svg"
    assert str(svg) in report["files"]
    texts = svg_texts(svg)
    assert [t for t in texts if t.startswith("damping ")] == [
        "damping 0; green: stable at 1000 Hz", "damping 2.5; green: stable at 1000 Hz",
        "damping 5; green: stable at 1000 Hz"]
    assert texts.count("environment mass [kg·m²]") == 3
    # The human table names the same limits.
    code, stdout, err = run(capsys, "envelope", *box)
    assert code == 0, err
    text = cells(stdout)
    assert "| coupled stability over the box | unstable with mass 0.5 kg·m², damping 2.5 N·m·s/rad, stiffness " \
           "500 N·m/rad" in text
    assert f"| largest limb inertia | certified stable on [0, {0.99 * m['crossing']:.4g}] kg·m²" in text
    assert "| largest contact stiffness | certified stable on [0, 1000] N·m/rad;" in text
    assert "wrote" not in text


# --------------------------------------------------------------------------------------------
# The export: with the envelope, its block; without, what it wrote before.
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def paper_design():
    from admittance.config import load_config
    from admittance.frontend import run_design

    return run_design(load_config(None))


def test_export_states_the_envelope_and_adds_nothing_else(tmp_path, paper_design):
    from admittance.export import HEADER, JSON_FILE, export

    box = EnvironmentBox(mass=(0.0, 0.1), damping=(1.0, 1.0), stiffness=(0.0, 0.0))
    dep = Deployment(RATE, delay_samples=1)
    plain_c = export(paper_design, RATE, tmp_path / "c0")
    env_c = export(paper_design, RATE, tmp_path / "c1", environment=box, deployment=dep)
    export(paper_design, RATE, tmp_path / "j0", format="json")
    export(paper_design, RATE, tmp_path / "j1", format="json", environment=box, deployment=dep)
    assert plain_c.controller.envelope is None and env_c.controller.envelope is not None
    # JSON: certificates.envelope with the declared rate, delay, filter and box, and each verdict with its margins.
    j0 = json.loads((tmp_path / "j0" / JSON_FILE).read_text())
    j1 = json.loads((tmp_path / "j1" / JSON_FILE).read_text())
    assert "envelope" not in j0["certificates"]
    e = j1["certificates"].pop("envelope")
    assert j1 == j0  # nothing else changed
    assert (e["rate"], e["delay_samples"], e["filter"]) == (RATE, 1, None)
    assert e["environment"] == {"mass": [[0.0, 0.1]], "damping": [[1.0, 1.0]], "stiffness": [[0.0, 0.0]]}
    assert e["coupled_stability"]["verdict"] == "stable" and e["coupled_stability"]["certified_cells"] > 0
    assert e["coupled_stability"]["worst_spectral_radius"] < 1
    assert e["port_passivity"]["verdict"] == "not passive" and e["port_passivity"]["margin"] < 0
    assert e["held_force_passivity"]["margin"] == j0["certificates"]["sampled_passivity"]["margin"]
    assert "without the delay" not in e["held_force_passivity"]["assumes"] and "no computational delay" in \
        e["held_force_passivity"]["assumes"]
    # The header: the same verdicts in its comment block; without that block, the header without the envelope.
    h0 = (tmp_path / "c0" / HEADER).read_text()
    h1 = (tmp_path / "c1" / HEADER).read_text()
    block = re.search(r" \* Deployed loop \(admittance envelope.*?\n(?= \* Problem SHA-256)", h1, re.S).group(0)
    assert h1.replace(block, "") == h0
    flat = " ".join(block.replace(" * ", " ").split())
    assert "1 sample(s) of delay" in flat and "mass [0, 0.1] kg·m²" in flat
    assert "coupled stability over the box: stable with every environment of the box" in flat
    assert "port passivity of the sampled robot: not passive" in flat
    assert "without the delay and the filter, which that test does not model" in flat
    for name in ("admittance_controller.c",):
        assert (tmp_path / "c0" / name).read_bytes() == (tmp_path / "c1" / name).read_bytes()


def test_export_refuses_a_deployment_at_another_rate(tmp_path, paper_design):
    from admittance.export import export

    with pytest.raises(InvalidInputError, match="deployment runs at 500 Hz; the controller is exported at 1000 Hz"):
        export(paper_design, RATE, tmp_path / "x", deployment=Deployment(500.0))


def test_export_command_without_envelope_prints_no_envelope(capsys, tmp_path):
    code, stdout, err = run(capsys, "export", "--rate", "1000", "--out", str(tmp_path / "a"), "--format", "json")
    assert code == 0, err
    assert "envelope" not in stdout
    j = json.loads((tmp_path / "a" / "admittance_controller.json").read_text())
    assert "envelope" not in j["certificates"]
    code, stdout, err = run(capsys, "export", "--rate", "1000", "--out", str(tmp_path / "b"), "--format", "json",
                            "--mass", "0:0.1")
    assert code == 0, err
    assert "envelope: coupled stability over the box: stable" in stdout
    j = json.loads((tmp_path / "b" / "admittance_controller.json").read_text())
    assert j["certificates"]["envelope"]["environment"]["mass"] == [[0.0, 0.1]]
    assert np.isfinite(j["certificates"]["envelope"]["port_passivity"]["margin"])


@pytest.mark.slow
def test_the_report_shows_the_envelope_only_when_declared(paper_design):
    pytest.importorskip("jinja2")
    from admittance.config import load_config
    from admittance.report import build_report

    cfg = load_config(None)
    box = EnvironmentBox(mass=(0.0, 0.1), damping=(0.0, 0.0), stiffness=(0.0, 0.0))
    with_env = build_report(cfg, design=paper_design, environment=box, deployment=Deployment(RATE, delay_samples=1))
    html = with_env.html
    section = html.split('<h3 id="envelope">', 1)[1].split("</table>", 1)[0]
    assert "1 sample(s) of delay" in section and "mass [0, 0.1] kg·m²" in section
    for verdict in ("coupled stability over the box", "port passivity of the sampled robot",
                    "held-force sampled passivity"):
        assert f"<td>{verdict}</td>" in section
    assert "for forces held over each sample; without the delay and the filter" in section
    assert with_env.deployed.envelope is not None
    assert 'id="envelope"' not in build_report(cfg, design=paper_design).html


@pytest.mark.slow
def test_plot_draws_the_zwidth_map_only_with_the_envelope_options(capsys, tmp_path):
    code, stdout, err = run(capsys, "plot", "--out", str(tmp_path / "a"), "--stiffness", "0:2000", "--points", "5")
    assert code == 0, err
    svg = tmp_path / "a" / "zwidth.svg"
    assert f"wrote {svg}" in stdout and (tmp_path / "a" / "fig7_bode.svg").is_file()
    texts = svg_texts(svg)
    assert "environment stiffness [N·m/rad]" in texts and "environment mass [kg·m²]" in texts
    code, stdout, err = run(capsys, "plot", "--out", str(tmp_path / "b"))
    assert code == 0, err
    assert "zwidth.svg" not in stdout and not (tmp_path / "b" / "zwidth.svg").exists()
