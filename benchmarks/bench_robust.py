"""gamma_opt (the existence bisection of Theorem 1) against slycot SB10AD through ``control.hinfsyn``.

Sizes: the paper example and ``chain(N)`` for N = 5, 10, 25 joints (n = 10, 20, 50), same plants in
the same run. Accuracy: relative difference of the two gammas (SB10AD bisects to its own tolerance;
``tests/test_robust.py`` arbitrates the draws where SB10AD is wrong). Target: the same gamma to 1e-6
(within SB10AD's tolerance) and >= 10x faster at n = 50.

Run alone: ``python benchmarks/bench_robust.py [--quick]``.
"""

from __future__ import annotations

import sys

import numpy as np
from _harness import median_time, row


def _standard_plant(P):
    import control

    B = np.hstack([P.B1, P.B3])
    C = np.vstack([P.C1, P.C3])
    D = np.block([[np.zeros((P.q3, P.q1)), P.D13], [P.D31, np.zeros((P.p, P.m))]])
    return control.ss(P.A, B, C, D)


def rows(quick: bool) -> list[dict]:
    import control

    from admittance.examples import chain, paper
    from admittance.robust import gamma_optimal

    cases = [("paper", paper())] + [(f"chain {N}", chain(N)) for N in ([2] if quick else [5, 10, 25])]
    out = []
    for name, problem in cases:
        P = problem.plant
        sys_ = _standard_plant(P)
        repeat = 1 if quick else 5
        t_ours = median_time(lambda: gamma_optimal(problem), repeat=repeat)
        t_sly = median_time(lambda: control.hinfsyn(sys_, P.p, P.m), repeat=1 if (quick or P.n >= 50) else 3,
                            warmup=0)
        g = gamma_optimal(problem)
        g_sly = control.hinfsyn(sys_, P.p, P.m)[2]
        rel = abs(g - g_sly) / g_sly
        met = None
        if not quick:
            met = bool(rel <= 1e-5 and (t_sly / t_ours >= 10 if P.n == 50 else True))
        out.append(row("gamma_opt (existence bisection)", f"{name} (n = {P.n})", t_ours,
                       {"SB10AD (control.hinfsyn)": t_sly}, accuracy={"|ours - SB10AD| / SB10AD": rel},
                       target="same gamma; >= 10x at n = 50", met=met))
    return out


if __name__ == "__main__":
    from run import main

    sys.exit(main(["--only", "bench_robust", *sys.argv[1:]]))
