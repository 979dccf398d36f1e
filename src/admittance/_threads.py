"""BLAS thread policy: one thread for the matrix sizes where threads only cost, the default above.

Every problem of this package is small for a multi-threaded BLAS: the kernels are
eigenvalue problems, Schur forms, SVDs and Riccati solutions of order ``2n`` to
``8n`` for ``n`` plant states, with many small BLAS calls each. OpenBLAS starts one
thread per core and its threads spin between calls; on a 2-core machine that is
also running anything else, they make the eigenvalue kernels many times slower.
Measured on the project's machine (2 cores, OpenBLAS 0.3.30/0.3.31,
``SkylakeX`` kernels, the machine loaded by other jobs), time with the default
threads over time with one thread, the same process, interleaved, best of
several runs (``python benchmarks/bench_threads.py``; two runs an hour apart,
the second in ``make bench``):

=========  ===========  ===========  ===========  ===========  ===========
order      eigvals      schur        svd          matmul       solve
=========  ===========  ===========  ===========  ===========  ===========
100        35, 2.0      3.3, 2.4     22, 1.6      1.0, 0.99    0.82, 0.73
200        3.7, 10      2.9, 2.3     11, 16       0.98, 0.62   0.55, 70
400        16, 26       12, 18       6.2, 8.8     36, 0.65     4.6, 2.6
800        8.6          8.2          4.4          1.2          2.2
=========  ===========  ===========  ===========  ===========  ===========

The eigenvalue, Schur and SVD kernels that dominate a design never gained from
threads (2 to 35 times slower); matrix products and LU solves sometimes gained
up to a factor 0.55 at orders 200-400 and as often lost. ``admittance.design(
examples.chain(25), gamma="optimal")`` (50 states, kernels up to order about
400) took 22.2 s with the default threads against 5.3 s with one (issue 14, a
quiet machine); with this policy, 5.14 s in the default environment against 4.85 s
with ``OPENBLAS_NUM_THREADS=1`` (fresh processes, interleaved, best of two: ``make
bench``, a quiet machine). The policy therefore runs one BLAS thread below
:data:`ONE_THREAD_BELOW` (the order of the largest matrix a call works on,
estimated by each entry point from its state dimension), which is above every
size measured (the largest, ``chain(50)`` at an estimated order of 1000, was
2.3 times slower with threads: 34.1 s against 14.6 s), and leaves the libraries'
default above it, where the large matrix products of a bigger problem may gain
from threads on a quiet machine.

The policy is applied by :func:`with_blas_policy` at the public entry points
(:func:`admittance.design`, :func:`admittance.simulation.simulate`, the analysis
functions, the sampled-data tests), so the Python API and the CLI behave alike.
Nested calls inherit the decision of the outermost one. The user's own explicit
setting wins:

* an environment variable (:data:`THREAD_VARIABLES`, e.g. ``OPENBLAS_NUM_THREADS``)
  set: the policy does nothing;
* a ``threadpoolctl.threadpool_limits`` (or ``set_num_threads``) in force: the
  policy does nothing when any BLAS library runs a thread count other than the
  one it had when this package first saw it (at the import of its numerical
  modules, or the first call after the library was loaded). A limit equal to a
  library's default cannot be told apart from none: to force threads on small
  problems, set an environment variable.

Libraries are found with :class:`threadpoolctl.ThreadpoolController`, rescanned
when new modules were imported since the last scan (how new BLAS copies arrive);
the thread counts are switched through the controller's per-library handles,
a few microseconds per call.
"""

from __future__ import annotations

import functools
import os
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

__all__ = [
    "ONE_THREAD_BELOW",
    "THREAD_VARIABLES",
    "blas_policy",
    "with_blas_policy",
    "user_setting",
    "state_order",
    "system_order",
    "problem_order",
    "single_thread",
]

#: Kernel matrix order from which the libraries' default thread count is kept; below it one
#: BLAS thread runs (measured: threads never paid off up to kernel order 800, module docstring, and the
#: design of ``chain(50)``, estimated order 1000, took 34.1 s with the default threads against 14.6 s
#: with one: ``make bench``).
ONE_THREAD_BELOW = 2000

#: Environment variables by which a user sets BLAS threads explicitly (any one set: hands off).
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                    "BLIS_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")

F = TypeVar("F", bound=Callable[..., Any])


class _Registry:
    """The BLAS libraries of the process and the thread counts they had when first seen."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.libs: list[Any] = []
        self.defaults: dict[str, int] = {}
        self.default_counts: list[int] = []
        self.modules = -1
        self.depth = 0
        self.saved: list[tuple[Any, int]] = []
        self.environment = _environment_setting()

    def scan(self) -> list[Any]:
        """The BLAS library handles, rescanned if modules were imported since the last scan."""
        if len(sys.modules) != self.modules:
            try:
                from threadpoolctl import ThreadpoolController

                libs = [lib for lib in ThreadpoolController().lib_controllers if lib.user_api == "blas"]
            except Exception:  # no threadpoolctl or an unreadable library: no policy, never a failure
                libs = []
            for lib in libs:
                self.defaults.setdefault(lib.filepath, int(lib.get_num_threads()))
            self.libs = libs
            self.default_counts = [self.defaults[lib.filepath] for lib in libs]
            self.modules = len(sys.modules)
        return self.libs

    def enter(self, order: int) -> None:
        """Start an entry point's block: the outermost one sets one thread if the policy says so."""
        with self.lock:
            self.depth += 1
            if self.depth > 1 or self.environment or order >= ONE_THREAD_BELOW:
                return
            libs = self.scan()
            counts = [lib.get_num_threads() for lib in libs]
            if counts != self.default_counts:  # a limit of the user's is in force
                return
            self.saved = [(lib, c) for lib, c in zip(libs, counts) if c != 1]
            for lib, _ in self.saved:
                lib.set_num_threads(1)

    def exit(self) -> None:
        """End a block: the outermost one restores the thread counts it changed."""
        with self.lock:
            self.depth -= 1
            if self.depth == 0 and self.saved:
                for lib, c in self.saved:
                    lib.set_num_threads(c)
                self.saved = []


