"""Running a sweep: batched tasks on local worker processes or a Dask cluster, rows written as they finish.

:func:`run_sweep` validates everything first (every case's plant is built in the parent, so a bad
parameter is one error before any work), splits the cases into batches (tasks), and runs the
batches

* locally (default): ``workers`` processes (default: every core) forked by a fork server that
  starts importing while the parent still validates and designs, the same processes for every
  phase, the figures drawn on them too (:class:`~admittance.sweep.local.LocalPool`), each with one
  BLAS thread (:func:`admittance._threads.single_thread`: the matrices are small, and competing
  BLAS threads slow a loaded machine down many times);
* on an existing Dask cluster (``scheduler="tcp://host:port"`` or a ``distributed.Client``),
  with the same task function and the same batches, so that the rows are the same bit for bit
  (the ``wall_time`` column aside).

Every task function catches the errors of its own cases: a failing case gives a row with its
error message and ``NaN`` figures, and the sweep goes on. The parent appends each finished
batch's rows to ``results.csv`` (flushed and synced), so that ``resume=True`` after an
interruption skips the cases already written and runs the others once: a half-written last line
(a process killed while writing) is dropped and its cases run again. ``sweep.json`` records what
the sweep is (mode, the cases' and the design's fingerprints, the columns); a resume of a
different sweep is refused.

Files in ``out``: ``sweep.json``, ``results.csv`` (one row per case), and in design mode
``crosscheck.csv`` (one row per design and neighbour), ``regions.csv`` and ``schedule.json`` (the
gain schedule); then ``summary.json`` and the figures (:mod:`admittance.sweep.summary`).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import pickle
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from ..exceptions import InvalidInputError, OutputError
from ..output import Interrupted
from ..problem import AdmittanceProblem
from .cases import CaseError, CaseSet
from .evaluate import EVALUATE_COLUMNS, SIMULATION_COLUMNS, FixedDesign
from .local import LocalPool, worker_limit
from .plant import PlantFamily
from .schedule import CROSS_COLUMNS, DESIGN_COLUMNS

__all__ = ["SweepSpec", "SweepResult", "run_sweep", "run_batch", "columns", "read_rows", "parse_value",
           "DEFAULT_BATCH"]

#: Cases per task by mode: an evaluate case of the paper example takes ~50 ms, so 20 make a task of
#: about a second, against a Dask overhead of a few milliseconds per task; a design is its own task.
DEFAULT_BATCH = {"evaluate": 20, "design": 1, "cross": 10}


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
        ``"evaluate"`` or ``"design"``.
    fixed
        The fixed design (evaluate mode).
    default_rate
        Sampling rate [Hz] of a case that sets none.
    scenario
        Time-domain scenario (evaluate with ``simulate``), or ``None``.
    gamma, gamma_margin
        Design options (design mode).
    token
        Fingerprint of all of the above.
    """

    problem: AdmittanceProblem
    settings: Any
    mode: str
    fixed: FixedDesign | None
    default_rate: float
    scenario: Any
    gamma: float | str
    gamma_margin: float
    token: str = ""


