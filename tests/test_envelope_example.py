"""The envelope design from the command line (issue #23 items 3-5): examples/paper_limb_envelope.toml designed, saved,
swept over its declared box at the rate, against the nominal design on the same grid; the README's figures.
"""

from __future__ import annotations

import json
import re

import pytest

from _problems import EXAMPLES, ROOT
from admittance.cli import main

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
