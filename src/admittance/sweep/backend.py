"""The interface every execution backend of a sweep implements (:class:`Backend`); the backends import it, never the reverse.

A backend runs module-level task functions somewhere (local worker processes,
:class:`~admittance.sweep.local.LocalPool`; a Dask cluster, :class:`~admittance.sweep.dask.DaskBackend`)
and hands each result back to the parent as it arrives. The run picks one by name from
:data:`admittance.sweep.execute.BACKENDS`, as dask picks a scheduler from its table of named
schedulers, and sees only this interface.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, Callable, ClassVar, Sequence

if TYPE_CHECKING:
    from .options import SweepOptions

__all__ = ["Backend"]


class Backend(ABC):
    """Where the tasks of one sweep run; closed once by the run (:meth:`close`), however it ends.

    The run calls :meth:`prepare` as soon as the output directory is locked (work that can overlap
    the validation and the nominal design), :meth:`open` once every case is validated, then
    :meth:`map` for each phase.
    """

    #: Whether the figures are drawn by this backend's workers (else by the parent, after the rows).
    draws_figures: ClassVar[bool] = False

    @classmethod
    @abstractmethod
    def from_options(cls, options: SweepOptions) -> Backend:
        """The backend for a sweep's options (nothing started yet).

        Parameters
        ----------
        options
            The sweep's options.
        """

    def prepare(self) -> None:
        """Start what can start while the parent still validates the cases and designs (default: nothing)."""
        return None

    def open(self) -> None:
        """Get ready to run tasks, once every case is validated (default: nothing)."""
        return None

    def share(self, obj: Any) -> Any:
        """What to pass to the tasks in place of ``obj``, a value every task of a phase takes (default: ``obj``).

        Parameters
        ----------
        obj
            The shared value (the task spec).
        """
        return obj

    @abstractmethod
    def map(self, fn: Callable[..., Any], argsets: Sequence[tuple[Any, ...]],
            done: Callable[[int, Any], None], *, then: Callable[[], Any] | None = None) -> None:
        """Run ``fn(*args)`` for every ``args`` of ``argsets``; call ``done(i, result)`` here as each finishes.

        Parameters
        ----------
        fn
            A module-level function (pickled by reference).
        argsets
            Arguments of each task.
        done
            Called in this process with the task's index and result, in order of completion.
        then
            A module-level function a worker left without a task may run meanwhile (an import the
            next phase needs); a backend may ignore it.

        Raises
        ------
        BaseException
            Whatever a task or ``done`` raised, or an interrupt; the tasks still queued are cancelled.
        """

    @abstractmethod
    def close(self, cancel: bool = False) -> None:
        """Release the backend's resources.

        Parameters
        ----------
        cancel
            The sweep failed or was interrupted: do not wait for running tasks.
        """
