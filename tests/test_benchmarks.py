"""The benchmarks keep working: ``benchmarks/run.py --quick`` runs every benchmark once on tiny cases.

No timing is asserted here (timings are what ``make bench`` reports); only that each benchmark runs,
produces rows with its peers measured in the same run, and writes the JSON table.
"""

import json
import subprocess
import sys

import pytest

from _problems import ROOT


@pytest.mark.slow
def test_quick_benchmarks_run(tmp_path):
    out = tmp_path / "bench.json"
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "run.py"), "--quick", "--out", str(out)],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    data = json.loads(out.read_text())
    assert data["meta"]["quick"] is True and data["meta"]["blas"]
    tasks = {r["task"] for r in data["rows"]}
    for expected in ("H-inf norm 3x3, D != 0", "passivity test + indices", "simulate paper scenario (4 ctrl)",
                     "complete design + all checks", "CLI start-up: admittance --help",
                     "sweep evaluate, local 2 workers"):
        assert expected in tasks, tasks
    for r in data["rows"]:
        if r["task"] != "complete design: growth exponent":
            assert r["ours"] > 0 and r["ours"] == r["ours"], r
    assert "task" in proc.stdout.splitlines()[0]
