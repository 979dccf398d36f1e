"""Time per ``step`` of the generated C controller against the Python step of the same controller.

The controller of ``admittance export`` (double and float) is compiled with the system
compiler (``cc -std=c99 -O2``) together with a timing driver that calls
``admittance_controller_step`` on a precomputed input sequence (a sinusoidal force and
a measured angle) and reports nanoseconds per call (the step with its run-time guard, the
default); the peer is :meth:`admittance.export.DeployedController.run`, one NumPy
matrix-vector product per sample (what a Python control loop would do), timed on the same
inputs.

Cases: the paper's joint (8 controller states) and ``chain:7`` (14 plant states, 7
joints; 56 controller states). Target: a step in under 10 µs (1 % of a 1 kHz period).
Accuracy: the largest deviation of the C double output from the Python runtime model
(:class:`admittance.export.Runtime`, the same guarded step), relative to ``max |u|``
(the export's own tests hold it to 1e-12).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _harness import row

DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "admittance_controller.h"
#define N_IN 1000
int main(int argc, char **argv)
{
    static double y[N_IN][ADMITTANCE_NY], w2[N_IN][ADMITTANCE_NW2];
    double u[ADMITTANCE_NU], sink = 0.0;
    long steps = argc > 1 ? atol(argv[1]) : 1000000L, k;
    int i;
    struct timespec t0, t1;
    admittance_controller_state s;
    for (k = 0; k < N_IN; ++k) {
        for (i = 0; i < ADMITTANCE_NY; ++i) {
            y[k][i] = 0.1 * (double)((k * 7 + i) % 13) / 13.0;
        }
        for (i = 0; i < ADMITTANCE_NW2; ++i) {
            w2[k][i] = 4.0 * (double)((k * 3 + i) % 17) / 17.0;
        }
    }
    admittance_controller_init(&s);
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (k = 0; k < steps; ++k) {
        admittance_controller_step(&s, y[k % N_IN], w2[k % N_IN], u);
        sink += u[0];
        if ((k % N_IN) == N_IN - 1) {
            admittance_controller_reset(&s);
        }
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("%.6f %g\n", ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / (double)steps, sink);
    return 0;
}
"""

CHECK = r"""
#include <stdio.h>
#include "admittance_controller.h"
int main(void)
{
    admittance_controller_state s;
    double y[ADMITTANCE_NY], w2[ADMITTANCE_NW2], u[ADMITTANCE_NU];
    int i;
    admittance_controller_init(&s);
    for (;;) {
        for (i = 0; i < ADMITTANCE_NY; ++i) {
            if (scanf("%lf", &y[i]) != 1) {
                return 0;
            }
        }
        for (i = 0; i < ADMITTANCE_NW2; ++i) {
            if (scanf("%lf", &w2[i]) != 1) {
                return 1;
            }
        }
        admittance_controller_step(&s, y, w2, u);
        for (i = 0; i < ADMITTANCE_NU; ++i) {
            printf("%.17g%c", u[i], i + 1 < ADMITTANCE_NU ? ' ' : '\n');
        }
    }
}
"""


def _build(cc: str, directory: Path, driver: str, name: str) -> Path:
    (directory / f"{name}.c").write_text(driver)
    exe = directory / name
    subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Werror", "-pedantic", "-o", str(exe),
                    str(directory / f"{name}.c"), str(directory / "admittance_controller.c")],
                   check=True, capture_output=True, text=True)
    return exe


def _case(label: str, problem, cc: str, quick: bool) -> list[dict]:
    from admittance.export import Runtime, deploy, render_c, write_files
    from admittance.synthesis import design

    d = design(problem)
    dep = deploy(d, 1000.0, measure_float=False)
    N = 2000 if quick else 20000
    t = np.arange(N) / 1000.0
    P = d.problem.plant
    y = 0.1 * np.sin(2 * np.pi * 0.5 * t)[:, None] * np.ones((1, P.p))
    w2 = 4.0 * np.sin(np.pi * t)[:, None] * np.ones((1, P.q2))
    t0 = time.perf_counter()
    u_py = dep.run(y, w2)
    t_py = (time.perf_counter() - t0) / N
    u_py = Runtime(dep).run(y, w2).u  # what the C step runs: the guarded controller
    size = f"{label}, {dep.A.shape[0]} states"
    out = []
    with tempfile.TemporaryDirectory(prefix="bench-export-") as tmp:
        tmpd = Path(tmp)
        for precision in ("double", "float"):
            write_files(tmpd, render_c(dep, precision))
            exe = _build(cc, tmpd, DRIVER, "bench")
            steps = 200_000 if quick else 2_000_000
            ns = min(float(subprocess.run([str(exe), str(steps)], check=True, capture_output=True, text=True)
                           .stdout.split()[0]) for _ in range(1 if quick else 5))
            chk = _build(cc, tmpd, CHECK, "check")
            text = "\n".join(" ".join(f"{v:.17g}" for v in r) for r in np.hstack([y, w2])) + "\n"
            res = subprocess.run([str(chk)], input=text, check=True, capture_output=True, text=True).stdout
            u_c = np.array([[float(v) for v in line.split()] for line in res.strip().splitlines()])
            dev = float(np.abs(u_c - u_py).max() / np.abs(u_py).max())
            out.append(row(f"C controller step ({precision})", size, ns * 1e-9, {"python step": t_py},
                           accuracy={"max |u_C - u_py| / max|u|": dev}, target="< 10 us per step",
                           met=None if quick else ns < 10_000,
                           note=f"{ns:.0f} ns per step"))
    return out


#: Both environments (``benchmarks/run.py``): the README quotes the default one.
ENVIRONMENTS = ("one", "default")


def rows(quick: bool) -> list[dict]:
    from admittance.examples import by_name, paper

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        print("bench_export skipped: no C compiler (cc or gcc) on this machine", file=sys.stderr)
        return []
    out = _case("paper", paper(), cc, quick)
    if not quick:
        out += _case("chain:7 (14 plant states)", by_name("chain:7"), cc, quick)
    return out
