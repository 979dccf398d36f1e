"""Benchmark: the optimal gamma of Theorem 1 against slycot's SB10AD (``control.hinfsyn``).

Cases: the paper's Section IV example and a chain of ``k`` joints
``M q'' + B q' + K q = u + d + tau`` with ``M = 1.2 I``, ``B = 7.232 I + Lap``,
``K = 10 I + Lap`` (``Lap`` the path-graph Laplacian), weights ``(1000, 10, 1)``,
noise ``0.01``, desired model ``0.2 (M, B, K)``: ``n = 2k`` states.

Timed: :func:`admittance.robust.gamma_optimal` (``rtol = 1e-6``) and
``control.hinfsyn`` on the standard plant ``[[A, B1, B3], [C1, 0, D13], [C3, D31, 0]]``
(SB10AD, bisection then scanning from gamma = 1e100, tolerance sqrt(eps)); also the
complete design of the paper's example (``h2_design`` + ``robust_design`` at gamma = 11).
Each timing is the median of ``--repeats`` runs after one warm-up run.

BLAS threads: set to 1 (``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS``) unless the
environment sets them; on a shared 2-core machine threaded BLAS on these small matrices
is slower and noisy. ``--threads N`` overrides.

Usage::

    python benchmarks/bench_robust.py            # paper + chains up to 50 states
    python benchmarks/bench_robust.py --quick    # the paper example, once
    python benchmarks/bench_robust.py --joints 2 10 50 --repeats 3
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

__all__ = ["chain_problem", "main"]


def _parse(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="run only the paper example, once")
    ap.add_argument("--joints", type=int, nargs="+", default=[2, 5, 10, 25],
                    help="chain lengths k (n = 2k states); default 2 5 10 25")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per case (median reported)")
    ap.add_argument("--slycot-repeats", type=int, default=3,
                    help="timed runs of SB10AD per case (it is slow on large plants)")
    ap.add_argument("--threads", type=int, default=None, help="BLAS threads (default: 1 unless set)")
    return ap.parse_args(argv)


def chain_problem(k: int):
    """The ``k``-joint chain described in the module docstring."""
    import numpy as np

    from admittance.problem import joints_problem

    I = np.eye(k)
    lap = 2 * I - np.eye(k, k, 1) - np.eye(k, k, -1)
    lap[0, 0] = lap[-1, -1] = 1.0
    if k == 1:
        lap = np.zeros((1, 1))
    M, B, K = 1.2 * I, 7.232 * I + lap, 10.0 * I + lap
    return joints_problem(M, B, K, 0.2 * M, 0.2 * B, 0.2 * K, noise=0.01, position_weight=1000.0,
                          velocity_weight=10.0, effort_weight=1.0,
                          description=f"chain of {k} joints")


def _median_time(fn, repeats: int, warmup: bool) -> tuple[float, object]:
    if warmup:
        fn()
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the table; returns the exit code."""
    args = _parse(argv)
    threads = args.threads
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        if threads is not None:
            os.environ[var] = str(threads)
        else:
            os.environ.setdefault(var, "1")
    if "numpy" in sys.modules and threads is not None:
        print("warning: numpy was imported before the thread setting; --threads may not apply")

    import control
    import numpy as np

    from admittance.examples import paper
    from admittance.nominal import h2_design
    from admittance.robust import gamma_optimal, robust_design

    def standard_plant(P):
        return control.ss(P.A, np.hstack([P.B1, P.B3]), np.vstack([P.C1, P.C3]),
                          np.block([[np.zeros((P.q3, P.q1)), P.D13], [P.D31, np.zeros((P.p, P.m))]]))

    repeats, sly_repeats, warmup = args.repeats, args.slycot_repeats, True
    cases = [("paper (Section IV)", paper())]
    if args.quick:
        repeats = sly_repeats = 1
        warmup = False
    else:
        cases += [(f"chain k={k}", chain_problem(k)) for k in args.joints]

    print(f"BLAS threads: OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}; "
          f"median of {repeats} (ours) / {sly_repeats} (SB10AD) runs{' after warm-up' if warmup else ''}")
    p0 = paper()
    t_design, rd = _median_time(lambda: robust_design(p0, h2_design(p0), 11.0), repeats, warmup)
    print(f"complete design of the paper example (h2_design + robust_design, gamma = 11): "
          f"{t_design * 1e3:.1f} ms, ||T_z1w1||_inf = {rd.hinf_z1w1:.6f}")
    print()
    header = (f"{'case':<20}{'n':>4}{'gamma_opt (ours)':>19}{'gamma (SB10AD)':>17}{'rel. diff':>11}"
              f"{'ours [ms]':>11}{'SB10AD [ms]':>13}{'ratio':>8}")
    print(header)
    print("-" * len(header))
    for name, prob in cases:
        P = prob.plant
        t_ours, g = _median_time(lambda: gamma_optimal(prob), repeats, warmup)
        S = standard_plant(P)
        t_sly, out = _median_time(lambda: control.hinfsyn(S, P.p, P.m), sly_repeats, warmup)
        g_sly = out[2]
        print(f"{name:<20}{P.n:>4}{g:>19.10g}{g_sly:>17.10g}{abs(g - g_sly) / g_sly:>11.1e}"
              f"{t_ours * 1e3:>11.1f}{t_sly * 1e3:>13.1f}{t_sly / t_ours:>7.0f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
