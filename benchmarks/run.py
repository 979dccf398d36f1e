"""Run every benchmark, print one table, write out/bench.json (``make bench``).

Usage: ``python benchmarks/run.py [--quick] [--only NAME ...] [--out out/bench.json]``.

The benchmarks run twice, each time in a child process with a controlled environment:

* ``one thread``: OPENBLAS_NUM_THREADS = OMP_NUM_THREADS = MKL_NUM_THREADS = 1, every row (the
  peers run under the same limit, so these ratios compare the algorithms);
* ``default``: no thread variable at all, as a user runs it, for the key rows (each module's
  ``key_rows``, or the modules whose ``ENVIRONMENTS`` name it): there the library's own thread policy
  (``admittance._threads``) decides, and the peers run with their libraries' default threads.

The table shows both columns side by side. Peers and ours are always timed in the same process, one
after the other; the two environments run one after the other, so on a machine loaded by other jobs
compare ratios, not absolute times.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _harness import THREAD_VARIABLES, child_env  # noqa: E402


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


def _collect(mode: str, names: list[str], quick: bool) -> list[dict]:
    """Rows of the named modules for one environment (run inside that environment's child)."""
    rows = []
    for name in names:
        mod = importlib.import_module(name)
        envs = getattr(mod, "ENVIRONMENTS", ("one", "default") if hasattr(mod, "key_rows") else ("one",))
        if mode not in envs:
            continue
        fn = mod.key_rows if (mode == "default" and hasattr(mod, "key_rows")) else mod.rows
        for r in fn(quick):
            r["environment"] = mode
            rows.append(r)
    return rows


def _child(mode: str, names: list[str], quick: bool) -> dict:
    """Start the child for ``mode`` and return its rows and metadata."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "rows.json"
        cmd = [sys.executable, str(Path(__file__).resolve()), "--child", mode, "--child-out", str(out),
               "--only", *names] + (["--quick"] if quick else [])
        proc = subprocess.run(cmd, env=child_env(mode), stdout=sys.stderr)
        if proc.returncode != 0:
            raise SystemExit(f"error: the {mode!r} benchmark child failed (exit {proc.returncode})")
        return json.loads(out.read_text())


def _print(rows: list[dict], default_rows: list[dict]) -> None:
    by_key = {(r["task"], r["size"]): r for r in default_rows}
    header = (f"{'task':<34} {'size':<16} {'ours 1t [s]':>11} {'peers 1t [s]':<44} {'ratio':>7}  "
              f"{'default [s]':>11} {'ratio':>7} {'dflt/1t':>7}  {'accuracy':<34} target")
    print(header)
    print("-" * len(header))
    shown = set()
    for r in rows + [d for d in default_rows if (d["task"], d["size"]) not in {(x["task"], x["size"]) for x in rows}]:
        key = (r["task"], r["size"])
        if key in shown:
            continue
        shown.add(key)
        one = r if r["environment"] == "one" else None
        d = by_key.get(key)
        peers = ", ".join(f"{k} {_fmt(v)}" for k, v in (one or r)["peers"].items()) if one else ""
        acc = ", ".join(f"{k} {v:.1e}" if isinstance(v, float) else f"{k} {v}" for k, v in r["accuracy"].items())
        met = {True: "met", False: "MISSED", None: ""}
        mets = []
        if one is not None and one["met"] is not None:
            mets.append(f"1t {met[one['met']]}")
        if d is not None and d["met"] is not None:
            mets.append(f"default {met[d['met']]}")
        dflt = d["ours"] if d else None
        rel = (d["ours"] / one["ours"]) if (d and one and one["ours"] and one["ours"] == one["ours"]) else None
        print(f"{r['task']:<34} {r['size']:<16} {_fmt(one['ours'] if one else None):>11} {peers:<44} "
              f"{_fmt(one['ratio'] if one else None):>7}  {_fmt(dflt):>11} {_fmt(d['ratio'] if d else None):>7} "
              f"{_fmt(rel):>7}  {acc:<34} {r['target']} {', '.join(mets)}"
              + (f"  [{r['note']}]" if r.get("note") else "")
              + (f"  [default: {d['note']}]" if d is not None and d is not r and d.get("note") else ""))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="one tiny case per benchmark, once (for the tests)")
    ap.add_argument("--only", nargs="*", default=None, help="benchmark module names, e.g. bench_simulation")
    ap.add_argument("--out", default=str(HERE.parent / "out" / "bench.json"))
    ap.add_argument("--child", choices=("one", "default"), help=argparse.SUPPRESS)
    ap.add_argument("--child-out", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    names = args.only or sorted(p.stem for p in HERE.glob("bench_*.py"))
    t0 = time.perf_counter()
    if args.child:
        rows = _collect(args.child, names, args.quick)
        import numpy

        meta = {"python": platform.python_version(), "numpy": numpy.__version__, "machine": platform.machine(),
                "blas": _blas(), "thread_variables": {v: os.environ.get(v) for v in THREAD_VARIABLES if v in os.environ},
                "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"), "seconds": time.perf_counter() - t0}
        Path(args.child_out).write_text(json.dumps({"meta": meta, "rows": rows}, default=float) + "\n")
        return 0
    one = _child("one", names, args.quick)
    default = _child("default", names, args.quick)
    _print(one["rows"], default["rows"])
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"quick": args.quick, "seconds": time.perf_counter() - t0, "one_thread": one["meta"],
            "default": default["meta"], "blas": default["meta"]["blas"]}
    out.write_text(json.dumps({"meta": meta, "rows": one["rows"] + default["rows"]}, indent=2, default=float) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
