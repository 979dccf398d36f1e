"""The tables of a sweep: the columns of ``results.csv``, its cells, and reading them back with validation.

Values round-trip exactly (floats as their ``repr``, booleans as ``true``/``false``, ``None`` as
an empty cell). Rows are appended a batch at a time, flushed and synced (:class:`TableWriter`),
so an interruption leaves at most one half-written last line, which :func:`read_rows` drops
(and truncates away: its cases run again on a resume). A line no sweep can have written (wrong
number of fields, not CSV, not UTF-8) is refused with its line number.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from ..exceptions import InvalidInputError, OutputError
from .cases import CaseSet
from .evaluate import EVALUATE_COLUMNS, SIMULATION_COLUMNS
from .options import Mode
from .schedule import CROSS_COLUMNS, DESIGN_COLUMNS, ENVELOPE_COLUMNS

__all__ = ["columns", "cross_columns", "cell", "parse_value", "records", "read_rows", "TableWriter", "table_text"]


def columns(case_set: CaseSet, mode: Mode | str, simulate: bool = False, envelope: bool = False) -> list[str]:
    """The columns of ``results.csv``: ``case_id``, (``grid_index``), parameters, figures, ``wall_time``, ``error``.

    Parameters
    ----------
    case_set
        The cases.
    mode
        :attr:`~admittance.sweep.options.Mode.EVALUATE` or :attr:`~admittance.sweep.options.Mode.DESIGN`
        (or their names).
    simulate
        Whether the time-domain metrics are included (evaluate mode).
    envelope
        Whether each case is designed for its grid cell (design mode): :data:`~admittance.sweep.schedule.ENVELOPE_COLUMNS`.
    """
    head = ["case_id"] + (["grid_index"] if case_set.kind == "grid" else []) + list(case_set.parameters)
    if Mode(mode) is Mode.EVALUATE:
        figs = list(EVALUATE_COLUMNS) + (list(SIMULATION_COLUMNS) if simulate else [])
    else:
        figs = (list(DESIGN_COLUMNS) + (list(ENVELOPE_COLUMNS) if envelope else []) + list(EVALUATE_COLUMNS)
                + ["gains"])
    return head + figs + ["wall_time", "error"]


def cross_columns() -> list[str]:
    """The columns of ``crosscheck.csv``: the check's id, the design's and the neighbour's case, figures, ``wall_time``, ``error``."""
    return ["case_id", "design_case", "at_case"] + list(CROSS_COLUMNS) + ["wall_time", "error"]


def cell(v: Any) -> str:
    """A value as a table cell: ``None`` -> ``""``, ``true``/``false``, a float's ``repr``, text on one line.

    Parameters
    ----------
    v
        The value.

    Examples
    --------
    >>> cell(None), cell(True), cell(0.1), cell(2), cell("a  b\\nc")
    ('', 'true', '0.1', '2.0', 'a b c')
    """
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, int):
        return repr(float(v))
    return " ".join(str(v).split())


def parse_value(text: str) -> Any:
    """A table cell back to its value: ``""`` -> ``None``, ``true``/``false``, a float, or the text.

    Parameters
    ----------
    text
        The cell.

    Examples
    --------
    >>> parse_value("true"), parse_value("0.1"), parse_value("inf"), parse_value("")
    (True, 0.1, inf, None)
    """
    if text == "":
        return None
    if text in ("true", "false"):
        return text == "true"
    try:
        return float(text)
    except ValueError:
        return text


def records(path: Path, header: Sequence[str] | None = None) -> list[tuple[int, dict[str, Any]]]:
    """:func:`read_rows` with each row's line number in the file.

    Parameters
    ----------
    path
        The CSV file (missing: no rows).
    header
        The expected header, or ``None``.
    """
    if not path.exists():
        return []
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InvalidInputError(f"cannot read {path}: {exc.strerror or exc}") from None
    end = raw.rfind(b"\n") + 1
    if end < len(raw):  # a line cut by an interruption: its cases will run again
        try:
            with open(path, "r+b") as fh:
                fh.truncate(end)
        except OSError as exc:
            raise OutputError(f"cannot repair {path} (a line cut by an interruption): {exc.strerror or exc}") from None
        raw = raw[:end]
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise InvalidInputError(f"{path} line {line}: not UTF-8 text; the file was changed by something other "
                                "than a sweep (remove that line or choose another --out)") from None
    reader = csv.reader(io.StringIO(text))
    try:
        head = next(reader)
    except StopIteration:
        return []
    except csv.Error as exc:
        raise InvalidInputError(f"{path} line 1: not a CSV header ({exc})") from None
    if header is not None and list(head) != list(header):
        raise InvalidInputError(f"{path} has other columns than this sweep writes; it belongs to another sweep "
                                "(choose another --out)")
    rows = []
    while True:
        try:
            rec = next(reader)
        except StopIteration:
            break
        except csv.Error as exc:
            raise InvalidInputError(f"{path} line {reader.line_num}: not a CSV row ({exc}); the file was changed by "
                                    "something other than a sweep (remove that line or choose another --out)") from None
        if len(rec) != len(head):  # never written by a sweep: every row it writes has every column
            shown = ",".join(rec)
            shown = shown if len(shown) <= 60 else shown[:57] + "..."
            raise InvalidInputError(
                f"{path} line {reader.line_num}: {len(rec)} fields where the header has {len(head)} ({shown!r}); "
                "the file was changed by something other than a sweep (remove that line, or choose another --out)")
        rows.append((reader.line_num, {h: parse_value(v) for h, v in zip(head, rec)}))
    return rows


def read_rows(path: Path, header: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """The complete rows of a results table (a half-written last line is dropped and truncated away).

    Parameters
    ----------
    path
        The CSV file.
    header
        The expected header; a different one is an error (another sweep's file).

    Raises
    ------
    InvalidInputError
        If the header differs from ``header``, or a line is not a row of the table (a line a sweep
        cannot have written: wrong number of fields, not CSV, not UTF-8), naming its line number.
    """
    return [r for _, r in records(path, header)]


class TableWriter:
    """Appends rows to a CSV file (header first if new), flushed and synced after each batch.

    Parameters
    ----------
    path
        The CSV file (created if missing).
    header
        Its columns.
    """

    def __init__(self, path: Path, header: Sequence[str]) -> None:
        self.path, self.header = path, list(header)
        new = not path.exists() or path.stat().st_size == 0
        try:
            self.fh = open(path, "a", encoding="utf-8", newline="")
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
        if new:
            self._append([self.header])

    def _append(self, records: list[list[str]]) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerows(records)
        try:
            self.fh.write(buf.getvalue())  # one write per batch
            self.fh.flush()
            os.fsync(self.fh.fileno())
        except OSError as exc:
            raise OutputError(f"cannot write {self.path}: {exc.strerror or exc}") from None

    def write(self, rows: Iterable[Mapping[str, Any]]) -> None:
        """Append ``rows`` (one write, flushed and synced), each cell by :func:`cell`."""
        self._append([[cell(r.get(h)) for h in self.header] for r in rows])

    def close(self) -> None:
        """Close the file."""
        self.fh.close()


def table_text(header: Sequence[str], rows: Iterable[Mapping[str, Any]]) -> str:
    """A whole table as CSV text (header and rows, cells by :func:`cell`), for a file written at once.

    Parameters
    ----------
    header
        The columns.
    rows
        The rows (missing keys are empty cells).
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(header))
    for r in rows:
        w.writerow([cell(r.get(h)) for h in header])
    return buf.getvalue()
