"""Running a phase of a sweep on a backend picked by name from :data:`BACKENDS` (as dask picks its schedulers).

:func:`backend_name` says which backend a sweep's ``scheduler`` argument asks for, :func:`get_backend`
builds it from the sweep's options, and :func:`execute` runs one phase's batches on it, handing each
finished task's rows on and advancing the progress bar (:func:`admittance._progress.count_display`).
"""

from __future__ import annotations

from typing import Any, Callable

from .._progress import count_display
from .backend import Backend
from .dask import DaskBackend
from .local import LocalPool
from .options import SweepOptions
from .tasks import SweepSpec, run_batch

__all__ = ["BACKENDS", "backend_name", "get_backend", "batches", "execute"]

#: The execution backends by name: ``"local"``, worker processes of this machine (the default);
#: ``"dask"``, an existing Dask cluster.
BACKENDS: dict[str, type[Backend]] = {
    "local": LocalPool,
    "dask": DaskBackend,
}


def backend_name(scheduler: Any) -> str:
    """The name of the backend a sweep's ``scheduler`` argument asks for: ``"local"`` (``None``) or ``"dask"``.

    Parameters
    ----------
    scheduler
        ``None``, a Dask scheduler address or a ``distributed.Client``.
    """
    return "local" if scheduler is None else "dask"


def get_backend(options: SweepOptions) -> Backend:
    """The backend ``options.backend`` of :data:`BACKENDS`, built from the options (nothing started yet).

    Parameters
    ----------
    options
        The sweep's options.
    """
    return BACKENDS[options.backend].from_options(options)


def batches(items: list[tuple[str, Any]], size: int) -> list[list[tuple[str, Any]]]:
    """``items`` in consecutive batches of ``size`` (the last one shorter), one per task.

    Parameters
    ----------
    items
        ``(case_id, params)`` pairs.
    size
        Cases per task.

    Examples
    --------
    >>> batches([("a", {}), ("b", {}), ("c", {})], 2)
    [[('a', {}), ('b', {})], [('c', {})]]
    """
    return [items[i:i + size] for i in range(0, len(items), size)]


def execute(backend: Backend, spec: SweepSpec, tasks: list[list[tuple[str, Any]]],
            on_rows: Callable[[list[dict[str, Any]]], None], *, progress: bool | None, label: str,
            then: Callable[[], Any] | None = None) -> list[float]:
    """Run ``tasks`` (:func:`~admittance.sweep.tasks.run_batch`) and hand each task's rows to ``on_rows`` as it finishes.

    Parameters
    ----------
    backend
        Where the tasks run.
    spec
        The task spec (shared by every task: :meth:`Backend.share`).
    tasks
        The batches.
    on_rows
        Called here with each finished task's rows.
    progress
        Progress bar on a terminal (``False``: never).
    label
        What the bar counts.
    then
        Passed to :meth:`Backend.map`.

    Returns
    -------
    list of float
        Each task's compute time, in order of completion.
    """
    times: list[float] = []
    if not tasks:
        return times
    with count_display(label, sum(len(t) for t in tasks), enabled=progress) as advance:
        def done(i: int, result: tuple[list[dict[str, Any]], float]) -> None:
            rows, secs = result
            times.append(secs)
            on_rows(rows)
            advance(len(tasks[i]))

        shared = backend.share(spec)
        backend.map(run_batch, [(shared, t) for t in tasks], done, then=then)
    return times
