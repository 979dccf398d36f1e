"""Where the time of ``admittance.analysis.hinf_norm`` goes, against SLICOT AB13DD (issue 14).

Three measurements behind the choices in :mod:`admittance.analysis.norms` (CPU time of this process,
``time.process_time``; our calls and AB13DD's interleaved, the minimum over rounds, which is the
least disturbed by other jobs on a shared machine):

``floor``
    The LAPACK calls every certified answer needs here: ``dgeev`` on the ``2n`` Hamiltonian (the
    certificate) and on ``A`` (stability, start frequencies), each over AB13DD's whole time, with
    ``hinf_norm`` itself. AB13DD solves the Hamiltonian with SLICOT's structure-exploiting MB03XD;
    when ``dgeev(2n) + dgeev(n)`` alone is above 1.5x AB13DD, no work around it can reach that.
``starts``
    Start frequencies (pencil solves and CPU time per system, 10 random and 10 lightly damped modal
    3x3 systems per size): the rule now used, AB13DD's rule (every pole), the three least damped
    poles, the log grid of ``candidate_frequencies``.
``vanloan``
    Van Loan's square-reduced method written with numpy (PVL reduction of ``H^2`` by symplectic
    Householder and Givens steps, then ``dgeev`` of the ``n x n`` block; LAPACK has no routine for
    the PVL reduction): its time against ``dgeev(2n)`` and how far its eigenvalues are from
    ``dgeev``'s (it loses accuracy ``eps ||H||^2 / |lambda|`` for eigenvalues of small modulus).

Run ``OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/hinf_cost_study.py floor|starts|vanloan``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))

from bench_analysis import random_stable  # noqa: E402


def _cpu(fn, k: int) -> float:
    t0 = time.process_time()
    for _ in range(k):
        fn()
    return (time.process_time() - t0) / k


def _modal(n: int, seed: int) -> tuple:
    """Lightly damped modes (damping 0.01-0.2, 0.1-100 rad/s) in a random basis, 3x3, D != 0."""
    rng = np.random.default_rng(seed)
    A = np.zeros((n, n))
    for i in range(n // 2):
        w, z = 10 ** rng.uniform(-1, 2), 10 ** rng.uniform(-2, -0.7)
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[0, 1], [-w * w, -2 * z * w]]
    if n % 2:
        A[-1, -1] = -rng.uniform(0.1, 10)
    T = rng.standard_normal((n, n)) / math.sqrt(n) + np.eye(n)
    A = T @ A @ np.linalg.inv(T)
    return A, rng.standard_normal((n, 3)), rng.standard_normal((3, n)), rng.standard_normal((3, 3))


def _hamiltonian(A, B, C, D) -> np.ndarray:
    """The 2n Hamiltonian of the certifying level (1 + 1e-10) ||G||_inf, as hinf_norm builds it."""
    from admittance._lti import SS
    from admittance.analysis import _levelset as L
    from admittance.analysis import hinf_norm

    g = hinf_norm((A, B, C, D))[0] * (1 + 1e-10)
    captured = []
    real = L._eigvals
    L._eigvals = lambda H: captured.append(H.copy()) or real(H)
    try:
        L.GainCrossingSolver(L.balance(SS(A, B, C, D)))(g)
    finally:
        L._eigvals = real
    return captured[0]


def floor(sizes: list[int]) -> None:
    import slycot
    from scipy.linalg.lapack import dgeev

    from admittance.analysis import hinf_norm

    for n in sizes:
        A, B, C, D = random_stable(n, 3, 3, seed=n)
        H = _hamiltonian(A, B, C, D)
        calls = {
            "hinf_norm": lambda: hinf_norm((A, B, C, D)),
            "AB13DD": lambda: slycot.ab13dd("C", "I", "N", "D", n, 3, 3, A, np.eye(n), B, C, D, tol=1e-10),
            "dgeev(2n)": lambda: dgeev(H, compute_vl=0, compute_vr=0),
            "dgeev(n)": lambda: dgeev(A, compute_vl=0, compute_vr=0),
        }
        k = max(2, int(3000 / n**1.5))
        t = {name: math.inf for name in calls}
        for _ in range(9):
            for name, fn in calls.items():
                t[name] = min(t[name], _cpu(fn, k))
        ab = t["AB13DD"]
        print(f"n = {n:4d}: " + ", ".join(f"{name} {1e3 * v:.3f} ms ({v / ab:.2f}x AB13DD)" for name, v in t.items())
              + f"; dgeev(2n) + dgeev(n) = {(t['dgeev(2n)'] + t['dgeev(n)']) / ab:.2f}x AB13DD")


def starts(sizes: list[int]) -> None:
    import admittance.analysis._levelset as L
    import admittance.analysis.norms as N

    def few(poles, k=3):
        out = [math.inf, 0.0]
        up = poles[poles.imag > 0]
        if up.size:
            mag = np.abs(up)
            for i in np.argsort(-up.real / mag)[:k]:
                out += [float(mag[i]), float(up[i].imag)]
        return out

    def every_pole(poles):
        up = poles[(poles.imag >= 0) & (poles != 0)]
        mag = np.abs(up)
        z = -up.real / mag
        return [math.inf, 0.0] + (mag * np.sqrt(np.maximum(0.25, 1 - 2 * z * z))).tolist()

    rules = {"used": N._start_frequencies, "AB13DD (every pole)": every_pole, "3 least damped": few,
             "log grid": L.candidate_frequencies}
    count = [0]
    real_call = L.GainCrossingSolver.__call__

    def counting(self, level):
        count[0] += 1
        return real_call(self, level)

    L.GainCrossingSolver.__call__ = counting
    try:
        for n in sizes:
            families = {"random": [random_stable(n, 3, 3, seed=1000 + i) for i in range(10)],
                        "modal": [_modal(n, 2000 + i) for i in range(10)]}
            for family, systems in families.items():
                res = {}
                for _ in range(5):
                    for name, rule in rules.items():
                        N._start_frequencies = rule
                        count[0] = 0
                        t = _cpu(lambda: [N.hinf_norm(s) for s in systems], 1) / len(systems)
                        best = res.get(name, (math.inf, 0.0))
                        res[name] = (min(best[0], t), count[0] / len(systems))
                print(f"n = {n:4d} {family:6s} " + "  ".join(
                    f"{name}: {1e3 * t:.2f} ms, {s:.1f} solves" for name, (t, s) in res.items()))
    finally:
        L.GainCrossingSolver.__call__ = real_call
        N._start_frequencies = rules["used"]


def _house(x: np.ndarray):
    a = float(np.linalg.norm(x))
    if a == 0.0:
        return None, 0.0
    v = x.copy()
    v[0] += math.copysign(a, x[0])
    return v, 2.0 / float(v @ v)


def _van_loan(H: np.ndarray) -> np.ndarray:
    """Eigenvalues of the Hamiltonian H from the PVL form of the skew-Hamiltonian H^2 (Van Loan 1984)."""
    from scipy.linalg.lapack import dgeev

    N = H.shape[0]
    n = N // 2
    W = H @ H
    for j in range(n - 1):
        rows = (slice(j + 1, n), slice(n + j + 1, N))
        for step in ("lower", "givens", "upper"):
            if step == "givens":
                a, b = W[j + 1, j], W[n + j + 1, j]
                r = math.hypot(a, b)
                if r > 0:
                    c, s = a / r, b / r
                    p, q = j + 1, n + j + 1
                    rp, rq = W[p, :].copy(), W[q, :].copy()
                    W[p, :], W[q, :] = c * rp + s * rq, -s * rp + c * rq
                    cp, cq = W[:, p].copy(), W[:, q].copy()
                    W[:, p], W[:, q] = c * cp + s * cq, -s * cp + c * cq
                continue
            v, tau = _house(W[n + j + 1:, j] if step == "lower" else W[j + 1:n, j])
            if v is None:
                continue
            for idx in rows:
                W[idx, :] -= np.outer(tau * v, v @ W[idx, :])
            for idx in rows:
                W[:, idx] -= np.outer(W[:, idx] @ v, tau * v)
    wr, wi, *_ = dgeev(W[:n, :n], compute_vl=0, compute_vr=0)
    lam = np.sqrt((wr + 1j * wi).astype(complex))
    return np.concatenate([lam, -lam])


def vanloan(sizes: list[int]) -> None:
    from scipy.linalg.lapack import dgeev

    for n in sizes:
        H = _hamiltonian(*random_stable(n, 3, 3, seed=n))
        k = max(2, int(300 / n))
        t_ge = min(_cpu(lambda: dgeev(H, compute_vl=0, compute_vr=0), k) for _ in range(5))
        t_vl = min(_cpu(lambda: _van_loan(H), k) for _ in range(3))
        wr, wi, *_ = dgeev(H, compute_vl=0, compute_vr=0)
        ref = wr + 1j * wi
        got = _van_loan(H)
        dist = max(float(np.min(np.abs(got - x))) for x in ref)
        print(f"n = {n:4d}: dgeev(2n) {1e3 * t_ge:.3f} ms, numpy Van Loan {1e3 * t_vl:.3f} ms "
              f"({t_vl / t_ge:.1f}x); largest eigenvalue distance to dgeev {dist:.1e} "
              f"(||H||_F {np.linalg.norm(H):.1e}, smallest |lambda| {np.min(np.abs(ref)):.1e})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", choices=("floor", "starts", "vanloan"))
    ap.add_argument("--sizes", type=int, nargs="*", default=None)
    args = ap.parse_args()
    default = {"floor": [10, 50, 100], "starts": [20, 50, 100], "vanloan": [10, 50, 100]}[args.study]
    {"floor": floor, "starts": starts, "vanloan": vanloan}[args.study](args.sizes or default)


if __name__ == "__main__":
    main()
