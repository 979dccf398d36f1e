"""Local worker processes of a sweep, started while the parent still prepares the sweep.

What a local sweep does outside its cases is serial: the parent validates every case, makes the
nominal design, then waits for the workers, and at the end draws the figures. :class:`LocalPool`
takes the workers' start-up off that path and puts the figures on the workers:

* :meth:`LocalPool.start` (or :func:`start_fork_server`, which the CLI calls before it even
  loads the configuration) starts the fork server at once (it imports the numerical modules,
  :data:`PRELOAD`, in its own process, on the core the parent does not use), and
  :meth:`LocalPool.prestart` has the workers forked from it by a background thread, *while* the
  parent validates the cases and designs: they are ready to compute when the first task comes;
* the same worker processes run the tasks of every phase (cases, cross-checks, figures), so they
  start once per sweep;
* :meth:`LocalPool.run` hands each finished task's result to a callback in the parent as it
  arrives (rows are appended there while the workers go on);
* the two figures are drawn by two tasks, side by side on two workers; a worker left without a
  task at the end of the sweep imports matplotlib meanwhile (``then`` of :meth:`LocalPool.run`).

The workers run with one BLAS thread each (:func:`admittance._threads.single_thread`, in the
initializer and around every task): the matrices are small, and competing BLAS threads slow a
loaded machine down.
The tasks are the same functions the Dask path runs, so the rows do not depend on the pool.
"""

from __future__ import annotations

import multiprocessing as mp
import threading
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, Callable, Sequence

__all__ = ["LocalPool", "PRELOAD", "start_fork_server"]

#: Modules the fork server imports before it forks a worker (every worker has them loaded).
PRELOAD = ("admittance.sweep.run", "admittance.sweep.evaluate", "admittance.synthesis")


_HELD: list[Any] = []  # the worker's thread limit, held (a context left by garbage collection would restore)


def start_fork_server() -> None:
    """Start the fork server that forks the workers, if it is not running: it imports :data:`PRELOAD`
    in its own process while this one goes on (the CLI calls it before it loads the configuration)."""
    from multiprocessing import forkserver

    mp.get_context("forkserver").set_forkserver_preload(list(PRELOAD))
    forkserver.ensure_running()  # spawns the server and returns; it imports PRELOAD meanwhile


def _noop() -> None:
    """A task that does nothing (it makes the pool fork a worker)."""


def _worker_init() -> None:
    """Worker initializer: one BLAS thread for the process's life (:func:`admittance._threads.single_thread`)."""
    from .._threads import single_thread

    limit = single_thread()
    limit.__enter__()  # never left: the worker exits with it
    _HELD.append(limit)


class LocalPool:
    """Up to ``workers`` local processes for the tasks of one sweep (a context manager).

    Parameters
    ----------
    workers
        Largest number of worker processes; a phase with fewer tasks starts fewer.
    """

    def __init__(self, workers: int) -> None:
        self.workers = int(workers)
        self.ctx = mp.get_context("forkserver")
        self._pool: ProcessPoolExecutor | None = None
        self._spawner: threading.Thread | None = None

    def start(self) -> "LocalPool":
        """Start the fork server now (:func:`start_fork_server`); return ``self``."""
        start_fork_server()
        return self

    def prestart(self) -> None:
        """Fork the worker processes now, from a background thread, so they are ready when the tasks come.

        Forking waits for the fork server's imports; the thread waits, not the caller, which goes
        on validating and designing meanwhile. The workers then run their own start-up (the main
        module's import, the initializer) at the same time.
        """
        pool = self._executor()

        def spawn() -> None:
            for _ in range(self.workers):
                pool.submit(_noop)

        self._spawner = threading.Thread(target=spawn, name="sweep-worker-start", daemon=True)
        self._spawner.start()

    def _executor(self) -> ProcessPoolExecutor:
        if self._pool is None:  # processes are forked on demand, one per task until ``workers``
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=self.ctx,
                                             initializer=_worker_init)
        return self._pool

    def run(self, fn: Callable[..., Any], argsets: Sequence[tuple[Any, ...]],
            done: Callable[[int, Any], None], *, then: Callable[[], Any] | None = None) -> None:
        """Run ``fn(*args)`` for every ``args`` of ``argsets``; call ``done(i, result)`` as each finishes.

        Parameters
        ----------
        fn
            A module-level function (pickled by reference).
        argsets
            Arguments of each task.
        done
            Called in this process with the task's index and result, in order of completion.
        then
            A module-level function queued ``workers`` times behind the tasks and not waited for:
            a worker with no task left runs it while the others finish theirs (an import the
            next phase needs).

        Raises
        ------
        BaseException
            Whatever a task or ``done`` raised, or an interrupt; the tasks still queued are
            cancelled and the pool is shut down without waiting.
        """
        if not argsets:
            return
        self._join_spawner()
        pool = self._executor()
        try:
            pending: dict[Future, int] = {pool.submit(fn, *args): i for i, args in enumerate(argsets)}
            if then is not None:
                for _ in range(self.workers):
                    pool.submit(then)
            while pending:
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for f in finished:
                    done(pending.pop(f), f.result())
        except BaseException:  # an interrupt or a broken pool: drop the queued tasks, keep what was handed on
            self.close(cancel=True)
            raise

    def close(self, cancel: bool = False) -> None:
        """Shut the worker processes down (``cancel``: drop queued tasks and do not wait).

        Parameters
        ----------
        cancel
            Cancel the queued tasks and return without waiting for the running ones.
        """
        self._join_spawner()
        pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=not cancel, cancel_futures=cancel)

    def _join_spawner(self) -> None:
        spawner, self._spawner = self._spawner, None
        if spawner is not None:
            spawner.join()

    def __enter__(self) -> "LocalPool":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.close(cancel=exc[0] is not None)
