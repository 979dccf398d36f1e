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
* :meth:`LocalPool.map` hands each finished task's result to a callback in the parent as it
  arrives (rows are appended there while the workers go on);
* the two figures are drawn by two tasks, side by side on two workers; a worker left without a
  task at the end of the sweep imports matplotlib meanwhile (``then`` of :meth:`LocalPool.map`).

The workers run with one BLAS thread each (:func:`admittance._threads.single_thread`, in the
initializer and around every task): the matrices are small, and competing BLAS threads slow a
loaded machine down.
The tasks are the same functions the Dask backend runs (:mod:`admittance.sweep.dask`; both implement
:class:`~admittance.sweep.backend.Backend`), so the rows do not depend on the pool.

No process outlives the sweep, however it ends:

* the workers ignore SIGINT (a Ctrl-C reaches the whole process group; the parent alone handles
  it, so one line is printed, not a traceback per worker);
* on an interrupt or an error the parent terminates the workers (:meth:`LocalPool.close` with
  ``cancel``) instead of waiting for their running tasks;
* if the parent is killed (SIGKILL, which it cannot handle), the fork server and the workers
  notice and exit: on Linux through ``PR_SET_PDEATHSIG`` (the kernel sends them SIGKILL when
  their parent dies: the fork server's parent is the sweep, a worker's the fork server), elsewhere
  through a thread that checks every :data:`WATCH_PERIOD` seconds whether the sweep's process is
  still alive (:func:`guard_parent`).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import TYPE_CHECKING, Any, Callable, Sequence

from .backend import Backend

if TYPE_CHECKING:
    from .options import SweepOptions

__all__ = ["LocalPool", "PRELOAD", "start_fork_server", "guard_parent", "worker_limit", "PARENT_ENV", "WATCH_PERIOD"]

#: Modules the fork server imports before it forks a worker (every worker has them loaded); the first,
#: :mod:`admittance.sweep._forkserver`, ties the fork server's life to the sweep's (:func:`guard_parent`).
PRELOAD = ("admittance.sweep._forkserver", "admittance.sweep.tasks", "admittance.sweep.evaluate",
           "admittance.synthesis")
#: Environment variable holding the process id of the sweep that started the fork server.
PARENT_ENV = "ADMITTANCE_SWEEP_PARENT"
#: Seconds between two checks of the parent's life where ``PR_SET_PDEATHSIG`` is not available.
WATCH_PERIOD = 0.5
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def guard_parent(parent: int) -> None:
    """End this process when the process ``parent`` (its parent) dies, even by SIGKILL.

    On Linux the kernel does it (``prctl(PR_SET_PDEATHSIG, SIGKILL)``, through ctypes); elsewhere a
    daemon thread checks every :data:`WATCH_PERIOD` seconds that this process's parent is still
    ``parent`` and exits at once (``os._exit``) when it is not. A parent already gone (the race
    before the call) ends the process now.

    Parameters
    ----------
    parent
        Process id of the parent whose death must end this process.
    """
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0:
                if os.getppid() != parent:  # died before the call: no signal will come
                    os._exit(1)
                return
        except (OSError, AttributeError):  # no usable libc: fall back on the thread
            pass

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(WATCH_PERIOD)
        os._exit(1)

    threading.Thread(target=watch, name="sweep-parent-watch", daemon=True).start()


def worker_limit(requested: int | None, tasks: int, cpus: int | None = None) -> tuple[int, str]:
    """The number of local workers to start, and why it is fewer than requested ("" if it is not).

    More workers than tasks would idle, and more than the machine's cores only compete for them (each
    case is a CPU-bound computation on one core, and every worker holds its own copy of the modules);
    so the count is capped at both (at least 1).

    Parameters
    ----------
    requested
        ``--workers`` (``None``: every core).
    tasks
        Number of tasks of the sweep's first phase.
    cpus
        Cores available (default: those this process may run on).

    Returns
    -------
    (int, str)

    Examples
    --------
    >>> worker_limit(1000, 3, cpus=2)
    (2, '--workers 1000 is more than the 2 cores of this machine; using 2')
    >>> worker_limit(None, 1, cpus=8)
    (1, '')
    """
    if cpus is None:
        try:
            cpus = len(os.sched_getaffinity(0))
        except (AttributeError, OSError):
            cpus = os.cpu_count() or 1
    cpus = max(1, int(cpus))
    want = cpus if requested is None else int(requested)
    n = max(1, min(want, cpus, max(1, tasks)))
    if requested is None or n == want:
        return n, ""
    if want > cpus and cpus <= max(1, tasks):
        return n, f"--workers {want} is more than the {cpus} cores of this machine; using {n}"
    return n, f"--workers {want} is more than the sweep's {tasks} task{'s' if tasks != 1 else ''}; using {n}"


_HELD: list[Any] = []  # the worker's thread limit, held (a context left by garbage collection would restore)


def start_fork_server() -> None:
    """Start the fork server that forks the workers, if it is not running: it imports :data:`PRELOAD`
    in its own process while this one goes on (the CLI calls it before it loads the configuration)."""
    from multiprocessing import forkserver

    if threading.current_thread() is not threading.main_thread():
        return  # PR_SET_PDEATHSIG watches the thread that forks: the server must come from the main one
    os.environ[PARENT_ENV] = str(os.getpid())  # read by admittance.sweep._forkserver in the server
    mp.get_context("forkserver").set_forkserver_preload(list(PRELOAD))
    forkserver.ensure_running()  # spawns the server and returns; it imports PRELOAD meanwhile


def _noop() -> None:
    """A task that does nothing (it makes the pool fork a worker)."""


def _worker_init(parent: int) -> None:
    """Worker initializer: ignore SIGINT, exit with the fork server (``parent``), one BLAS thread for life.

    Parameters
    ----------
    parent
        Process id of the fork server that forked this worker (0: unknown, no guard).
    """
    from .._threads import single_thread

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles a Ctrl-C and ends the workers
    if parent:
        guard_parent(parent)
    limit = single_thread()
    limit.__enter__()  # never left: the worker exits with it
    _HELD.append(limit)


class LocalPool(Backend):
    """Up to ``workers`` local processes for the tasks of one sweep (a context manager): the ``"local"`` backend.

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

    #: The figures are drawn side by side on the workers.
    draws_figures = True

    @classmethod
    def from_options(cls, options: SweepOptions) -> LocalPool:
        """A pool of ``options.workers`` processes (not started).

        Parameters
        ----------
        options
            The sweep's options (``workers`` already capped at the cores and the tasks).
        """
        return cls(options.workers)

    def prepare(self) -> None:
        """Start the fork server and fork the workers in the background (:meth:`start`, :meth:`prestart`)."""
        self.start().prestart()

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
            from multiprocessing import forkserver

            start_fork_server()
            server = getattr(forkserver._forkserver, "_forkserver_pid", None)
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=self.ctx,
                                             initializer=_worker_init, initargs=(int(server or 0),))
        return self._pool

    def map(self, fn: Callable[..., Any], argsets: Sequence[tuple[Any, ...]],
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
        if pool is None:
            return
        if cancel:  # the running tasks are not waited for: their workers are ended now
            for proc in list(getattr(pool, "_processes", {}).values()):
                try:
                    proc.terminate()
                except (OSError, AttributeError, ValueError):
                    pass
        pool.shutdown(wait=not cancel, cancel_futures=cancel)

    def _join_spawner(self) -> None:
        spawner, self._spawner = self._spawner, None
        if spawner is not None:
            spawner.join()

    def __enter__(self) -> "LocalPool":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.close(cancel=exc[0] is not None)
