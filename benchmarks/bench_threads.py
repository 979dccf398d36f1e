"""Where BLAS threads pay off: the crossover behind ``admittance._threads.ONE_THREAD_BELOW``.

For matrix orders N, the kernels that dominate a design (nonsymmetric eigenvalues and Schur forms of
the Hamiltonians, SVDs of frequency responses, matrix products, linear solves) are timed in one
process with one BLAS thread (``threadpoolctl``) and with the libraries' default, interleaved, the
best of a few runs each. The crossover is the smallest order at which the default is faster for the
eigenvalue kernels; ``admittance._threads.ONE_THREAD_BELOW`` must not lie below it.

Runs only in the default environment (``benchmarks/run.py`` starts it there): with a thread variable
set, the default *is* one thread and there is nothing to compare. ``python benchmarks/bench_threads.py
[--sizes 100 200 400 800]`` prints the full table (it removes the thread variables itself, before
numpy loads; OPENBLAS_CORETYPE and OPENBLAS_L2_SIZE are left as they are and the kernel that runs is
printed).
"""

from __future__ import annotations

import os
import sys

if __name__ == "__main__":  # a clean default environment, before any BLAS loads
    for _var in ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                 "BLIS_NUM_THREADS", "VECLIB_MAXIMUM_THREADS"):
        os.environ.pop(_var, None)

import argparse
import time

import numpy as np
from _harness import row

#: Run by benchmarks/run.py only in the default-environment child.
ENVIRONMENTS = ("default",)


def _kernels(N: int):
    import scipy.linalg as sla

    rng = np.random.default_rng(N)
    A = rng.standard_normal((N, N))
    return {
        "eigvals": lambda: sla.eigvals(A, check_finite=False),
        "schur": lambda: sla.schur(A, check_finite=False),
        "svd": lambda: np.linalg.svd(A, compute_uv=False),
        "matmul": lambda: A @ A,
        "solve": lambda: np.linalg.solve(A, A),
    }


def measure(N: int, rounds: int = 2, repeat: int = 2) -> dict[str, tuple[float, float]]:
    """``{kernel: (one thread [s], default [s])}`` at order ``N``, best of ``rounds * repeat`` interleaved runs."""
    from threadpoolctl import ThreadpoolController

    libs = [lib for lib in ThreadpoolController().lib_controllers if lib.user_api == "blas"]
    defaults = [lib.get_num_threads() for lib in libs]

    def set_threads(one: bool) -> None:
        for lib, d in zip(libs, defaults):
            lib.set_num_threads(1 if one else d)

    out = {}
    try:
        for name, fn in _kernels(N).items():
            best = {True: np.inf, False: np.inf}
            fn()
            for _ in range(rounds):
                for one in (True, False):
                    set_threads(one)
                    for _ in range(repeat):
                        t0 = time.perf_counter()
                        fn()
                        best[one] = min(best[one], time.perf_counter() - t0)
            out[name] = (best[True], best[False])
    finally:
        set_threads(False)
    return out


def rows(quick: bool) -> list[dict]:
    from admittance._threads import ONE_THREAD_BELOW

    sizes = [50] if quick else [100, 200, 400]
    out = []
    crossover = None
    for N in sizes:
        m = measure(N, rounds=1 if quick else 2, repeat=1 if quick else 2)
        eig_one, eig_def = m["eigvals"]
        if crossover is None and eig_def < eig_one and m["schur"][1] < m["schur"][0]:
            crossover = N
        out.append(row("BLAS threads: eigvals, default env", f"order {N}", eig_def,
                       {"one thread": eig_one},
                       accuracy={f"{k} default/one": v[1] / v[0] for k, v in m.items() if k != "eigvals"},
                       target="report (ratio > 1: threads pay off)"))
    # The verdict goes on the last row: the first order where threads won, against the policy's threshold.
    last = out[-1]
    last["accuracy"].update({"first order where threads win": crossover or f"none <= {sizes[-1]}",
                             "ONE_THREAD_BELOW": ONE_THREAD_BELOW})
    last["target"] = "ONE_THREAD_BELOW >= crossover"
    last["met"] = None if quick else bool(crossover is None or ONE_THREAD_BELOW >= crossover)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", nargs="*", type=int, default=[50, 100, 200, 400, 800])
    args = ap.parse_args(argv)
    from threadpoolctl import threadpool_info

    for d in threadpool_info():
        if d["user_api"] == "blas":
            print(f"# {os.path.basename(d['filepath'])}: {d.get('version')} {d.get('architecture')} "
                  f"{d['num_threads']} threads")
    print(f"# OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE')} "
          f"OPENBLAS_L2_SIZE={os.environ.get('OPENBLAS_L2_SIZE')}; time with default threads / one thread:")
    names = list(_kernels(2))
    print(f"{'order':>6} " + " ".join(f"{k:>9}" for k in names))
    for N in args.sizes:
        m = measure(N)
        print(f"{N:>6} " + " ".join(f"{m[k][1] / m[k][0]:>9.2f}" for k in names), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
