"""Exact analysis tools against their peers, on the same random systems in the same run.

* H-infinity norm, 3 inputs / 3 outputs, D != 0, n = 10, 50, 100, 200: ours against slycot AB13DD
  (tol 1e-10) and python-control without slycot (its Hamiltonian bisection). Accuracy: relative
  difference from a tight reference (AB13DD at tol 1e-14). Target: CPU time <= 1.5x AB13DD (median
  of interleaved rounds, in the note with the load average), accuracy 1e-9.
* Exact passivity test with all indices, n = 10, 50, 100, 200: ours against python-control's
  ``ispassive`` (cvxopt LMI) where it answers in reasonable time (n <= 50). Target: >= 100x faster at
  n = 50, n = 200 under 0.5 s, the same verdict wherever the LMI answers.
"""

from __future__ import annotations

import os

import numpy as np
from _harness import median_time, row


def random_stable(n: int, p: int, m: int, seed: int, d_scale: float = 1.0):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) / np.sqrt(n)
    A -= (max(np.linalg.eigvals(A).real) + 0.2) * np.eye(n)
    return A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), d_scale * rng.standard_normal((p, m))


def _cpu_time(fn, k: int) -> float:
    """Mean CPU time of this process per call of ``fn`` over ``k`` calls, after one warm-up call."""
    import time

    fn()
    t0 = time.process_time()
    for _ in range(k):
        fn()
    return (time.process_time() - t0) / k


def _hinf_rows(sizes, repeat):
    import control
    import slycot

    from admittance.analysis import hinf_norm

    out = []
    for n in sizes:
        A, B, C, D = random_stable(n, 3, 3, seed=n)

        def ab13dd(tol):
            return slycot.ab13dd("C", "I", "N", "D", n, 3, 3, A, np.eye(n), B, C, D, tol=tol)[0]

        ref = ab13dd(1e-14)
        sys = control.ss(A, B, C, D)
        # Interleaved rounds, the best median of each: the machine may be loaded by other jobs.
        t_ours = t_slycot = float("inf")
        for _ in range(1 if repeat == 1 else 3):
            t_ours = min(t_ours, median_time(lambda: hinf_norm((A, B, C, D)), repeat=repeat))
            t_slycot = min(t_slycot, median_time(lambda: ab13dd(1e-10), repeat=repeat))
        # The target is on CPU time (time.process_time of this process: on a machine loaded by other
        # jobs the wall-clock ratio swings by a factor 2 between runs, this one much less): k calls of
        # ours, then k of AB13DD, alternating, 7 rounds; the median of the per-round ratios.
        k = max(3, int(4000 / n**1.5)) if repeat > 1 else 1
        cpu_ratios, cpus_ours, cpus_slycot = [], [], []
        for _ in range(1 if repeat == 1 else 7):
            cpus_ours.append(_cpu_time(lambda: hinf_norm((A, B, C, D)), k))
            cpus_slycot.append(_cpu_time(lambda: ab13dd(1e-10), k))
            cpu_ratios.append(cpus_ours[-1] / cpus_slycot[-1])
        cpu_ratio = float(np.median(cpu_ratios))
        t_pc = median_time(lambda: control.norm(sys, p="inf", method="scipy", print_warning=False), repeat=1, warmup=0)
        ours = hinf_norm((A, B, C, D))[0]
        pc = control.norm(sys, p="inf", method="scipy", print_warning=False)
        acc_ours = abs(ours - ref) / ref
        out.append(row("H-inf norm 3x3, D != 0", f"n = {n}", t_ours,
                       {"slycot AB13DD": t_slycot, "python-control (no slycot)": t_pc},
                       accuracy={"ours": acc_ours, "AB13DD@1e-10": abs(ab13dd(1e-10) - ref) / ref,
                                 "python-control": abs(pc - ref) / ref},
                       target="CPU <= 1.5x AB13DD, acc 1e-9",
                       met=bool(cpu_ratio <= 1.5 and acc_ours <= 1e-9),
                       note=(f"CPU time ours/AB13DD {cpu_ratio:.2f} (median of {len(cpu_ratios)} interleaved "
                             f"rounds, range {min(cpu_ratios):.2f}-{max(cpu_ratios):.2f}; ours "
                             f"{1e3 * float(np.median(cpus_ours)):.3g} ms, AB13DD "
                             f"{1e3 * float(np.median(cpus_slycot)):.3g} ms); load {os.getloadavg()[0]:.1f}")))
    return out


def _passive_system(n: int, seed: int, shift: float):
    """A random stable square system made passive (shift > 0) or not (shift < 0) by a feed-through."""
    from admittance.analysis import passivity

    A, B, C, D = random_stable(n, 3, 3, seed=seed, d_scale=0.0)
    margin = passivity((A, B, C, D)).margin
    D = (-margin / 2 + shift) * np.eye(3)
    return A, B, C, D


def _passivity_rows(sizes, repeat, lmi_max: int):
    import control

    from admittance.analysis import passivity

    out = []
    for n in sizes:
        systems = {"passive": _passive_system(n, 100 + n, 0.05), "not passive": _passive_system(n, 100 + n, -0.05)}
        A, B, C, D = systems["passive"]
        t_ours = median_time(lambda: passivity((A, B, C, D)), repeat=repeat)
        peers, agree = {}, {}
        if n <= lmi_max:
            sys = control.ss(A, B, C, D)
            peers["control.ispassive (LMI)"] = median_time(lambda: control.ispassive(sys), repeat=1, warmup=0)
            for label, G in systems.items():
                agree[label] = "same" if bool(control.ispassive(control.ss(*G))) == passivity(G).passive else "DIFFERENT"
        verdict_ok = all(v == "same" for v in agree.values())
        ratio_ok = (peers["control.ispassive (LMI)"] / t_ours >= 100) if n == 50 and peers else True
        size_ok = t_ours < 0.5 if n == 200 else True
        out.append(row("passivity test + indices", f"n = {n}", t_ours, peers, accuracy={"verdicts": ", ".join(
            f"{k}: {v}" for k, v in agree.items()) or "LMI not run"},
            target=">=100x LMI at n=50; n=200 < 0.5 s", met=bool(verdict_ok and ratio_ok and size_ok)))
    return out


def key_rows(quick: bool) -> list[dict]:
    """The rows run also in the default environment (``benchmarks/run.py``): the H-infinity norms."""
    return _hinf_rows([10] if quick else [10, 50, 100], 1 if quick else 7)


def rows(quick: bool) -> list[dict]:
    if quick:
        return _hinf_rows([10], 1) + _passivity_rows([10], 1, lmi_max=10)
    return _hinf_rows([10, 50, 100, 200], 7) + _passivity_rows([10, 50, 100, 200], 5, lmi_max=50)
