"""The envelope design from the command line (issue #23 items 3-5): examples/paper_limb_envelope.toml designed, saved,
swept over its declared box at the rate, against the nominal design on the same grid; the README's figures.
"""

from __future__ import annotations

import json
import re

import pytest

from _problems import EXAMPLES, ROOT
from admittance.cli import main
from test_readme import among

GRID = ["--grid", "payload=-2:2:5", "--grid", "damping_scale=0.5:1.5:5", "--grid", "env_mass=0:0.6:7",
        "--grid", "rate=1000"]


@pytest.fixture(scope="module")
def limb_design(tmp_path_factory):
    d = tmp_path_factory.mktemp("limb")
    saved = d / "d.json"
    assert main(["design", str(EXAMPLES / "paper_limb_envelope.toml"), "--save", str(saved), "--json"]) == 0
    return saved, json.loads(saved.read_text())


@pytest.mark.slow
def test_the_envelope_design_is_certified_and_priced(limb_design, capsys):
    _, report = limb_design
    env = report["envelope"]
    assert env["certified"] is True
    assert env["rate"] == 1000.0 and env["delay_samples"] == 0
    assert all(m["verdict"] == "certified" for m in env["members"])
    price = env["price"]
    assert price["hinf_z1w2_nominal"] == pytest.approx(3.9998, rel=1e-4)
    # the README's price: ||T_z1w2|| 3.9998 -> 140.197 (x35.1)
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    stated = re.search(r"\|\|T_z1w2\|\|_inf ([0-9.]+) \(nominal\)\n-> ([0-9.]+) \(x([0-9.]+)\)", text)
    assert stated, "the README's envelope design block"
    assert float(stated.group(1)) == pytest.approx(price["hinf_z1w2_nominal"], abs=5e-5)
    # a point of a convex program's optimal set at the bisected bound: its digits move with the CPU (1e-3)
    assert float(stated.group(2)) == pytest.approx(price["hinf_z1w2_envelope"], rel=1e-3)
    assert float(stated.group(3)) == pytest.approx(price["ratio"], rel=2e-3)


