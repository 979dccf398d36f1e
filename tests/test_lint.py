"""Ruff and mypy, run as tests so that ``make test`` keeps the code clean (their settings: pyproject.toml).

Each test is skipped, with the reason, when its tool is not installed (both are in the ``test`` extra).
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys

import pytest

from _problems import ROOT


def _run(tool: str, *args: str) -> subprocess.CompletedProcess[str]:
    if importlib.util.find_spec(tool) is None:
        pytest.skip(f"{tool} is not installed (pip install -e '.[test]')")
    return subprocess.run([sys.executable, "-m", tool, *args], cwd=ROOT, capture_output=True, text=True, timeout=600)


def test_ruff_is_clean():
    res = _run("ruff", "check", "--no-fix", "src", "tests", "scripts", "benchmarks")
    assert res.returncode == 0, res.stdout + res.stderr


@pytest.mark.slow
def test_mypy_is_clean():
    # The public modules listed in [tool.mypy] files, with the stricter options of its overrides.
    res = _run("mypy")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "Success" in res.stdout
