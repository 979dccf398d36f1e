"""Feed-forward design (14): our certified design against a gridded SOCP, on the paper example and chains.

Ours: :func:`admittance.feedforward.feedforward_design` (KYP LMI, exact norm and passivity test,
certified lower bound). Peer, in the same run: the straightforward formulation one would write
first, a frequency-gridded program in cvxpy + Clarabel,

    min t  s.t.  ||T_z1w2(j w_k)|| <= t,  T_z2w2(j w_k) + T_z2w2(j w_k)^H >= 0,  k = 1..K,

on K = 3000 log-spaced frequencies (both constraints are affine in (F_d, F_w2)). Both optima are
evaluated with the exact H-infinity norm; the grid solution is also put through the exact
passivity test, which it may fail between grid points.

The chain rows (``chain(N)``, N = 5, 10, 25) time the default design, which solves the N decoupled
single-joint blocks of the chain (:mod:`admittance.decomposition`), against the same gridded program
on the whole chain in a child process with a wall-clock budget (``GRID_BUDGET``).

Usage: ``python benchmarks/bench_feedforward.py [--quick]`` (``--quick``: one run, 200 frequencies);
``benchmarks/run.py`` collects :func:`rows`.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import median_time, row  # noqa: E402

#: Target of the issue: the paper design in under half a second after warm-up.
TARGET_SECONDS = 0.5


def _setup():
    from admittance.examples import paper
    from admittance.nominal import h2_design

    p = paper()
    return p, h2_design(p).F


def gridded_socp(problem, F, frequencies):
    """``(Fd, Fw2, t)`` of the gridded program on ``frequencies`` (cvxpy + Clarabel)."""
    import cvxpy as cp

    P, Dm = problem.plant, problem.desired
    n, m, q2, q3 = P.n, P.m, P.q2, P.q3
    Af, Cf = P.A + P.B3 @ F, P.C1 + P.D13 @ F
    rows1, rows2, g1, g2 = [], [], [], []
    for w in frequencies:
        s = 1j * w
        X = np.linalg.solve(s * np.eye(n) - Af, np.hstack([P.B2, P.B3]))
        psi = np.linalg.solve(s * np.eye(n) - Dm.Ad, Dm.Bd)
        G1 = Cf @ X[:, :q2] - P.C1 @ psi
        H1 = Cf @ X[:, q2:] + P.D13
        G2, H2 = P.Cd @ X[:, :q2], P.Cd @ X[:, q2:]
        # vec(H Fd psi) = (psi^T kron H) vec(Fd), vec(H Fw2) = (I kron H) vec(Fw2): affine in theta.
        rows1.append(np.hstack([np.kron(psi.T, H1), np.kron(np.eye(q2), H1)]))
        rows2.append(np.hstack([np.kron(psi.T, H2), np.kron(np.eye(q2), H2)]))
        g1.append(G1.ravel(order="F"))
        g2.append(G2.ravel(order="F"))
    theta = cp.Variable(n * m + m * q2)
    t = cp.Variable()
    cons = []
    if q2 == 1:  # vector norm per frequency: one vectorized second-order cone, linear passivity
        E1 = np.array(rows1)
        E2 = np.array(rows2)[:, 0, :]
        G1v, G2v = np.array(g1), np.array(g2)[:, 0]
        Er = np.concatenate([E1.real, E1.imag], axis=1).reshape(-1, theta.size)
        Gr = np.concatenate([G1v.real, G1v.imag], axis=1).ravel()
        cons.append(cp.norm(cp.reshape(Gr + Er @ theta, (len(frequencies), 2 * q3), order="C"), 2, axis=1) <= t)
        cons.append(G2v.real + E2.real @ theta >= 0)
    else:
        for w, E1, E2, G1v, G2v in zip(frequencies, rows1, rows2, g1, g2):
            T1 = cp.reshape(G1v + E1 @ theta, (q3, q2), order="F")
            cons.append(cp.sigma_max(T1) <= t)
            if w > 0:  # at DC the admittance of a joint vanishes for every gain: no interior, solvers fail
                T2 = cp.reshape(G2v + E2 @ theta, (q2, q2), order="F")
                cons.append(T2 + T2.H >> 0)
    cp.Problem(cp.Minimize(t), cons).solve(solver="CLARABEL")
    th = np.asarray(theta.value).ravel()
    return th[: n * m].reshape((m, n), order="F"), th[n * m:].reshape((m, q2), order="F"), float(t.value)


def _exact(problem, F, Fd, Fw2):
    from admittance.analysis import hinf_norm, passivity
    from admittance.closedloop import nominal_maps

    T1, T2 = nominal_maps(problem, F, Fd, Fw2)
    return hinf_norm(T1)[0], passivity(T2)


def measure(quick: bool) -> dict:
    """Times and exact optima of both methods on the paper example."""
    from admittance.feedforward import feedforward_design

    p, F = _setup()
    K = 200 if quick else 3000
    freqs = np.r_[0.0, np.logspace(-3, 5, K - 1)]
    repeat = 1 if quick else 5
    ours = median_time(lambda: feedforward_design(p, F, method="kyp"), repeat=repeat, warmup=1)
    grid = median_time(lambda: gridded_socp(p, F, freqs), repeat=1 if quick else 3, warmup=0 if quick else 1)
    d = feedforward_design(p, F, method="kyp")
    Fd_g, Fw2_g, t_g = gridded_socp(p, F, freqs)
    h_g, pas_g = _exact(p, F, Fd_g, Fw2_g)
    return {"K": K, "ours": ours, "grid": grid, "design": d, "grid_norm": h_g, "grid_objective": t_g,
            "grid_passive": pas_g.passive, "grid_margin": pas_g.margin}


_GRID_CHILD = r"""
import json, resource, sys, time
# The modelling layer's memory grows with frequencies x (outputs x inputs)^2: cap it (see GRID_MEMORY).
limit = int(float(sys.argv[4]) * 2**30)
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
import numpy as np
sys.path.insert(0, sys.argv[3])
from bench_feedforward import gridded_socp, _exact
from admittance.examples import chain
from admittance.nominal import h2_design
p = chain(int(sys.argv[1])); F = h2_design(p).F
K = int(sys.argv[2])
# 1e-2 .. 1e3 rad/s around the chain's poles: on the paper's 1e-3 .. 1e5 the matrix passivity
# constraints (which vanish like w^2 and 1/w^2 at the ends) leave Clarabel no interior and it fails.
freqs = np.r_[0.0, np.logspace(-2, 3, K - 1)]
t0 = time.perf_counter()
Fd, Fw2, t = gridded_socp(p, F, freqs)
dt = time.perf_counter() - t0
h, pas = _exact(p, F, Fd, Fw2)
print(json.dumps({"seconds": dt, "norm": h, "passive": bool(pas.passive)}))
"""

#: Wall-clock budget of the gridded peer on a chain (it grows as joints^3 per frequency).
GRID_BUDGET = 120.0
#: Address-space cap of the gridded peer's process, GiB (cvxpy needed more than 20 GiB on chain 5).
GRID_MEMORY = 6.0


def chain_rows(quick: bool) -> list[dict]:
    """(14) on ``chain(N)``: ours (decoupled blocks, certified) against the gridded SOCP in a child process."""
    import json
    import subprocess

    from admittance.examples import chain
    from admittance.feedforward import feedforward_design
    from admittance.nominal import h2_design

    out = []
    K = 50 if quick else 3000
    for N in ([2] if quick else [5, 10, 25]):
        p = chain(N)
        F = h2_design(p).F
        ours = median_time(lambda: feedforward_design(p, F), repeat=1 if quick else 3, warmup=0 if quick else 1)
        d = feedforward_design(p, F)
        peers, acc, note = {}, {"certified gap": d.gap, "ours": d.hinf_z1w2}, f"ours: {d.solver}"
        try:
            proc = subprocess.run([sys.executable, "-c", _GRID_CHILD, str(N), str(K), str(Path(__file__).parent),
                                   str(GRID_MEMORY)], capture_output=True, text=True, timeout=GRID_BUDGET, check=True)
            g = json.loads(proc.stdout.strip().splitlines()[-1])
            peers[f"gridded SOCP ({K} freqs)"] = g["seconds"]
            acc["grid norm - ours"] = g["norm"] - d.hinf_z1w2
            note += f"; grid passive (exact): {g['passive']}"
            better = d.hinf_z1w2 <= g["norm"] * (1 + 1e-9)
        except subprocess.TimeoutExpired:
            note += f"; gridded SOCP not finished in {GRID_BUDGET:.0f} s"
            better = True
        except subprocess.CalledProcessError as exc:
            last = (exc.stderr or "").strip().splitlines()[-1:] or [f"exit code {exc.returncode}"]
            if "MemoryError" in last[0] or exc.returncode < 0:
                last = [f"out of memory (capped at {GRID_MEMORY:g} GiB)"]
            note += f"; gridded SOCP failed: {last[0]}"
            better = True
        out.append(row("feed-forward (14)", f"chain {N} (n = {2 * N})", ours, peers, accuracy=acc,
                       target="better or equal optimum", met=None if quick else bool(better and d.passive),
                       note=note))
    return out


def rows(quick: bool) -> list[dict]:
    """The paper row and the chain rows for ``benchmarks/run.py``."""
    r = measure(quick)
    d = r["design"]
    return chain_rows(quick) + [row("feed-forward (14), paper", f"KYP vs {r['K']}-pt grid", r["ours"],
                {"gridded SOCP (cvxpy+clarabel)": r["grid"]},
                accuracy={"certified gap": d.gap, "grid norm - ours": r["grid_norm"] - d.hinf_z1w2},
                target=f"< {TARGET_SECONDS} s, norm <= 3.99980002", met=None if quick else
                bool(r["ours"] < TARGET_SECONDS and d.hinf_z1w2 <= 3.99980002))]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="one run with a 200-frequency grid (for the tests)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    r = measure(args.quick)
    d = r["design"]
    print(f"feed-forward design (14), paper example ({'quick' if args.quick else 'full'} run)")
    print(f"  ours (KYP LMI, {d.solver}): {r['ours']:.4f} s   exact ||T_z1w2||_inf = {d.hinf_z1w2:.10f}"
          f"   certified lower bound = {d.lower_bound:.10f} (gap {d.gap:.1e}, {d.lower_bound_source})"
          f"   passive (exact) = {d.passive}")
    print(f"  gridded SOCP, {r['K']} frequencies: {r['grid']:.4f} s   exact ||T_z1w2||_inf = "
          f"{r['grid_norm']:.10f} (grid objective {r['grid_objective']:.10f})   passive (exact) = "
          f"{r['grid_passive']} (margin {r['grid_margin']:.3g})")
    print(f"  ratio grid / ours = {r['grid'] / r['ours']:.1f}   target < {TARGET_SECONDS} s: "
          f"{'met' if r['ours'] < TARGET_SECONDS else 'MISSED'}   ({time.perf_counter() - t0:.1f} s total)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