@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` returns.

    Attributes
    ----------
    rows
        One dict per case, in case order, values parsed back from ``results.csv``.
    summary
        The summary (:func:`admittance.sweep.summary.summarize`).
    files
        Files written.
    ran
        Number of cases computed by this call (the others were already done: resume).
    seconds
        Wall time of the run.
    task_seconds
        Compute time of each task measured inside it (for the Dask overhead figure).
    """

    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    files: list[Path]
    ran: int
    seconds: float
    task_seconds: list[float] = field(default_factory=list)


def columns(case_set: CaseSet, mode: str, simulate: bool = False) -> list[str]:
    """The columns of ``results.csv``: ``case_id``, (``grid_index``), parameters, figures, ``wall_time``, ``error``.

    Parameters
    ----------
    case_set
        The cases.
    mode
        ``"evaluate"`` or ``"design"``.
    simulate
        Whether the time-domain metrics are included (evaluate mode).
    """
    head = ["case_id"] + (["grid_index"] if case_set.kind == "grid" else []) + list(case_set.parameters)
    if mode == "evaluate":
        figs = list(EVALUATE_COLUMNS) + (list(SIMULATION_COLUMNS) if simulate else [])
    else:
        figs = list(DESIGN_COLUMNS) + list(EVALUATE_COLUMNS) + ["gains"]
    return head + figs + ["wall_time", "error"]


# ---------------------------------------------------------------------------
# Values in the table: exact round trip (repr of floats), booleans as true/false
# ---------------------------------------------------------------------------

def _cell(v: Any) -> str:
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


def _records(path: Path, header: Sequence[str] | None = None) -> list[tuple[int, dict[str, Any]]]:
    """:func:`read_rows` with each row's line number in the file."""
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
    return [r for _, r in _records(path, header)]


def _check_resumed(path: Path, header: Sequence[str], cases: CaseSet) -> list[dict[str, Any]]:
    """The rows already in ``path`` of a resumed sweep, each checked against the sweep's cases.

    Every row must be a case of the sweep, once, with that case's parameters (a line of another
    sweep, a hand-edited or a duplicated line is refused with its line number: resuming would keep it).
    """
    by_id = {c.case_id: c for c in cases.cases}
    seen: dict[Any, int] = {}
    rows = []
    for line, r in _records(path, header):
        cid = r.get("case_id")
        case = by_id.get(cid) if isinstance(cid, str) else None
        if case is None:
            raise InvalidInputError(f"{path} line {line}: case_id {cid!r} is not a case of this sweep; the file was "
                                    "changed by something other than this sweep (remove that line or choose another --out)")
        if cid in seen:
            raise InvalidInputError(f"{path} line {line}: case {cid} is already on line {seen[cid]}; a case is written "
                                    "once (remove one of the lines or choose another --out)")
        for name, value in case.params.items():
            if not (isinstance(r.get(name), float) and r[name] == float(value)):
                raise InvalidInputError(f"{path} line {line}: case {cid} has {name} = {r.get(name)!r} where this sweep "
                                        f"has {float(value)!r} (remove that line or choose another --out)")
        seen[cid] = line
        rows.append(r)
    return rows


class _Writer:
    """Appends rows to a CSV file (header first if new), flushed and synced after each batch."""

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
        self._append([[_cell(r.get(h)) for h in self.header] for r in rows])

    def close(self) -> None:
        self.fh.close()


# ---------------------------------------------------------------------------
# Tasks (run in a worker; everything they need comes in their arguments)
# ---------------------------------------------------------------------------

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


def run_batch(spec: SweepSpec, batch: Sequence[tuple[str, Mapping[str, float]]]) -> tuple[list[dict[str, Any]], float]:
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
    from .._threads import single_thread

    t_task = time.perf_counter()
    rows = []
    with single_thread():
        st = _state(spec)
        family = st["family"]
        for case_id, params in batch:
            t0 = time.perf_counter()
            row: dict[str, Any] = {"case_id": case_id}
            try:
                if spec.mode == "cross":
                    from .schedule import cross_check

                    row.update(cross_check(params["gains"], family, params["own"], params["at"],
                                           rate=family.rate(params["at"], spec.default_rate)))
                else:
                    rate = family.rate(params, spec.default_rate)
                    if spec.mode == "evaluate":
                        from .evaluate import evaluate_case

                        sampled = st["sampled"].get(rate)
                        if sampled is None:
                            sampled = st["sampled"][rate] = spec.fixed.sampled(rate)
                            if len(st["sampled"]) > 256:
                                st["sampled"].pop(next(iter(st["sampled"])))
                        row.update(evaluate_case(spec.fixed, family, params, rate=rate, controller=st["controller"],
                                                 sampled=sampled, scenario=spec.scenario))
                    else:
                        from .schedule import design_case

                        row.update(design_case(family, params, gamma=spec.gamma, gamma_margin=spec.gamma_margin,
                                               rate=rate))
            except Exception as exc:  # one failing case never stops a sweep: its row says why
                row["error"] = _failed(exc)
            row["wall_time"] = time.perf_counter() - t0
            rows.append(row)
    return rows, time.perf_counter() - t_task


# ---------------------------------------------------------------------------
# Execution back-ends
# ---------------------------------------------------------------------------

def _execute(spec: SweepSpec, tasks: list[list[tuple[str, Any]]], on_rows: Callable[[list[dict[str, Any]]], None],
             *, pool: LocalPool | None, client: Any, progress: bool | None, label: str,
             then: Callable[[], Any] | None = None) -> list[float]:
    """Run ``tasks`` and hand each task's rows to ``on_rows`` as it finishes; return the task times."""
    from .._progress import count_display

    times: list[float] = []
    if not tasks:
        return times
    with count_display(label, sum(len(t) for t in tasks), enabled=progress) as advance:
        def done(result: tuple[list[dict[str, Any]], float], n: int) -> None:
            rows, secs = result
            times.append(secs)
            on_rows(rows)
            advance(n)

        if client is not None:
            _execute_dask(spec, tasks, done, client)
        else:
            assert pool is not None
            pool.run(run_batch, [(spec, t) for t in tasks], lambda i, result: done(result, len(tasks[i])), then=then)
    return times


#: Seconds a connection to a Dask scheduler may take, its first message included.
CONNECT_TIMEOUT = 10.0
#: Largest first message [bytes] a Dask scheduler sends (its handshake: a few hundred bytes); a longer announced
#: length is another protocol's bytes read as one (an SSH banner reads as 2.8 EiB).
_HANDSHAKE_MAX = 1 << 20


def _probe_scheduler(address: str, timeout: float) -> None:
    """Refuse, within ``timeout`` seconds, a ``tcp://`` address where no Dask scheduler answers.

    A Dask scheduler speaks first: on a new connection it sends its handshake, framed by an
    8-byte little-endian length (``distributed.comm.tcp``). A server that sends nothing (an HTTP
    server waits for a request) or a length no handshake has (an SSH banner) is not one: without
    this check the client waits without end for the first, and tries to allocate exabytes for the
    second.
    """
    import socket
    import struct

    text = address.strip()
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    if scheme != "tcp":
        return  # tls, ws, ucx, inproc: left to distributed
    host, _, port_text = rest.rpartition(":")
    host = host.strip("[]")
    try:
        port = int(port_text.split("/")[0])
    except ValueError:
        raise InvalidInputError(f"the scheduler address must be tcp://HOST:PORT; found {address!r}") from None
    if not host or not 0 < port < 65536:
        raise InvalidInputError(f"the scheduler address must be tcp://HOST:PORT; found {address!r}")
    deadline = time.monotonic() + timeout
    where = f"the Dask scheduler at {address}"
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except socket.timeout:
        raise InvalidInputError(f"cannot connect to {where}: no answer within {timeout:g} s") from None
    except OSError as exc:
        raise InvalidInputError(f"cannot connect to {where}: {exc.strerror or exc}") from None
    try:
        data = b""
        while len(data) < 8:
            left = deadline - time.monotonic()
            if left <= 0:
                raise InvalidInputError(
                    f"cannot connect to {where}: a server listens there but sent nothing within {timeout:g} s, as "
                    "a Dask scheduler does at once; is it another service (an HTTP server, the dashboard port "
                    "8787)? The scheduler's address is printed by dask scheduler (default port 8786)")
            sock.settimeout(left)
            try:
                chunk = sock.recv(8 - len(data))
            except socket.timeout:
                continue
            except OSError as exc:
                raise InvalidInputError(f"cannot connect to {where}: {exc.strerror or exc}") from None
            if not chunk:
                raise InvalidInputError(f"cannot connect to {where}: the server closed the connection without the "
                                        "handshake a Dask scheduler sends; is it another service?")
            data += chunk
        (length,) = struct.unpack("<Q", data)
        if not 0 < length <= _HANDSHAKE_MAX:
            shown = data.decode("ascii", "replace")
            raise InvalidInputError(
                f"cannot connect to {where}: the server speaks another protocol (it sent {shown!r}, not a Dask "
                "handshake); give the address of a Dask scheduler (default port 8786)")
    finally:
        sock.close()


def _connect(scheduler: Any) -> tuple[Any, bool]:
    """A ``distributed.Client`` for ``scheduler`` (an address or a client) and whether this call opened it."""
    try:
        from distributed import Client
    except ImportError:
        raise InvalidInputError("--scheduler needs Dask distributed: pip install 'admittance[distributed]'") from None
    if isinstance(scheduler, Client):
        return scheduler, False
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise InvalidInputError(f"the scheduler must be an address such as tcp://host:8786; found {scheduler!r}")
    _probe_scheduler(scheduler, CONNECT_TIMEOUT)
    try:
        return Client(scheduler, timeout=CONNECT_TIMEOUT), True
    except (OSError, TimeoutError, ValueError, MemoryError) as exc:
        raise InvalidInputError(f"cannot connect to the Dask scheduler at {scheduler}: {' '.join(str(exc).split())}") from None


def _execute_dask(spec: SweepSpec, tasks: list[list[tuple[str, Any]]], done: Callable, client: Any) -> None:
    from distributed import as_completed

    spec_f = client.scatter(spec, broadcast=True)
    futures = {client.submit(run_batch, spec_f, t, pure=False): len(t) for t in tasks}
    try:
        for f in as_completed(list(futures)):
            done(f.result(), futures[f])
    except BaseException:  # an interrupt: cancel what is still queued, keep the rows written
        client.cancel(list(futures))
        raise


# ---------------------------------------------------------------------------
# The sweep
# ---------------------------------------------------------------------------

def _fingerprint(obj: Any) -> str:
    return hashlib.sha256(pickle.dumps(obj, protocol=4)).hexdigest()


def _resolve_design(design: Any, problem: AdmittanceProblem, gamma: Any, gamma_margin: float) -> FixedDesign:
    if isinstance(design, FixedDesign):
        return design
    if design is None:
        from ..synthesis import design as run_design

        return FixedDesign.from_design(run_design(problem, gamma=gamma, gamma_margin=gamma_margin))
    if hasattr(design, "robust") and hasattr(design, "feedforward"):
        return FixedDesign.from_design(design)
    path = Path(design)
    try:
        report = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InvalidInputError(f"design file not found: {path}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidInputError(f"cannot read the design file {path}: {exc}") from None
    if not isinstance(report, dict):
        raise InvalidInputError(f"{path}: not a design report; write one with `admittance design --save FILE`")
    fixed = FixedDesign.from_dict(report, str(path))
    nominal = problem.plant
    if (fixed.problem.plant.n, fixed.problem.plant.m, fixed.problem.plant.q2) != (nominal.n, nominal.m, nominal.q2):
        raise InvalidInputError(f"{path}: the design is for a plant with {fixed.problem.plant.n} states, "
                                f"{fixed.problem.plant.m} inputs; the configuration's has {nominal.n}, {nominal.m}")
    return fixed


def _batches(items: list[tuple[str, Any]], size: int) -> list[list[tuple[str, Any]]]:
    return [items[i:i + size] for i in range(0, len(items), size)]


def run_sweep(
    config: Any,
    cases: CaseSet,
    *,
    mode: str = "evaluate",
    design: Any = None,
    out: str | Path = "out/sweep",
    workers: int | None = None,
    scheduler: Any = None,
    resume: bool = False,
    batch: int | None = None,
    simulate: bool = False,
    progress: bool | None = None,
    heatmap: Sequence[str] | None = None,
    figures: bool = True,
) -> SweepResult:
    """Run a sweep: every case of ``cases`` against a fixed design (evaluate) or designed for (design).

    Parameters
    ----------
    config
        A :class:`~admittance.config.DesignConfig`, an :class:`~admittance.problem.AdmittanceProblem`,
        a TOML path, or ``None`` for the paper's example.
    cases
        The cases.
    mode
        ``"evaluate"`` (one fixed design on every perturbed plant) or ``"design"`` (a design per case
        and the cross-check of each at its grid neighbours).
    design
        Evaluate mode: ``None`` (design for the nominal plant), a :class:`~admittance.synthesis.Design`,
        a :class:`~admittance.sweep.evaluate.FixedDesign` or the path of a saved design JSON.
    out
        Output directory.
    workers
        Local worker processes (default: every core); capped at the cores and the sweep's tasks
        (with a warning on stderr when the request was larger). Refused with ``scheduler``.
    scheduler
        Address of a Dask scheduler (``tcp://host:port``) or a ``distributed.Client``.
    resume
        Continue the sweep in ``out``, skipping the cases already written.
    batch
        Cases per task (default :data:`DEFAULT_BATCH`).
    simulate
        Add the time-domain metrics of :func:`~admittance.simulation.simulate` (evaluate mode;
        the configuration's scenario at the case's rate).
    progress
        Progress bar on stderr when it is a terminal (:func:`admittance._progress.count_display`);
        ``False``: never.
    heatmap
        Two parameters for the heat map (default: the first two grid axes with several values).
    figures
        Write the figures.

    Returns
    -------
    SweepResult

    Raises
    ------
    InvalidInputError
        Bad cases, options or output directory, or another sweep writing into ``out`` now (the
        directory is locked for the whole run), before any case runs.
    KeyboardInterrupt, Interrupted
        An interrupt (SIGINT, SIGTERM); the workers are ended, the rows written stay for ``resume``
        and the exception's ``kept`` attribute says so (``None`` if nothing of this sweep was written).
    """
    from ..config import DesignConfig, load_config

    t_start = time.perf_counter()
    if mode not in ("evaluate", "design"):
        raise InvalidInputError(f"mode must be 'evaluate' or 'design'; found {mode!r}")
    if isinstance(config, DesignConfig):
        cfg = config
    elif isinstance(config, AdmittanceProblem):
        from dataclasses import replace

        cfg = replace(load_config(None), problem=config, source=config.description or "problem")
    else:
        cfg = load_config(config)
    problem = cfg.problem
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InvalidInputError(f"workers must be a positive integer; found {workers!r}")
    if workers is not None and scheduler is not None:
        raise InvalidInputError("--workers sets the local worker processes; with --scheduler the cluster's workers "
                                "run the cases: drop --workers (the cluster's size is set where it is started)")
    size = DEFAULT_BATCH[mode] if batch is None else batch
    if isinstance(size, bool) or not isinstance(size, int) or size < 1:
        raise InvalidInputError(f"batch must be a positive integer; found {batch!r}")
    if simulate and mode != "evaluate":
        raise InvalidInputError("simulate applies to evaluate mode only")
    if mode == "design" and design is not None:
        raise InvalidInputError("a saved design applies to evaluate mode; design mode designs every case")
    from .summary import _axes_for

    _axes_for(cases, heatmap)  # a bad --heatmap is an error now, not after the run
    if simulate:
        if problem.metadata.get("urdf_build") is not None:
            raise InvalidInputError(
                "sweep --simulate runs the linear time-domain scenario of a joint or joints model; a URDF model "
                "(model = \"urdf\") is simulated on the nonlinear robot by `admittance simulate CONFIG`, one pose "
                "at a time: sweep without --simulate, or simulate the poses of interest")
        from ..simulation import mechanics

        mechanics(problem)
    out = Path(out)
    _check_out(out, resume)
    tasks = -(-len(cases) // size) if mode == "evaluate" else len(cases)
    workers, why = worker_limit(workers, max(tasks, 2 if figures else 1))
    if why:
        sys.stderr.write(f"warning: {why}\n")
    with _OutLock(out, create=not resume):
        _check_out(out, resume)  # again, under the lock: a sweep may have written there meanwhile
        # The workers start (imports, fork) while this process validates and designs.
        pool = LocalPool(workers).start() if scheduler is None else None
        if pool is not None:
            pool.prestart()
        try:
            result = _checked_sweep(cfg, cases, problem, mode=mode, design=design, out=out, pool=pool,
                                    scheduler=scheduler, resume=resume, size=size, simulate=simulate,
                                    progress=progress, heatmap=heatmap, figures=figures, t_start=t_start)
        except BaseException as exc:
            if pool is not None:
                pool.close(cancel=True)
            if isinstance(exc, (KeyboardInterrupt, Interrupted)):
                exc.kept = _kept(out, len(cases))  # type: ignore[attr-defined]
            raise
        if pool is not None:
            pool.close()
    return result


def _check_out(out: Path, resume: bool) -> None:
    """Refuse an ``out`` that holds a sweep (without ``resume``) or none (with it)."""
    if not resume and ((out / "results.csv").exists() or (out / "sweep.json").exists()):
        raise InvalidInputError(f"{out} already holds a sweep; pass --resume to continue it or choose another --out")
    if resume and not (out / "sweep.json").exists():
        raise InvalidInputError(f"nothing to resume in {out}: no sweep.json (start the sweep without --resume)")


def _kept(out: Path, total: int) -> str | None:
    """What an interrupted sweep leaves in ``out`` for ``--resume`` (``None``: nothing of this sweep)."""
    path = out / "results.csv"
    if not (out / "sweep.json").exists():
        return None
    try:
        with open(path, "rb") as fh:
            n = max(0, sum(1 for line in fh if line.endswith(b"\n")) - 1)
    except OSError:
        n = 0
    return (f"{n} of {total} case rows kept in {path}; run the same command with --resume to compute the "
            "others")


class _OutLock:
    """An exclusive lock on the output directory for the whole sweep (``flock`` on the directory itself).

    A second sweep into the same directory, started while one runs, is refused at once instead of
    writing every row a second time. The lock is the kernel's (no lock file is left behind; it is
    released when the process ends, however it ends). Without ``fcntl`` (Windows) there is no lock.

    Parameters
    ----------
    out
        The output directory.
    create
        Create it if missing (removed again on exit if this run created it and left it empty).
    """

    def __init__(self, out: Path, create: bool) -> None:
        self.out, self.create, self.fd, self.created = out, create, None, False

    def __enter__(self) -> "_OutLock":
        if self.create and not self.out.is_dir():
            try:
                self.out.mkdir(parents=True)
                self.created = True
            except FileExistsError:
                pass
            except OSError as exc:
                raise InvalidInputError(f"output directory {self.out} cannot be created: {exc.strerror or exc}") from None
        try:
            import fcntl
        except ImportError:
            return self
        try:
            self.fd = os.open(self.out, os.O_RDONLY)
        except NotADirectoryError:
            raise InvalidInputError(f"--out {self.out} is not a directory") from None
        except OSError as exc:
            raise InvalidInputError(f"output directory {self.out} cannot be opened: {exc.strerror or exc}") from None
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self.fd)
            self.fd = None
            self._remove_if_created()
            raise InvalidInputError(f"another sweep is writing into {self.out} now; wait for it to end (then --resume "
                                    "if it was interrupted) or choose another --out") from None
        return self

    def _remove_if_created(self) -> None:
        if self.created:
            try:
                self.out.rmdir()  # only if empty
            except OSError:
                pass

    def __exit__(self, *exc: Any) -> None:
        if self.fd is not None:
            os.close(self.fd)  # releases the lock
            self.fd = None
        if exc[0] is not None:
            self._remove_if_created()


def _checked_sweep(cfg: Any, cases: CaseSet, problem: AdmittanceProblem, *, mode: str, design: Any, out: Path,
                   pool: LocalPool | None, scheduler: Any, resume: bool, size: int, simulate: bool,
                   progress: bool | None, heatmap: Sequence[str] | None, figures: bool,
                   t_start: float) -> SweepResult:
    """:func:`run_sweep` from the validation of the cases on (the pool, if local, already started)."""
    # Validation before any work: every case's plant is built here, once per distinct plant (the
    # parameters that change it, PlantFamily.plant_key; rate and env_* do not).
    family = PlantFamily(problem, cases.settings)
    built = set()
    for c in cases.cases:
        key = family.plant_key(c.params)
        if key in built:
            continue
        try:
            family.problem(c.params)
        except CaseError as exc:
            raise CaseError(f"case {c.case_id} ({_fmt_params(c.params)}): {exc}") from None
        built.add(key)
    client, own_client = _connect(scheduler) if scheduler is not None else (None, False)
    try:
        return _run_sweep(cfg, cases, problem, mode=mode, design=design, out=out, pool=pool, client=client,
                          resume=resume, size=size, simulate=simulate, progress=progress, heatmap=heatmap,
                          figures=figures, t_start=t_start)
    finally:
        if own_client:
            client.close()


def _run_sweep(cfg: Any, cases: CaseSet, problem: AdmittanceProblem, *, mode: str, design: Any, out: Path,
               pool: LocalPool | None, client: Any, resume: bool, size: int, simulate: bool,
               progress: bool | None, heatmap: Sequence[str] | None, figures: bool, t_start: float) -> SweepResult:
    """:func:`run_sweep` after the checks that need no output directory."""
    from .summary import summarize, write_summary

    results_path, manifest_path = out / "results.csv", out / "sweep.json"
    if mode == "evaluate":
        from .._threads import single_thread

        with single_thread():  # the same gains on every run: a resumed sweep recognizes its design
            fixed = _resolve_design(design, problem, problem.gamma, cfg.gamma_margin)
    else:
        fixed = None
    scenario = cfg.scenario if simulate else None
    spec = SweepSpec(problem, cases.settings, mode, fixed, float(cfg.scenario.rate), scenario, problem.gamma,
                     float(cfg.gamma_margin))
    spec = SweepSpec(**{**spec.__dict__, "token": _fingerprint(spec)})
    header = columns(cases, mode, simulate)
    manifest = {"mode": mode, "cases": cases.fingerprint(), "spec": spec.token, "columns": header,
                "count": len(cases), "config": cfg.source, "cases_source": cases.source,
                "default_rate": spec.default_rate, "settings": cases.settings.to_dict()}
    if resume:
        try:
            old = json.loads(manifest_path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise InvalidInputError(f"cannot read {manifest_path}: {exc}") from None
        for key in ("mode", "cases", "spec", "columns"):
            if old.get(key) != manifest[key]:
                raise InvalidInputError(f"{out} holds another sweep (its {key} differs); resume it with the same "
                                        "config, cases and options, or choose another --out")
    else:
        from ..output import write_atomic

        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InvalidInputError(f"output directory {out} cannot be created: {exc.strerror or exc}") from None
        write_atomic(manifest_path, json.dumps(manifest, indent=2) + "\n")

    done_rows = _check_resumed(results_path, header, cases)
    done_ids = {r["case_id"] for r in done_rows}
    by_id = {c.case_id: c for c in cases.cases}
    todo = [(c.case_id, dict(c.params)) for c in cases.cases if c.case_id not in done_ids]
    writer = _Writer(results_path, header)

    def on_rows(rows: list[dict[str, Any]]) -> None:
        for r in rows:
            c = by_id[r["case_id"]]
            r.update(c.params)
            if c.grid_index is not None:
                r["grid_index"] = "-".join(str(i) for i in c.grid_index)
        writer.write(rows)

    try:
        from .summary import prepare_figures

        times = _execute(spec, _batches(todo, size), on_rows, pool=pool, client=client, progress=progress,
                         label="cases", then=prepare_figures if figures else None)
    finally:
        writer.close()
    files = [manifest_path, results_path]
    order = {c.case_id: i for i, c in enumerate(cases.cases)}
    rows = sorted(read_rows(results_path, header), key=lambda r: order.get(r["case_id"], len(order)))
    extra: dict[str, Any] = {}
    if mode == "design":
        extra, more, cross_times = _design_phase(spec, cases, rows, out, pool, client, progress)
        files += more
        times += cross_times
    setup = problem.metadata.get("robot")  # a URDF model: the pose parameters' nominal values are its pose
    pose = {} if setup is None else {f"q{i + 1}": float(v) for i, v in enumerate(setup.linearization.pose)}
    summary = summarize(rows, cases, mode, gamma=fixed.gamma if fixed is not None else None,
                        default_rate=spec.default_rate, nominal=pose, **extra)
    summary["seconds"] = time.perf_counter() - t_start
    summary["out"] = str(out)
    files.append(write_summary(summary, out))
    if figures:
        files += _figures(rows, cases, out, heatmap, pool)
    return SweepResult(rows, summary, files, len(todo), time.perf_counter() - t_start, times)


def _figures(rows: list[dict[str, Any]], cases: CaseSet, out: Path, heatmap: Sequence[str] | None,
             pool: LocalPool | None) -> list[Path]:
    """Draw the figures: side by side on the local workers, or here (a Dask sweep)."""
    from ..output import write_atomic
    from .summary import figure_tasks, render_figure

    tasks = figure_tasks(rows, cases, out, heatmap)
    if pool is None:
        return [p for fn, args in tasks for p in fn(*args)]
    drawn: dict[int, list[tuple[Path, bytes]]] = {}
    pool.run(render_figure, tasks, drawn.__setitem__)  # drawn there, written here: no worker leaves a temporary file
    written = []
    for i in sorted(drawn):
        for path, png in drawn[i]:
            write_atomic(path, png)
            written.append(path)
    return written


def _fmt_params(params: Mapping[str, float]) -> str:
    return ", ".join(f"{k} = {v:g}" for k, v in params.items())


def _design_phase(spec: SweepSpec, cases: CaseSet, rows: list[dict[str, Any]], out: Path, pool: LocalPool | None,
                  client: Any, progress: bool | None) -> tuple[dict[str, Any], list[Path], list[float]]:
    """Cross-check each design at its grid neighbours; write crosscheck.csv, regions.csv, schedule.json."""
    from ..output import write_atomic
    from .schedule import regions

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
    header = ["case_id", "design_case", "at_case"] + list(CROSS_COLUMNS) + ["wall_time", "error"]
    done = {(r["design_case"], r["at_case"]) for r in read_rows(cross_path, header)}
    todo = []
    for cid, nbrs in neighbours.items():
        if cid not in schedule:
            continue
        for nid, _, _ in nbrs:
            if (cid, nid) not in done:
                todo.append((f"{cid}@{nid}", {"own": params[cid], "at": params[nid], "gains": schedule[cid]["gains"]}))
    cross_spec = SweepSpec(**{**spec.__dict__, "mode": "cross"})
    writer = _Writer(cross_path, header)

    def on_rows(rs: list[dict[str, Any]]) -> None:
        for r in rs:
            r["design_case"], r["at_case"] = r["case_id"].split("@")
        writer.write(rs)

    try:
        times = _execute(cross_spec, _batches(todo, DEFAULT_BATCH["cross"]), on_rows, pool=pool,
                         client=client, progress=progress, label="cross-checks")
    finally:
        writer.close()
    checks = {(r["design_case"], r["at_case"]): r for r in read_rows(cross_path, header)}
    reg = regions(cases, by_row, checks)
    reg_header = list(reg[0]) if reg else ["case_id"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(reg_header)
    for r in reg:
        w.writerow([_cell(r.get(h)) for h in reg_header])
    write_atomic(out / "regions.csv", buf.getvalue())
    files += [cross_path, out / "regions.csv"]
    return {"regions": reg}, files, times
