"""The README's set-up commands are the ones the Makefile and CI run."""

import os
import re
import subprocess
import sys
from pathlib import Path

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
    # The README shows the human output of `admittance design`; its stable rows must be what the CLI prints.
    from admittance.cli import main

    monkeypatch.setenv("COLUMNS", "120")
    assert main(["design"]) == 0
    actual = capsys.readouterr().out
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text.split("$ admittance design\n", 1)[1].split("```", 1)[0]
    labels = ("F  (state feedback)", "L  (observer)", "||T_z1w2||_inf (exact)", "gamma  (gamma_opt)",
              "||T_z1w1||_inf with Q", "||T_z1w1||_inf without Q", "exact passivity test", "Assumption 1 ")
    rows = [ln for ln in block.splitlines() if any(lab in ln for lab in labels)]
    assert len(rows) == len(labels)
    for ln in rows:
        assert ln in actual, ln
