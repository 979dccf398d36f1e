"""Run every benchmark, print one table, write out/bench.json (``make bench``).

Usage: ``python benchmarks/run.py [--quick] [--only NAME ...] [--out out/bench.json]``.
"""

from __future__ import annotations

import os

# Every problem here is small (n <= 200): one BLAS thread is fastest, and on a loaded 2-core machine a
# spinning second OpenBLAS thread slowed a 10-state H-infinity norm 250-fold. Set before any BLAS loads
# (numpy, scipy, slycot, cvxpy each bring their own copy); ours and the peers run under the same limit.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import importlib
import json
import math
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def _blas() -> list[dict]:
    try:
        from threadpoolctl import threadpool_info

        return [{k: v for k, v in d.items() if k in ("internal_api", "version", "num_threads", "architecture")}
                for d in threadpool_info()]
    except ImportError:  # a test-extra dependency; report its absence rather than fail
        return [{"internal_api": "unknown (threadpoolctl not installed)"}]


def _fmt(x: float) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.3g}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="one tiny case per benchmark, once (for the tests)")
    ap.add_argument("--only", nargs="*", default=None, help="benchmark module names, e.g. bench_simulation")
    ap.add_argument("--out", default=str(HERE.parent / "out" / "bench.json"))
    args = ap.parse_args(argv)
    names = args.only or sorted(p.stem for p in HERE.glob("bench_*.py"))
    rows = []
    t0 = time.perf_counter()
    for name in names:
        mod = importlib.import_module(name)
        rows.extend(mod.rows(args.quick))
    header = f"{'task':<34} {'size':<16} {'ours [s]':>9} {'peers [s]':<44} {'ratio':>7}  {'accuracy':<34} target"
    print(header)
    print("-" * len(header))
    for r in rows:
        peers = ", ".join(f"{k} {_fmt(v)}" for k, v in r["peers"].items())
        acc = ", ".join(f"{k} {v:.1e}" if isinstance(v, float) else f"{k} {v}" for k, v in r["accuracy"].items())
        met = {True: "met", False: "MISSED", None: ""}[r["met"]]
        print(f"{r['task']:<34} {r['size']:<16} {_fmt(r['ours']):>9} {peers:<44} {_fmt(r['ratio']):>7}  {acc:<34} "
              f"{r['target']} {met}" + (f"  [{r['note']}]" if r.get("note") else ""))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    import numpy

    meta = {"python": platform.python_version(), "numpy": numpy.__version__, "machine": platform.machine(),
            "blas": _blas(), "blas_threads_env": os.environ.get("OPENBLAS_NUM_THREADS"), "quick": args.quick,
            "seconds": time.perf_counter() - t0}
    out.write_text(json.dumps({"meta": meta, "rows": rows}, indent=2, default=float) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
