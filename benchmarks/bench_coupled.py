"""Coupled robots (issue 14, item 2): the Franka Panda and random coupled 3- and 4-joint robots, certified.

Rows (targets of issue 14, 2-core machine):

* Panda, 7 coupled joints at the ready pose (``examples/panda_joints.toml``, 14 states): the complete
  ``admittance.design`` (assumptions, (13), (14), Theorem 1, Theorem 2 checks) < 2 s, certified gap of
  (14) <= 1e-6;
* the same with first-order actuators per joint (``examples/panda_actuated.toml``, 21 states): < 5 s;
* random coupled 3- and 4-joint robots (``tests/_problems.py``; 20 draws, half unstable): the
  feed-forward design (14), median < 1 s, every certified gap <= 1e-6.

Peers, in the same run, each in a child process with a wall-clock budget (``PEER_BUDGET``) and an
address-space cap, evaluated with the exact norm and passivity test:

* a plain cvxpy formulation of the KYP LMI of (14) with Clarabel, what a user would write: the lifted
  realization with the gains in its input and feed-through matrices (the textbook construction,
  written out here independently of the package), the dual bounded-real LMI for ``z1`` and the dual
  positive-real conditions for ``z2``, with none of the package's reductions (observable part,
  balancing, facial reduction at DC, whitening);
* the gridded SOCP of ``bench_feedforward.gridded_socp`` (Panda rows only; ``GRID_FREQS`` frequencies).

Usage: ``python benchmarks/bench_coupled.py [--quick]``; ``benchmarks/run.py`` collects :func:`rows`.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT / "tests"))
from _harness import row  # noqa: E402

#: Wall-clock budget [s] and address-space cap [GiB] of each peer's child process.
PEER_BUDGET = 120.0
PEER_MEMORY = 6.0
#: Frequencies of the gridded SOCP peer on the Panda.
GRID_FREQS = 300
GAP = 1e-6


def cvxpy_kyp(problem, F):
    """``(Fd, Fw2, gamma)`` of the plain cvxpy KYP LMI of (14) on the lifted realization (module docstring)."""
    import cvxpy as cp

    P, Dm = problem.plant, problem.desired
    n, m, q2, q3, nd = P.n, P.m, P.q2, P.q3, problem.nd
    Af, Cf = P.A + P.B3 @ F, P.C1 + P.D13 @ F
    # States [x; x_d; zeta_1..zeta_q2], zeta_j' = (Ad^T kron I_m) zeta_j + vec(Fd) w2_j, so that
    # Fd psi_j = (b_dj^T kron I_m) zeta_j: the gains enter only the input and feed-through matrices.
    nz = nd * m
    N = n + nd + q2 * nz
    A = np.zeros((N, N))
    A[:n, :n] = Af
    A[n:n + nd, n:n + nd] = Dm.Ad
    C1 = np.zeros((q3, N))
    C1[:, :n] = Cf
    C1[:, n:n + nd] = -problem.C1d
    C2 = np.zeros((q2, N))
    C2[:, :n] = P.Cd
    for j in range(q2):
        K = np.kron(Dm.Bd[:, j][None, :], np.eye(m))
        zj = slice(n + nd + j * nz, n + nd + (j + 1) * nz)
        A[:n, zj] = P.B3 @ K
        A[zj, zj] = np.kron(Dm.Ad.T, np.eye(m))
        C1[:, zj] = P.D13 @ K
    Fd = cp.Variable((m, nd))
    Fw2 = cp.Variable((m, q2))
    vecFd = cp.vec(Fd, order="F")
    cols = []
    for j in range(q2):
        top = P.B2[:, j] + P.B3 @ Fw2[:, j]
        cols.append(cp.hstack([top, Dm.Bd[:, j]] + [vecFd if i == j else np.zeros(nz) for i in range(q2)]))
    B = cp.vstack(cols).T
    D = P.D13 @ Fw2
    g = cp.Variable()
    Q1 = cp.Variable((N, N), symmetric=True)
    Q2 = cp.Variable((N, N), symmetric=True)
    lmi = cp.bmat([[A @ Q1 + Q1 @ A.T, B, Q1 @ C1.T],
                   [B.T, -g * np.eye(q2), D.T],
                   [C1 @ Q1, D, -g * np.eye(q3)]])
    cons = [(lmi + lmi.T) / 2 << 0, Q1 >> 0, Q2 >> 0, A @ Q2 + Q2 @ A.T << 0, Q2 @ C2.T == B]
    cp.Problem(cp.Minimize(g), cons).solve(solver="CLARABEL")
    return np.asarray(Fd.value), np.asarray(Fw2.value), float(g.value)


_CHILD = r"""
import json, resource, sys, time
limit = int(float(sys.argv[3]) * 2**30)
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
sys.path.insert(0, sys.argv[4]); sys.path.insert(0, sys.argv[5])
import numpy as np
from bench_coupled import load_case, cvxpy_kyp
from bench_feedforward import gridded_socp, _exact
from admittance.nominal import h2_design
p = load_case(sys.argv[1]); F = h2_design(p).F
t0 = time.perf_counter()
if sys.argv[2] == "kyp":
    Fd, Fw2, t = cvxpy_kyp(p, F)
