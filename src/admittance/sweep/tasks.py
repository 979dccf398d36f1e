"""The task a sweep's workers run (:func:`run_batch`): a batch of cases, each row with its figures or its error.

Everything a task needs comes in its arguments: the :class:`SweepSpec` (pickled once per task on
a local pool, scattered once to a Dask cluster) and its ``(case_id, params)`` pairs. What every
case of a spec shares (the plant family, the fixed controller, its sampled versions) is built once
per worker process and kept while the spec's ``token`` stays the same. The task is the same
function on every backend, so the rows do not depend on where they were computed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Mapping, Sequence, cast

from .._threads import single_thread
from ..problem import AdmittanceProblem
from .evaluate import FixedDesign, evaluate_case
from .options import Mode
from .plant import PlantFamily
from .schedule import CellEnvelope, cross_check, design_case

__all__ = ["SweepSpec", "run_batch"]


@dataclass(frozen=True)
class SweepSpec:
    """Everything a task needs besides its cases (pickled once per task, cached by ``token`` in a worker).

    Attributes
    ----------
    problem
        The nominal problem.
    settings
        Payload geometry (:class:`~admittance.sweep.cases.SweepSettings`).
    mode
        What the tasks compute (:class:`~admittance.sweep.options.Mode`).
    fixed
        The fixed design (evaluate mode).
    default_rate
        Sampling rate [Hz] of a case that sets none.
    scenario
        Time-domain scenario (evaluate with ``simulate``), or ``None``.
    gamma, gamma_margin
        Design options (design mode).
    envelope
        Design mode: design each case for its grid cell (:class:`~admittance.sweep.schedule.CellEnvelope`;
        the task's ``params`` are then ``{"params": ..., "cell": ...}``), or ``None``.
    token
        Fingerprint of all of the above (:func:`admittance.sweep.manifest.fingerprint`), the key of
        the worker's cache.
    """

    problem: AdmittanceProblem
    settings: Any
    mode: Mode
    fixed: FixedDesign | None
    default_rate: float
    scenario: Any
    gamma: float | str
    gamma_margin: float
    envelope: CellEnvelope | None = None
    token: str = ""


_CACHE: dict[str, Any] = {}


def _state(spec: SweepSpec) -> dict[str, Any]:
    """Per-worker cache of what every case of a spec shares (family, controller, sampled controllers)."""
    st = _CACHE.get(spec.token)
    if st is None:
        _CACHE.clear()
        st = {"family": PlantFamily(spec.problem, spec.settings), "sampled": {}}
        if spec.fixed is not None:
            st["controller"] = spec.fixed.controller()
        _CACHE[spec.token] = st
    return st


def _failed(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def run_batch(spec: SweepSpec, batch: Sequence[tuple[str, Mapping[str, Any]]]) -> tuple[list[dict[str, Any]], float]:
    """Run one task: the cases of ``batch`` in order, each row with its figures or its error.

    Parameters
    ----------
    spec
        The sweep.
    batch
        ``(case_id, params)`` pairs; in cross-check tasks ``params`` is
        ``{"own": ..., "at": ..., "gains": ...}``.

    Returns
    -------
    (rows, seconds)
        One row per case (``case_id``, figures, ``wall_time``, ``error``) and the task's compute time.
    """
    t_task = time.perf_counter()
    rows = []
    with single_thread():
        st = _state(spec)
        family = st["family"]
        for case_id, params in batch:
            t0 = time.perf_counter()
            row: dict[str, Any] = {"case_id": case_id}
            try:
                if spec.mode is Mode.CROSS:
                    row.update(cross_check(params["gains"], family, params["own"], params["at"],
                                           rate=family.rate(params["at"], spec.default_rate)))
                else:
                    own = params["params"] if spec.envelope is not None else params  # a cell task: its case
                    rate = family.rate(own, spec.default_rate)
                    if spec.mode is Mode.EVALUATE:
                        fixed = cast(FixedDesign, spec.fixed)  # an evaluate spec carries its design
                        sampled = st["sampled"].get(rate)
                        if sampled is None:
                            sampled = st["sampled"][rate] = fixed.sampled(rate)
                            if len(st["sampled"]) > 256:
                                st["sampled"].pop(next(iter(st["sampled"])))
                        row.update(evaluate_case(fixed, family, params, rate=rate, controller=st["controller"],
                                                 sampled=sampled, scenario=spec.scenario))
                    elif spec.envelope is not None:  # a design for the case's grid cell
                        row.update(design_case(family, own, gamma=spec.gamma, gamma_margin=spec.gamma_margin,
                                               rate=rate, cell=params["cell"], envelope=spec.envelope))
                    else:
                        row.update(design_case(family, params, gamma=spec.gamma, gamma_margin=spec.gamma_margin,
                                               rate=rate))
            except Exception as exc:  # one failing case never stops a sweep: its row says why
                row["error"] = _failed(exc)
            row["wall_time"] = time.perf_counter() - t0
            rows.append(row)
    return rows, time.perf_counter() - t_task
