"""The second phase of a design sweep: the gain schedule, each design checked at its grid neighbours, the regions.

After the design of every case (the first phase, ``results.csv``), :func:`design_phase` writes
``schedule.json`` (each case's gains), runs the cross-checks (:attr:`~admittance.sweep.options.Mode.CROSS`
tasks: a case's design evaluated on each grid neighbour's plant, appended to ``crosscheck.csv`` as
they finish, skipped on a resume where already written), and writes ``regions.csv``
(:func:`admittance.sweep.schedule.regions`: where each design holds).
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..output import write_atomic
from .backend import Backend
from .cases import CaseSet
from .execute import batches, execute
from .options import DEFAULT_BATCH, Mode
from .schedule import regions
from .table import TableWriter, cross_columns, read_rows, table_text
from .tasks import SweepSpec

__all__ = ["design_phase"]


def design_phase(spec: SweepSpec, cases: CaseSet, rows: list[dict[str, Any]], out: Path, backend: Backend,
                 progress: bool | None) -> tuple[dict[str, Any], list[Path], list[float]]:
    """Cross-check each design at its grid neighbours; write crosscheck.csv, regions.csv, schedule.json.

    Parameters
    ----------
    spec
        The design phase's task spec (its mode is replaced by :attr:`~admittance.sweep.options.Mode.CROSS`).
    cases
        The cases.
    rows
        The rows of ``results.csv``, one per case.
    out
        The output directory.
    backend
        Where the cross-checks run.
    progress
        Progress bar on a terminal (``False``: never).

    Returns
    -------
    (extra, files, seconds)
        ``{"regions": ...}`` for the summary (``None``: no grid neighbours), the files written, and
        the cross-check tasks' compute times.
    """
    by_row = {r["case_id"]: r for r in rows}
    params = {c.case_id: dict(c.params) for c in cases.cases}
    schedule = {cid: {"params": params[cid], "gains": json.loads(r["gains"])}
                for cid, r in by_row.items() if r.get("gains") and not r.get("error")}
    files = []
    write_atomic(out / "schedule.json", json.dumps({"cases": schedule}, indent=1) + "\n")
    files.append(out / "schedule.json")
    neighbours = cases.neighbours()
    if not neighbours:
        return {"regions": None}, files, []
    cross_path = out / "crosscheck.csv"
    header = cross_columns()
    done = {(r["design_case"], r["at_case"]) for r in read_rows(cross_path, header)}
    todo = []
    for cid, nbrs in neighbours.items():
        if cid not in schedule:
            continue
        for nid, _, _ in nbrs:
            if (cid, nid) not in done:
                todo.append((f"{cid}@{nid}", {"own": params[cid], "at": params[nid], "gains": schedule[cid]["gains"]}))
    writer = TableWriter(cross_path, header)

    def on_rows(rs: list[dict[str, Any]]) -> None:
        for r in rs:
            r["design_case"], r["at_case"] = r["case_id"].split("@")
        writer.write(rs)

    try:
        times = execute(backend, replace(spec, mode=Mode.CROSS), batches(todo, DEFAULT_BATCH[Mode.CROSS]), on_rows,
                        progress=progress, label="cross-checks")
    finally:
        writer.close()
    checks = {(r["design_case"], r["at_case"]): r for r in read_rows(cross_path, header)}
    reg = regions(cases, by_row, checks)
    reg_header = list(reg[0]) if reg else ["case_id"]
    write_atomic(out / "regions.csv", table_text(reg_header, reg))
    files += [cross_path, out / "regions.csv"]
    return {"regions": reg}, files, times
