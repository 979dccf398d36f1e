"""What a sweep runs: its :class:`Mode` and its options (:class:`SweepOptions`, validated once by :func:`~admittance.sweep.run.run_sweep`).

The options cross the modules of a run as one frozen value, not as a dozen keyword arguments
handed down from call to call.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

__all__ = ["Mode", "SweepOptions", "DEFAULT_BATCH"]


class Mode(str, Enum):
    """What a task computes for each of its cases (the value is the name the CLI and ``sweep.json`` use).

    ``EVALUATE``: the figures of one fixed design (the nominal or a saved one) on the case's plant;
    ``DESIGN``: a design for the case's plant, with its certificate; ``CROSS``: the second phase of
    a design sweep, each case's design evaluated on a grid neighbour's plant (never chosen by a user).
    """

    EVALUATE = "evaluate"
    DESIGN = "design"
    CROSS = "cross"

    def __str__(self) -> str:
        return self.value


#: Cases per task by mode: an evaluate case of the paper example takes ~50 ms, so 20 make a task of
#: about a second, against a Dask overhead of a few milliseconds per task; a design is its own task.
DEFAULT_BATCH = {Mode.EVALUATE: 20, Mode.DESIGN: 1, Mode.CROSS: 10}


@dataclass(frozen=True)
class SweepOptions:
    """The options of one sweep, validated (:func:`~admittance.sweep.run.run_sweep` builds it once).

    Attributes
    ----------
    mode
        :attr:`Mode.EVALUATE` or :attr:`Mode.DESIGN`.
    design
        Evaluate mode: the design to evaluate (``None``: the nominal design).
    out
        Output directory.
    backend
        Name of the execution backend (a key of :data:`admittance.sweep.execute.BACKENDS`).
    workers
        Local worker processes, capped at the cores and the tasks (local backend).
    scheduler
        Dask scheduler address or ``distributed.Client`` (Dask backend), else ``None``.
    resume
        Continue the sweep in ``out``.
    batch
        Cases per task of the first phase.
    simulate
        Add the time-domain metrics (evaluate mode).
    progress
        Progress bar on a terminal (``False``: never).
    heatmap
        Two parameters of the heat map, or ``None``.
    figures
        Write the figures.
    envelope
        Design mode: design each case for its grid cell (:class:`~admittance.sweep.schedule.CellEnvelope`).
    """

    mode: Mode
    design: Any
    out: Path
    backend: str
    workers: int
    scheduler: Any
    resume: bool
    batch: int
    simulate: bool
    progress: bool | None
    heatmap: tuple[str, ...] | None
    figures: bool
    envelope: bool = False
