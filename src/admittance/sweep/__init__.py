"""Robustness sweeps and pose-scheduled designs (beyond the paper: its guarantees hold at one operating point).

A sweep runs many *cases* (:mod:`~admittance.sweep.cases`: a grid, a seeded random sample or a
file) of the plant (:mod:`~admittance.sweep.plant`: payload, friction, stiffness and inertia
scales, sensor noise, sampling rate, the environment on the interaction port) in one of two modes:

* ``evaluate`` (:mod:`~admittance.sweep.evaluate`) — one fixed design against every perturbed
  plant: stability, exact passivity of the perturbed ``T_z2w2`` (continuous and sampled at the
  rate), ``||T_z1w1||_inf``, ``||T_z1w2||_inf``, the loop coupled with the environment;
* ``design`` (:mod:`~admittance.sweep.schedule`) — a design per case (a gain schedule) with its
  certificate, and each design checked at its grid neighbours.

:mod:`~admittance.sweep.run` executes the cases in batches (:mod:`~admittance.sweep.tasks`) on an
execution backend picked by name from :data:`admittance.sweep.execute.BACKENDS` (local worker
processes, :mod:`~admittance.sweep.local`, or a Dask cluster, :mod:`~admittance.sweep.dask`, both
behind :class:`~admittance.sweep.backend.Backend`) and writes the rows as they finish
(:mod:`~admittance.sweep.table`), resumable (:mod:`~admittance.sweep.manifest`); in design mode
:mod:`~admittance.sweep.design_phase` cross-checks the schedule; :mod:`~admittance.sweep.summary`
makes the summary and the figures. The modes are :class:`~admittance.sweep.options.Mode`.

Examples
--------
>>> from admittance.sweep import grid_cases
>>> len(grid_cases({"payload": [-1.0, 0.0, 1.0], "damping_scale": [0.5, 1.5]}))
6
"""

from __future__ import annotations

import importlib
from typing import Any

# Imported on first use, so that registering the command in the CLI stays light (no scipy).
_WHERE = {
    "PARAMETERS": "cases", "Case": "cases", "CaseSet": "cases", "CaseError": "cases", "SweepSettings": "cases",
    "grid_cases": "cases", "random_cases": "cases", "read_cases": "cases", "parse_axis": "cases",
    "PlantFamily": "plant", "Environment": "plant",
    "FixedDesign": "evaluate", "evaluate_case": "evaluate", "coupled_poles": "evaluate",
    "design_case": "schedule", "cross_check": "schedule",
    "run_sweep": "run", "SweepResult": "run", "Mode": "options",
    "summarize": "summary", "print_summary": "summary",
}

__all__ = list(_WHERE)


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module 'admittance.sweep' has no attribute {name!r}")
