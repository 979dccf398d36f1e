"""Command-line start-up, cold: ``admittance --help`` and ``admittance design`` on the paper example.

Peer: ``python -c "import control"`` in the same run. Targets: ``--help`` < 0.5 s, cold design < 2.5 s.
Each command runs in a fresh process (median of several runs).
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

from _harness import row

EXE = str(Path(sys.executable).with_name("admittance"))


def _wall(cmd: list[str], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def rows(quick: bool) -> list[dict]:
    repeat = 1 if quick else 5
    t_import = _wall([sys.executable, "-c", "import control"], repeat)
    t_help = _wall([EXE, "--help"], repeat)
    t_design = _wall([EXE, "design", "--json"], repeat)
    return [
        row("CLI start-up: admittance --help", "cold", t_help, {"python -c 'import control'": t_import},
            target="< 0.5 s", met=None if quick else t_help < 0.5),
        row("CLI: admittance design (paper)", "cold", t_design, {"python -c 'import control'": t_import},
            target="< 2.5 s", met=None if quick else t_design < 2.5),
    ]