@pytest.mark.slow
def test_the_sweep_of_the_declared_box_passes_everywhere_on_the_envelope_design(limb_design, tmp_path, capsys):
    saved, _ = limb_design
    fractions = {}
    for name, cfg, extra in (("envelope", "paper_limb_envelope.toml", ["--design", str(saved)]), ("nominal", "paper.toml", [])):
        capsys.readouterr()
        assert main(["sweep", str(EXAMPLES / cfg), *extra, *GRID, "--out", str(tmp_path / name), "--workers", "2",
                     "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["cases"] == 175
        fractions[name] = out["fractions"]
    assert fractions["envelope"]["passive"] == 1.0 and fractions["envelope"]["sampled_coupled_stable"] == 1.0
    nominal = fractions["nominal"]
    assert nominal["sampled_coupled_stable"] < 1.0  # the nominal design fails on the same box
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    m = re.search(r"nominal design of `examples/paper.toml` on the same grid is ([0-9.]+) %\npassive and ([0-9.]+) % "
                  r"sampled-coupled-stable", text)
    assert m, "the README's sweep sentence"
    assert float(m.group(1)) == pytest.approx(100 * nominal["passive"], abs=0.05)
    assert float(m.group(2)) == pytest.approx(100 * nominal["sampled_coupled_stable"], abs=0.05)


# --------------------------------------------------------------------------------------------
# examples/paper_envelope.toml: the full box with a passivity index of 1.
# --------------------------------------------------------------------------------------------

FULL_GRID = ["--grid", "payload=-2:2:3", "--grid", "damping_scale=0.5:1.5:3", "--grid", "env_mass=0:1:5",
             "--grid", "env_damping=0:5:3", "--grid", "env_stiffness=0:1000:5", "--grid", "rate=1000"]


@pytest.fixture(scope="module")
def full_design(tmp_path_factory):
    """``design --save`` of examples/paper_envelope.toml with the box certificate skipped.

    The certificate itself (five boxes, about 83,000 cells on the worst plant, ten minutes) is the bench row
    ``paper envelope design (issue #23 box)``; here the gains, which do not depend on it, are checked against
    hand-built loops and the README's sweep.
    """
    import math

    from admittance.envelope import design as envelope_design
    from admittance.envelope.coverage import BoxStability

    mp = pytest.MonkeyPatch()
    mp.setattr(envelope_design, "box_stability", lambda problem, K, dep, box, **kw: BoxStability(
        "stable", box, dep, 0, 0, None, math.nan, (), 0.0))
    try:
        d = tmp_path_factory.mktemp("full")
        saved = d / "d.json"
        assert main(["design", str(EXAMPLES / "paper_envelope.toml"), "--save", str(saved), "--json"]) == 0
    finally:
        mp.undo()
    return saved, json.loads(saved.read_text())


@pytest.mark.slow
def test_the_full_box_gains_are_stable_and_passive_on_hand_built_loops(full_design):
    import numpy as np

    from admittance.controller import assemble_controller, sampled_controller
    from admittance.examples import paper
    from admittance.synthesis import design
    from test_envelope_design import hand_admittance, hand_radius, joint

    _, report = full_design
    env = report["envelope"]
    assert env["index"] == 1.0 and env["environment"][0] == {"mass": [0.0, 1.0], "damping": [0.0, 5.0],
                                                           "stiffness": [0.0, 1000.0]}
    assert all(m["verdict"] == "certified" and m["output_index"] >= 1.0 for m in env["members"])
    Fd, Fw2 = np.array(env["Fd"]), np.array(env["Fw2"])
    nom = design(paper())
    p = paper()
    K = assemble_controller(p, nom.nominal.F, nom.nominal.L, Fd, Fw2, nom.robust.Q)
    Kd = sampled_controller(p, nom.nominal.F, nom.nominal.L, Fd, Fw2, nom.robust.Q, 1e-3)
    ws = np.logspace(-3, 5, 2000)
    worst = 0.0
    for pay in (-2.0, 0.0, 2.0):
        for fr in (0.5, 1.0, 1.5):
            mbk = joint(pay, fr)
            assert (1 / hand_admittance(K, mbk, ws)).real.min() >= 1.0 * (1 - 1e-6), (pay, fr)  # the index
            for mh in np.linspace(0.0, 1.0, 6):
                for dh in (0.0, 2.5, 5.0):
                    for kh in (0.0, 10.0, 100.0, 500.0, 1000.0):
                        r = hand_radius(Kd, mbk, mh, dh, kh)
                        worst = max(worst, r)
                        assert r < 1.0, (pay, fr, mh, dh, kh, r)
    # The README's figures of this design.
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text[text.index("$ admittance design examples/paper_envelope.toml"):]
    stated = re.search(r"\|\|T_z1w2\|\|_inf ([0-9.]+) \(nominal\)\n-> ([0-9.]+) \(x([0-9.]+)\); \|\|F_w2\|\| = ([0-9.]+)",
                       block)
    assert stated, "the README's full-box design block"
    # The kernels land on different points of the vertex program's optimal set, and the move to the index and the
    # bisection make the difference large: the README states the value under the kernels measured (Haswell = Zen,
    # Sandybridge = Excavator, Prescott (reported "Katmai"); Nehalem lands inside that range). Under another kernel
    # the verdicts above are what is checked, not the digits.
    from threadpoolctl import threadpool_info

    kernels = {i.get("architecture") for i in threadpool_info() if i.get("internal_api") == "openblas"}
    if not kernels <= {"Haswell", "Sandybridge", "Katmai", "Prescott", "Nehalem"}:
        return
    spread = re.search(r"\(Sandybridge ([0-9.]+), Prescott ([0-9.]+); `\|\|F_w2\|\|` ([0-9.]+) and ([0-9.]+)\)", text)
    assert spread, "the README's spread of the full-box design"
    among((stated.group(2), spread.group(1), spread.group(2)), env["price"]["hinf_z1w2_envelope"])
    among((stated.group(4), spread.group(3), spread.group(4)), float(np.linalg.norm(Fw2, 2)))


@pytest.mark.slow
def test_the_readme_sweep_of_the_full_box_passes_everywhere(full_design, tmp_path, capsys):
    saved, _ = full_design
    fractions = {}
    for name, cfg, extra in (("envelope", "paper_envelope.toml", ["--design", str(saved)]), ("nominal", "paper.toml", [])):
        capsys.readouterr()
        assert main(["sweep", str(EXAMPLES / cfg), *extra, *FULL_GRID, "--out", str(tmp_path / name), "--workers",
                     "2", "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["cases"] == 675
        fractions[name] = out["fractions"]
    assert fractions["envelope"]["passive"] == 1.0 and fractions["envelope"]["sampled_coupled_stable"] == 1.0
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    m = re.search(r"nominal design of `examples/paper.toml` on the same grid\nis ([0-9.]+) % passive and ([0-9.]+) % "
                  r"sampled-coupled-stable", text)
    assert m, "the README's full-box sweep sentence"
    assert float(m.group(1)) == pytest.approx(100 * fractions["nominal"]["passive"], abs=0.05)
    assert float(m.group(2)) == pytest.approx(100 * fractions["nominal"]["sampled_coupled_stable"], abs=0.05)


@pytest.mark.slow
def test_the_envelope_command_draws_the_nominal_design_beside_the_envelope_design(tmp_path, monkeypatch, capsys):
    import numpy as np

    from admittance.cli import envelope as envelope_cli

    drawn = {}
    real = envelope_cli.write_zwidth_comparison

    def spy(maps, units, directory):
        drawn.update(maps)
        return real(maps, units, directory)

    monkeypatch.setattr(envelope_cli, "write_zwidth_comparison", spy)
    assert main(["envelope", str(EXAMPLES / "paper_limb_envelope.toml"), "--out", str(tmp_path), "--points", "12"]) == 0
    for ext in ("png", "svg"):
        assert (tmp_path / f"zwidth_compare.{ext}").stat().st_size > 0
    (nl, nmap), (el, emap) = drawn.items()
    assert nl.startswith("nominal design") and el.startswith("envelope design")
    assert np.array_equal(nmap.mass, emap.mass) and np.array_equal(nmap.stiffness, emap.stiffness)
    # At a limb of 0.6 kg m^2 with no contact the nominal design is unstable and the envelope design stable.
    i = int(np.argmin(abs(nmap.mass - 0.6)))
    assert nmap.spectral_radius[0][i, 0] > 1.0 > emap.spectral_radius[0][i, 0]