else:
    freqs = np.r_[0.0, np.logspace(-2, 3, int(sys.argv[2]) - 1)]
    Fd, Fw2, t = gridded_socp(p, F, freqs)
dt = time.perf_counter() - t0
h, pas = _exact(p, F, Fd, Fw2)
print(json.dumps({"seconds": dt, "norm": float(h), "passive": bool(pas.passive)}))
"""


def load_case(name: str):
    """``"panda"``, ``"panda_actuated"`` or ``"rr:K:SEED:UNSTABLE"`` (a random robot) as a problem."""
    if name.startswith("rr:"):
        from _problems import random_robot

        _, k, seed, unstable = name.split(":")
        return random_robot(int(seed), int(k), unstable == "1")
    from admittance.config import load_config

    return load_config(ROOT / "examples" / f"{'panda_joints' if name == 'panda' else name}.toml").problem


def peer(name: str, kind: str) -> tuple[float, str, float | None]:
    """``(seconds, note, exact norm)`` of a peer on case ``name`` (``kind``: ``"kyp"`` or a frequency count)."""
    try:
        proc = subprocess.run([sys.executable, "-c", _CHILD, name, kind, str(PEER_MEMORY), str(HERE),
                               str(ROOT / "tests")], capture_output=True, text=True, timeout=PEER_BUDGET, check=True)
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        return r["seconds"], f"exact passive {r['passive']}", r["norm"]
    except subprocess.TimeoutExpired:
        return float("nan"), f"not finished in {PEER_BUDGET:.0f} s", None
    except subprocess.CalledProcessError as exc:
        last = (exc.stderr or "").strip().splitlines()[-1:] or [f"exit code {exc.returncode}"]
        if "MemoryError" in last[0] or exc.returncode < 0:
            last = [f"out of memory (capped at {PEER_MEMORY:g} GiB)"]
        return float("nan"), f"failed: {last[0][:80]}", None


def _panda_row(name: str, label: str, target_s: float, quick: bool, peers_too: bool = True) -> dict:
    from admittance import design

    p = load_case(name)
    t0 = time.perf_counter()
    d = design(p, gamma="optimal", gamma_margin=0.05)
    ours = time.perf_counter() - t0
    ff = d.feedforward
    peers, notes, acc = {}, [f"ours: {ff.solver}, {ff.iterations} programs"], {"certified gap": ff.gap}
    if not quick and peers_too:
        for kind, label_p in (("kyp", "cvxpy KYP LMI"), (str(GRID_FREQS), f"gridded SOCP ({GRID_FREQS} freqs)")):
            s, note, h = peer(name, kind)
            peers[label_p] = s
            notes.append(f"{label_p}: {note}")
            if h is not None:
                acc[f"{label_p} norm - ours"] = h - ff.hinf_z1w2
    met = None if quick else bool(ours < target_s and ff.gap <= GAP and d.admittance_passivity.passive)
    return row("coupled design + checks", label, ours, peers, accuracy=acc,
               target=f"< {target_s:g} s, gap <= {GAP:g}", met=met, note="; ".join(notes))


def _random_rows(quick: bool, peers_too: bool = True) -> list[dict]:
    from admittance.exceptions import AdmittanceError
    from admittance.feedforward import feedforward_design
    from admittance.nominal import h2_design

    draws = ["rr:3:1:1"] if quick else [f"rr:{k}:{s}:{s % 2}" for k in (3, 4) for s in range(10)]
    times, gaps, peer_times, notes = [], [], [], []
    for name in draws:
        p = load_case(name)
        F = h2_design(p).F
        t0 = time.perf_counter()
        try:
            d = feedforward_design(p, F)
        except AdmittanceError as exc:  # a refusal is a result of the row (counted as a miss), not a crash
            times.append(time.perf_counter() - t0)
            gaps.append(float("inf"))
            notes.append(f"{name}: {type(exc).__name__}: {str(exc)[:120]}")
            continue
        times.append(time.perf_counter() - t0)
        gaps.append(d.gap)
        if not quick and peers_too:
            s, note, h = peer(name, "kyp")
            peer_times.append(s)
            if h is not None and h < d.hinf_z1w2 * (1 - 1e-9):
                notes.append(f"{name}: cvxpy KYP better ({h:.10g} < {d.hinf_z1w2:.10g})")
            elif h is None:
                notes.append(f"{name}: cvxpy KYP {note}")
    finite = [t for t in peer_times if t == t]
    peers = {} if quick or not peers_too else {
        "cvxpy KYP LMI (median)": statistics.median(finite) if finite else float("nan")}
    med = statistics.median(times)
    met = None if quick else bool(med < 1.0 and max(gaps) <= GAP)
    return [row("coupled (14), random robots", f"{len(draws)} draws, k = {', '.join(sorted({d.split(':')[1] for d in draws}))}", med, peers,
                accuracy={"worst gap": max(gaps), "slowest [s]": max(times)},
                target=f"median < 1 s, every gap <= {GAP:g}", met=met, note="; ".join(notes[:4]))]


def key_rows(quick: bool) -> list[dict]:
    """The same rows in the default environment (``benchmarks/run.py``), ours only: the peers ran in the
    one-thread run (a cvxpy KYP peer takes its whole budget there)."""
    if quick:
        return _random_rows(quick, peers_too=False)
    return [_panda_row("panda", "Panda 7 joints (n = 14)", 2.0, quick, peers_too=False),
            _panda_row("panda_actuated", "Panda + actuators (n = 21)", 5.0, quick, peers_too=False)
            ] + _random_rows(quick, peers_too=False)


def rows(quick: bool) -> list[dict]:
    """The Panda rows and the random-robot row for ``benchmarks/run.py`` (``quick``: one random draw only)."""
    if quick:
        return _random_rows(quick)
    return [_panda_row("panda", "Panda 7 joints (n = 14)", 2.0, quick),
            _panda_row("panda_actuated", "Panda + actuators (n = 21)", 5.0, quick)] + _random_rows(quick)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="one random draw, no peers (for the tests)")
    args = ap.parse_args(argv)
    for r in rows(args.quick):
        peers = ", ".join(f"{k} {v:.3g}" for k, v in r["peers"].items())
        acc = ", ".join(f"{k} {v:.2g}" for k, v in r["accuracy"].items())
        print(f"{r['task']:<30} {r['size']:<28} ours {r['ours']:.3g} s  peers [{peers}]  {acc}  target {r['target']}"
              f" {'' if r['met'] is None else ('met' if r['met'] else 'MISSED')}  [{r['note']}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
