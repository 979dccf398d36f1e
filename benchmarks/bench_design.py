"""The complete design (assumptions, (13), (14), Theorem 1, (11), Theorem 2 and every check) at scale.

Sizes: the paper example (warm, in-process) and ``chain(N)`` for N = 5, 10, 25, 50 joints (2N states),
each in a fresh process so that its peak RSS can be read. Peer, in the same run, where it exists:
slycot's SB10AD through ``control.hinfsyn`` (the H-infinity step alone, which is only part of our
work). Targets: paper < 0.5 s warm, chain 10 < 3 s, chain 50 < 60 s, peak RSS of chain 50 < 2 GB;
the growth exponent of the time in n is fitted over the chain sizes and reported.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
from _harness import child_env, median_time, row

#: The complete design of this size is compared between the default environment and one BLAS thread.
ENV_COMPARED = 25

_CHILD = r"""
import json, resource, sys, time
from admittance import design
from admittance.examples import chain
N = int(sys.argv[1])
problem = chain(N)
kwargs = {"gamma": sys.argv[2]} if len(sys.argv) > 2 else {}
t0 = time.perf_counter()
d = design(problem, **kwargs)
t = time.perf_counter() - t0
# Peak RSS of this process image: VmHWM (ru_maxrss survives execve on Linux, so it would report the
# parent's peak when that is larger).
try:
    with open("/proc/self/status") as fh:
        rss = next(int(l.split()[1]) for l in fh if l.startswith("VmHWM:")) / 1024
except (OSError, StopIteration):
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"seconds": t, "timings": d.timings, "rss_mb": rss,
                  "hinf_z1w2": d.feedforward.hinf_z1w2, "gap": d.feedforward.gap, "method": d.feedforward.method,
                  "gamma_opt": d.robust.gamma_opt, "theorem2": d.theorem2.worst_relative}))
"""


def _hinfsyn_time(problem) -> float:
    import control

    P = problem.plant
    B = np.hstack([P.B1, P.B3])
    C = np.vstack([P.C1, P.C3])
    D = np.block([[np.zeros((P.q3, P.q1)), P.D13], [P.D31, np.zeros((P.p, P.m))]])
    sys_ = control.ss(P.A, B, C, D)
    return median_time(lambda: control.hinfsyn(sys_, P.p, P.m), repeat=1, warmup=0)


def _child_seconds(N: int, env: dict[str, str], gamma: str = "optimal") -> dict:
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(N), gamma], capture_output=True, text=True,
                          timeout=600, check=True, env=env)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def env_row(quick: bool) -> dict:
    """``chain(25)`` with ``gamma = "optimal"``: default environment against one BLAS thread, interleaved.

    Each round runs the design once in each environment (fresh processes, the default first); the best
    time of each is compared. Target (issue 14): default no slower than 1.1x one thread.
    """
    N = 2 if quick else ENV_COMPARED
    best = {"default": float("inf"), "one": float("inf")}
    for _ in range(1 if quick else 2):
        for mode in ("default", "one"):
            best[mode] = min(best[mode], _child_seconds(N, child_env(mode))["seconds"])
    ratio = best["default"] / best["one"]
    return row("design: default env vs 1 thread", f"chain {N} (n = {2 * N}), optimal", best["default"],
               {"OPENBLAS_NUM_THREADS=1": best["one"]}, accuracy={"default / one thread": ratio},
               target="default <= 1.1x one thread", met=None if quick else bool(ratio <= 1.1),
               note="fresh processes, interleaved, best of 2 each")


def key_rows(quick: bool) -> list[dict]:
    """The rows run also in the default environment: the paper design, warm, and chains of 10 and 50 joints
    (the sizes the README quotes), each in a fresh process."""
    from admittance import design
    from admittance.examples import paper

    t_paper = median_time(lambda: design(paper()), repeat=1 if quick else 5)
    out = [row("complete design + all checks", "paper (n = 2)", t_paper, {"SB10AD (H-inf step only)": _hinfsyn_time(paper())},
               target="< 0.5 s warm", met=None if quick else t_paper < 0.5)]
    for N, limit in ((2, None),) if quick else ((10, 3.0), (50, 60.0)):
        proc = subprocess.run([sys.executable, "-c", _CHILD, str(N)], capture_output=True, text=True, timeout=300,
                              check=True)
        res = json.loads(proc.stdout.strip().splitlines()[-1])
        steps = ", ".join(f"{k} {v:.2f}" for k, v in res["timings"].items() if k != "total")
        out.append(row("complete design + all checks", f"chain {N} (n = {2 * N})", res["seconds"], {},
                       target="" if limit is None else f"< {limit:g} s",
                       met=None if limit is None else res["seconds"] < limit, note=steps))
    return out


def rows(quick: bool) -> list[dict]:
    from admittance import design
    from admittance.examples import chain, paper

    out = []
    t_paper = median_time(lambda: design(paper()), repeat=1 if quick else 5)
    out.append(row("complete design + all checks", "paper (n = 2)", t_paper, {"SB10AD (H-inf step only)": _hinfsyn_time(paper())},
                   target="< 0.5 s warm", met=None if quick else t_paper < 0.5))
    sizes = [2] if quick else [5, 10, 25, 50]
    targets = {10: 3.0, 50: 60.0}
    measured = []
    skip = False
    for N in sizes:
        if skip:
            out.append(row("complete design + all checks", f"chain {N} (n = {2 * N})", float("nan"), {},
                           target=f"< {targets[N]} s" if N in targets else "", met=False if N in targets else None,
                           note="not run: a smaller size exceeded the 300 s budget"))
            continue
        try:
            proc = subprocess.run([sys.executable, "-c", _CHILD, str(N)], capture_output=True, text=True,
                                  timeout=300, check=True)
            res = json.loads(proc.stdout.strip().splitlines()[-1])
        except (subprocess.TimeoutExpired, subprocess.CalledProcessError) as exc:
            skip = isinstance(exc, subprocess.TimeoutExpired)
            err = getattr(exc, "stderr", "") or ""
            if isinstance(err, bytes):
                err = err.decode(errors="replace")
            out.append(row("complete design + all checks", f"chain {N} (n = {2 * N})", float("nan"), {},
                           target=f"< {targets[N]} s" if N in targets else "", met=False,
                           note=f"failed: {type(exc).__name__} {err.strip().splitlines()[-1] if err.strip() else ''}"))
            continue
        measured.append((2 * N, res["seconds"]))
        peers = {"SB10AD (H-inf step only)": _hinfsyn_time(chain(N))} if N <= 25 else {}
        target = f"< {targets[N]} s" if N in targets else ""
        met = (res["seconds"] < targets[N]) if N in targets else None
        if N == 50:
            target += ", RSS < 2 GB"
            met = bool(met and res["rss_mb"] < 2048)
        steps = ", ".join(f"{k} {v:.2f}" for k, v in res["timings"].items() if k != "total")
        out.append(row("complete design + all checks", f"chain {N} (n = {2 * N})", res["seconds"], peers,
                       accuracy={"ff gap": res["gap"], "thm2": res["theorem2"], "RSS MB": round(res["rss_mb"])},
                       target=target, met=None if quick else met, note=f"ff {res['method']}; {steps}"))
    out.append(env_row(quick))
    if len(measured) >= 2:
        x = np.log([m[0] for m in measured])
        y = np.log([m[1] for m in measured])
        slope = float(np.polyfit(x, y, 1)[0])
        out.append(row("complete design: growth exponent", f"n = {measured[0][0]}..{measured[-1][0]}",
                       float("nan"), {}, accuracy={"time ~ n^": slope}, target="report"))
    return out
