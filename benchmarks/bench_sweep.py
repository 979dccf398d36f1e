"""Sweep throughput: cases per second at 1 and 2 workers, locally and on a Dask LocalCluster.

The workload is the paper example's ``evaluate`` sweep of the issue: payload -2..2 kg (10 values),
friction (damping scale) 0.5..1.5 (10), sampling rate 200 Hz..2 kHz (10, log-spaced) = 1,000 cases
(``--quick``: a 2 x 2 x 2 grid). Every timing is the wall time a user sees from ``run_sweep`` to
its return, after one small untimed sweep that starts the fork server (local) or imports the package
in the Dask workers (the LocalCluster's own start-up is excluded too: it stands for an existing cluster).

Rows (peers are the same sweep at one worker, in the same run):

* the command a user runs, end to end (``python -m admittance sweep --grid ... --workers W``, a fresh
  process: imports, the nominal design, the workers' start-up, rows, summary and figures included),
  2 workers against 1 worker: speed-up, target >= 1.7x; 1- and 2-worker runs interleaved, the medians
  of ``ROUNDS`` of each and the median of the per-round ratios, with the load average before and after;
  and, robust to the machine's load (every process slows down alike), the serial fraction ``s`` of the
  1-worker run (its wall time less its cases' own compute times, over its wall time) and the speed-up
  Amdahl's law gives on two free cores, ``1 / (s + (1 - s) / 2)``; and the peer that says what the
  machine gives: two independent busy loops against one, before and after each round (2 on two
  free cores, about 1 when other jobs hold a core), and the sweep's speed-up over it (1: the sweep
  is as parallel as two independent processes are on the machine at that time);
* local pool from Python in steady state (fork server warm, design given), 2 workers against 1;
* LocalCluster, 2 worker processes against 1: speed-up;
* the 1,000 cases with 2 local workers: target < 60 s;
* Dask overhead per task: ``(wall x workers - sum of the tasks' own compute times) / tasks`` on the
  2-worker LocalCluster, against the mean task time; target < 20 %.

The machine is shared: the speed-ups are ratios measured in the same run, under whatever load there is.
``busy workers`` (the tasks' summed wall times over the sweep's) says how many tasks ran at once on
average: about 2 with 2 workers means the sweep kept both busy, and a speed-up below that means the
cores were not free (each task took longer).
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _harness import row


def _cases(quick: bool):
    from admittance.sweep import grid_cases

    n = 2 if quick else 10
    return grid_cases({"payload": list(np.linspace(-2.0, 2.0, n)), "damping_scale": list(np.linspace(0.5, 1.5, n)),
                       "rate": list(np.geomspace(200.0, 2000.0, n))})


#: Interleaved 1-worker / 2-worker rounds of the end-to-end command (quick: 1).
ROUNDS = 5
GRID = ("--grid", "payload=-2:2:10", "--grid", "damping_scale=0.5:1.5:10", "--grid", "rate=200:2000:10:log")
QUICK_GRID = ("--grid", "payload=-2:2:2", "--grid", "damping_scale=0.5:1.5:2", "--grid", "rate=200:2000:2:log")


def _command(tmp: Path, name: str, workers: int, quick: bool) -> tuple[float, float]:
    """Wall time of ``admittance sweep`` in a fresh process, as a user runs it (figures included),
    and the sum of its cases' own compute times (the ``wall_time`` column)."""
    from admittance.sweep.run import read_rows

    out = tmp / name
    cmd = [sys.executable, "-m", "admittance", "sweep", *(QUICK_GRID if quick else GRID), "--workers", str(workers),
           "--out", str(out), "--json"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, timeout=900)
    wall = time.perf_counter() - t0
    work = sum(r["wall_time"] for r in read_rows(out / "results.csv"))
    shutil.rmtree(out, ignore_errors=True)
    return wall, work


#: A pure-Python busy loop (about 1 s; a tenth with --quick): what two processes can get from the machine.
_LOOP = "s = 0\nfor i in range({n}):\n    s += i"


def _parallelism(quick: bool = False) -> float:
    """Speed-up two independent busy processes get over one, now (2 on two free cores, 1 on one)."""
    loop = _LOOP.format(n=1_500_000 if quick else 15_000_000)

    def run(k: int) -> float:
        t0 = time.perf_counter()
        procs = [subprocess.Popen([sys.executable, "-c", loop]) for _ in range(k)]
        for p in procs:
            p.wait()
        return time.perf_counter() - t0

    return 2.0 * run(1) / run(2)


