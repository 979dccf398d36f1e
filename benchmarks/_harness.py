"""Shared benchmark helpers: median timing after warm-up, result rows, the table and the JSON file.

Every benchmark module ``bench_*.py`` exposes ``rows(quick: bool) -> list[dict]``; each row has

    task, size, ours [s], peers {name: seconds}, ratio (best peer / ours),
    accuracy {name: value}, target (text), met (bool or None).

``benchmarks/run.py`` (``make bench``) collects them, prints one table and writes ``out/bench.json``
with the BLAS that numpy uses (threadpoolctl). Timings are never asserted by the test suite; the tests
only run ``run.py --quick`` once so that the benchmarks keep working.
"""

from __future__ import annotations

import os
import statistics
import time
from typing import Any, Callable

#: The variables by which a BLAS thread count is set (all removed in the default environment).
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                    "BLIS_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")


def child_env(mode: str) -> dict[str, str]:
    """The environment of a benchmark child: ``"one"`` (one BLAS thread) or ``"default"`` (no thread variable).

    Other variables (OPENBLAS_CORETYPE, OPENBLAS_L2_SIZE included) are passed on unchanged.
    """
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    if mode == "one":
        env.update({"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})
    return env


def median_time(fn: Callable[[], Any], *, repeat: int = 5, warmup: int = 1, budget: float = 60.0) -> float:
    """Median wall time of ``fn()`` over ``repeat`` runs after ``warmup`` runs (fewer if over ``budget`` s)."""
    for _ in range(warmup):
        fn()
    times = []
    start = time.perf_counter()
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        if time.perf_counter() - start > budget:
            break
    return statistics.median(times)


def row(task: str, size: str, ours: float, peers: dict[str, float], *, accuracy: dict[str, float] | None = None,
        target: str = "", met: bool | None = None, note: str = "") -> dict[str, Any]:
    """One table row; ``ratio`` is the fastest peer's time over ours (> 1: we are faster)."""
    finite = [t for t in peers.values() if t == t and t != float("inf")]
    ratio = (min(finite) / ours) if finite and ours > 0 else float("nan")
    return {"task": task, "size": size, "ours": ours, "peers": peers, "ratio": ratio,
            "accuracy": accuracy or {}, "target": target, "met": met, "note": note}