def _environment_setting() -> str | None:
    for var in THREAD_VARIABLES:
        value = os.environ.get(var)
        if value:
            return f"{var}={value}"
    return None


_REGISTRY = _Registry()


def user_setting() -> str | None:
    """What the user set explicitly, or ``None``: a variable of :data:`THREAD_VARIABLES`, or a limit in force.

    The environment is read once, when this module is imported (the BLAS libraries
    read it when they load; a variable set later changes nothing).

    Returns
    -------
    str or None
        A one-line description (``"OPENBLAS_NUM_THREADS=1"``,
        ``"threadpool limit on libscipy_openblas...: 3 threads (default 2)"``), or
        ``None`` when the policy applies.
    """
    if _REGISTRY.environment:
        return _REGISTRY.environment
    with _REGISTRY.lock:
        for lib in _REGISTRY.scan():
            now, default = int(lib.get_num_threads()), _REGISTRY.defaults[lib.filepath]
            if now != default:
                return f"threadpool limit on {os.path.basename(lib.filepath)}: {now} threads (default {default})"
    return None


@contextmanager
def blas_policy(order: int) -> Iterator[None]:
    """Run the block with one BLAS thread if ``order < ONE_THREAD_BELOW`` (module docstring).

    Parameters
    ----------
    order
        Order of the largest matrix the block works on (estimated).

    Nested blocks keep the decision of the outermost one; the thread counts are
    restored on exit, also on an exception. The counts are process-wide: another
    thread calling in while a block runs shares its decision.
    """
    _REGISTRY.enter(order)
    try:
        yield
    finally:
        _REGISTRY.exit()


def state_order(G: Any) -> int:
    """Number of states of a system in any accepted form (``0`` if it cannot be told; validation is elsewhere).

    Parameters
    ----------
    G
        A :class:`control.StateSpace`, an :class:`~admittance._lti.SS`, an
        ``(A, B, C, D)`` tuple, or anything else (``0``).
    """
    try:
        A = G[0] if isinstance(G, tuple) else getattr(G, "A")
        shape = getattr(A, "shape", None)
        return int(shape[0]) if shape else len(A)
    except Exception:
        return 0


def system_order(G: Any, *args: Any, **kwargs: Any) -> int:
    """Kernel order of an analysis call on ``G``: ``2n``, its Hamiltonian pencils (extra arguments ignored).

    Parameters
    ----------
    G
        The system (see :func:`state_order`).
    *args, **kwargs
        The analysis function's other arguments, ignored.
    """
    return 2 * state_order(G)


def problem_order(problem: Any, *args: Any, **kwargs: Any) -> int:
    """Kernel order of a design or simulation of ``problem``: ``8n + 2 n_d``.

    The largest loop it analyses is the ``w1`` loop (plant, observer, desired model and
    ``Q``: about ``4n + n_d`` states), through Hamiltonian pencils of twice that order.

    Parameters
    ----------
    problem
        An :class:`~admittance.problem.AdmittanceProblem`.
    *args, **kwargs
        The entry point's other arguments, ignored.
    """
    n = state_order(problem.plant)
    nd = int(getattr(problem.desired, "Ad").shape[0])
    return 8 * n + 2 * nd


def with_blas_policy(order_of: Callable[..., int]) -> Callable[[F], F]:
    """Decorator: run the function under :func:`blas_policy` with ``order_of(*args, **kwargs)``.

    Parameters
    ----------
    order_of
        Estimate of the largest kernel matrix order from the call's arguments;
        an exception in it counts as order ``0`` (the function validates its
        arguments itself).
    """

    def decorate(fn: F) -> F:
        @functools.wraps(fn)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            if _REGISTRY.depth:  # inside another entry point: its decision holds
                return fn(*args, **kwargs)
            try:
                order = int(order_of(*args, **kwargs))
            except Exception:
                order = 0
            _REGISTRY.enter(order)
            try:
                return fn(*args, **kwargs)
            finally:
                _REGISTRY.exit()

        return wrapper  # type: ignore[return-value]

    return decorate


@contextmanager
def single_thread() -> Iterator[None]:
    """Run the block with one BLAS thread, whatever the user set; restore the counts on exit.

    For work that runs one process per core and whose results must not depend on the thread
    count: the tasks of a sweep (:mod:`admittance.sweep`), and the nominal design a resumed sweep
    must reproduce bit for bit. Entry points called inside see a limit in force and keep it
    (:func:`blas_policy` stands aside).
    """
    with _REGISTRY.lock:
        saved = [(lib, int(lib.get_num_threads())) for lib in _REGISTRY.scan()]
        for lib, count in saved:
            if count != 1:
                lib.set_num_threads(1)
    try:
        yield
    finally:
        with _REGISTRY.lock:
            for lib, count in saved:
                if count != 1:
                    lib.set_num_threads(count)


# Record the libraries' defaults now, at the import of the numerical modules (before a user's limit, usually).
_REGISTRY.scan()