def end_to_end(quick: bool, rounds: int | None = None) -> dict:
    """The end-to-end speed-up row: interleaved 1-/2-worker runs of the command, medians."""
    rounds = (1 if quick else ROUNDS) if rounds is None else rounds
    tmp = Path(tempfile.mkdtemp(prefix="bench-sweep-cli-"))
    load0 = os.getloadavg()
    t1, t2, serial, par = [], [], [], []
    try:
        for i in range(rounds):
            par.append(_parallelism(quick))
            wall, work = _command(tmp, f"w1-{i}", 1, quick)
            t1.append(wall)
            serial.append((wall - work) / wall)  # what the one worker did not spend on cases
            t2.append(_command(tmp, f"w2-{i}", 2, quick)[0])
            par.append(_parallelism(quick))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    load1 = os.getloadavg()
    m1, m2 = statistics.median(t1), statistics.median(t2)
    ratio = statistics.median([a / b for a, b in zip(t1, t2)])
    s = statistics.median(serial)
    n = 8 if quick else 1000
    return row("sweep command end to end, 2 workers", f"{n} cases", m2, {"1 worker": m1},
               accuracy={"median round ratio": ratio, "rounds": rounds, "load before": load0[0],
                         "load after": load1[0], "1 worker runs": t1, "2 worker runs": t2,
                         "serial fraction (1 worker)": s, "Amdahl speed-up, 2 free cores": 1.0 / (s + (1.0 - s) / 2),
                         "machine parallelism (2 busy loops)": statistics.median(par),
                         "speed-up / machine parallelism": ratio / statistics.median(par)},
               target=">= 1.7x (speed-up)", met=(ratio >= 1.7) if not quick else None,
               note=f"fresh process per run, interleaved; load average {load0[0]:.2f} -> {load1[0]:.2f} "
                    "(2 cores shared with other jobs)")


def _run(cases, tmp: Path, name: str, **kw):
    from admittance.sweep import run_sweep

    out = tmp / name
    t0 = time.perf_counter()
    res = run_sweep(None, cases, out=out, figures=False, progress=False, **kw)
    wall = time.perf_counter() - t0
    shutil.rmtree(out, ignore_errors=True)
    assert not any(r["error"] for r in res.rows), [r["error"] for r in res.rows if r["error"]][:3]
    return wall, res


#: Both environments (``benchmarks/run.py``): the README quotes the default one.
ENVIRONMENTS = ("one", "default")


def rows(quick: bool) -> list[dict]:
    from admittance.examples import paper
    from admittance.sweep import FixedDesign
    from admittance.synthesis import design

    cases = _cases(quick)
    n = len(cases)
    fixed = FixedDesign.from_design(design(paper()))  # the same design for every run, outside the timings
    tmp = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    out = [end_to_end(quick)]
    try:
        batch = 2 if quick else 20
        warm = _cases(True)  # start the fork server / import in the Dask workers once, untimed (steady state)
        _run(warm, tmp, "warm", workers=2, design=fixed, batch=2)
        t1, _ = _run(cases, tmp, "local1", workers=1, design=fixed, batch=batch)
        t2, r2 = _run(cases, tmp, "local2", workers=2, design=fixed, batch=batch)
        out.append(row("sweep evaluate, local 2 workers", f"{n} cases", t2, {"1 worker": t1},
                       accuracy={"cases/s": n / t2, "cases/s 1 worker": n / t1,
                                 "busy workers": sum(r2.task_seconds) / t2}, target="speed-up (steady state)",
                       note="fork server warm, design given; machine shared with other jobs"))
        out.append(row("sweep evaluate 1000 paper cases", f"{n} cases", t2, {},
                       target="< 60 s, 2 local workers", met=(t2 < 60.0) if n >= 1000 else None,
                       note="" if n >= 1000 else "quick: not the target size"))
        try:
            from distributed import LocalCluster
        except ImportError:
            return out
        with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None) as c1:
            _run(warm, tmp, "warm1", scheduler=c1.scheduler_address, design=fixed, batch=2)
            d1, _ = _run(cases, tmp, "dask1", scheduler=c1.scheduler_address, design=fixed, batch=batch)
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None) as c2:
            _run(warm, tmp, "warm2", scheduler=c2.scheduler_address, design=fixed, batch=2)
            d2, res = _run(cases, tmp, "dask2", scheduler=c2.scheduler_address, design=fixed, batch=batch)
        out.append(row("sweep evaluate, LocalCluster 2 workers", f"{n} cases", d2, {"1 worker": d1},
                       accuracy={"cases/s": n / d2, "cases/s 1 worker": n / d1,
                                 "busy workers": sum(res.task_seconds) / d2}, target="speed-up",
                       note="machine shared with other jobs"))
        tasks = res.task_seconds
        per_task = max(0.0, (d2 * 2 - sum(tasks)) / len(tasks))
        mean_task = sum(tasks) / len(tasks)
        out.append(row("Dask overhead per task", f"{len(tasks)} tasks of {batch}", per_task,
                       {"mean task time": mean_task}, accuracy={"overhead/task": per_task / mean_task},
                       target="< 20% of the task time", met=per_task < 0.2 * mean_task,
                       note="includes connecting and idle time at the end"))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


if __name__ == "__main__":  # the end-to-end row alone: python benchmarks/bench_sweep.py [ROUNDS]
    import json

    print(json.dumps(end_to_end(False, int(sys.argv[1]) if len(sys.argv) > 1 else None), indent=1))
