"""Running a sweep: batched tasks on local worker processes or a Dask cluster, rows written as they finish.

:func:`run_sweep` validates everything first (every case's plant is built in the parent, so a bad
parameter is one error before any work), splits the cases into batches (tasks), and runs the
batches

* locally (default): ``workers`` processes (default: every core) forked by a fork server that
  starts importing while the parent still validates and designs, the same processes for every
  phase, the figures drawn on them too (:class:`~admittance.sweep.local.LocalPool`), each with one
  BLAS thread (:func:`admittance._threads.single_thread`: the matrices are small, and competing
  BLAS threads slow a loaded machine down many times);
* on an existing Dask cluster (``scheduler="tcp://host:port"`` or a ``distributed.Client``,
  :class:`~admittance.sweep.dask.DaskBackend`), with the same task function
  (:func:`~admittance.sweep.tasks.run_batch`) and the same batches, so that the rows are the same
  bit for bit (the ``wall_time`` column aside).

The two are backends behind one interface (:class:`~admittance.sweep.backend.Backend`), picked by
name from :data:`admittance.sweep.execute.BACKENDS`; the run's options are validated once into a
:class:`~admittance.sweep.options.SweepOptions`, which the steps below take.

Every task function catches the errors of its own cases: a failing case gives a row with its
error message and ``NaN`` figures, and the sweep goes on. The parent appends each finished
batch's rows to ``results.csv`` (flushed and synced), so that ``resume=True`` after an
interruption skips the cases already written and runs the others once: a half-written last line
(a process killed while writing) is dropped and its cases run again (:mod:`~admittance.sweep.table`).
``sweep.json`` records what the sweep is (mode, the cases' and the design's fingerprints, the
columns); a resume of a different sweep is refused (:mod:`~admittance.sweep.manifest`).

Files in ``out``: ``sweep.json``, ``results.csv`` (one row per case), and in design mode
``crosscheck.csv`` (one row per design and neighbour), ``regions.csv`` and ``schedule.json`` (the
gain schedule: :mod:`~admittance.sweep.design_phase`); then ``summary.json`` and the figures
(:mod:`admittance.sweep.summary`).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

from .._threads import single_thread
from ..exceptions import InvalidInputError
from ..output import Interrupted, write_atomic
from ..problem import AdmittanceProblem
from .backend import Backend
from .cases import CaseError, CaseSet
from .design_phase import design_phase
from .evaluate import FixedDesign
from .execute import backend_name, batches, execute, get_backend
from .local import worker_limit
from .manifest import RESULTS, OutLock, check_out, check_resumed, fingerprint, kept, manifest, open_manifest
from .options import DEFAULT_BATCH, Mode, SweepOptions
from .plant import PlantFamily
from .schedule import CellEnvelope, cell_ranges
from .table import TableWriter, columns, parse_value, read_rows
from .tasks import SweepSpec, run_batch

# read_rows, columns, parse_value (table), run_batch, SweepSpec (tasks) and DEFAULT_BATCH (options) are
# re-exported: they were defined here before the run was split into those modules.
__all__ = ["SweepResult", "run_sweep", "SweepOptions", "Mode", "SweepSpec", "run_batch", "columns", "read_rows",
           "parse_value", "DEFAULT_BATCH"]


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


def run_sweep(
    config: Any,
    cases: CaseSet,
    *,
    mode: Mode | str = "evaluate",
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
    envelope: bool = False,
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
        and the cross-check of each at its grid neighbours), or the :class:`~admittance.sweep.options.Mode`.
    design
        Evaluate mode: ``None`` (design for the nominal plant), a :class:`~admittance.synthesis.Design`,
        a :class:`~admittance.sweep.evaluate.FixedDesign` or the path of a saved design JSON.
    out
        Output directory.
    workers
        Local worker processes (default: every core); capped at the cores and the sweep's tasks
        (with a warning on stderr when the request was larger). Refused with ``scheduler``.
    scheduler
        Address of a Dask scheduler (``tcp://host:port``) or a ``distributed.Client``: the ``"dask"``
        backend (default ``None``: the ``"local"`` one, :data:`admittance.sweep.execute.BACKENDS`).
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
    envelope
        Design mode on a grid: design each case for its grid cell (the plants of its grid neighbours and of the
        corners of the box they span, :func:`~admittance.sweep.schedule.cell_plants`) with
        :func:`admittance.envelope.design_for_envelope`, at the configuration's ``[deployment]`` (default: the
        case's rate) with its ``[environment]`` (default: none) and ``[uncertainty] passivity_index``, so that
        each design is certified passive where the schedule switches to its neighbours.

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
    if isinstance(mode, str) and mode in (Mode.EVALUATE, Mode.DESIGN):
        mode = Mode(mode)
    else:  # the cross-checks are the design mode's second phase, not a mode of their own
        raise InvalidInputError(f"mode must be 'evaluate' or 'design'; found {mode!r}")
    if isinstance(config, DesignConfig):
        cfg = config
    elif isinstance(config, AdmittanceProblem):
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
    if simulate and mode is not Mode.EVALUATE:
        raise InvalidInputError("simulate applies to evaluate mode only")
    if mode is Mode.DESIGN and design is not None:
        raise InvalidInputError("a saved design applies to evaluate mode; design mode designs every case")
    if envelope and (mode is not Mode.DESIGN or cases.kind != "grid"):
        raise InvalidInputError("envelope designs each case of a grid for its grid cell: it needs --mode design and "
                                "--grid axes")
    declared = getattr(getattr(cfg, "envelope", None), "uncertainty", None)
    if envelope and declared is not None and any(
            getattr(declared, k) is not None for k in ("payload", "inertia_scale", "damping_scale", "stiffness_scale",
                                                       "pose")):
        raise InvalidInputError("in a design sweep with envelope each case's uncertainty is its grid cell: give the "
                                "[uncertainty] ranges as --grid axes (passivity_index and align_stiffness alone are kept)")
    if envelope:
        env_cfg = getattr(cfg, "envelope", None)
        params = set(cases.parameters)
        if "rate" in params and env_cfg is not None and env_cfg.deployment is not None:
            sys.stderr.write(f"note: each cell is designed at the [deployment] rate ({env_cfg.deployment.rate:g} Hz); "
                             "the rate axis sets only the figures' sampling rate\n")
        if any(p.startswith("env_") for p in params):
            sys.stderr.write("note: each cell is designed for the [environment] box (none if absent); the env_* axes "
                             "set only the figures' environment\n")
        if declared is not None and declared.lever is not None:
            sys.stderr.write("note: [uncertainty] lever is not used by a design sweep with envelope (the payload "
                             "geometry is the sweep's, --lever)\n")
    elif getattr(getattr(cfg, "envelope", None), "align_stiffness", False):
        sys.stderr.write("note: [uncertainty] align_stiffness acts on a design sweep with --envelope only: these "
                         "cases keep Theorem 1's Q\n")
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
    check_out(out, resume)
    tasks = -(-len(cases) // size) if mode is Mode.EVALUATE else len(cases)
    workers, why = worker_limit(workers, max(tasks, 2 if figures else 1))
    if why:
        sys.stderr.write(f"warning: {why}\n")
    options = SweepOptions(mode=mode, design=design, out=out, backend=backend_name(scheduler), workers=workers,
                           scheduler=scheduler, resume=resume, batch=size, simulate=simulate, progress=progress,
                           heatmap=None if heatmap is None else tuple(heatmap), figures=figures, envelope=bool(envelope))
    with OutLock(out, create=not resume):
        check_out(out, resume)  # again, under the lock: a sweep may have written there meanwhile
        backend = get_backend(options)
        try:
            backend.prepare()  # local: the workers start (imports, fork) while this process validates and designs
            result = _checked_sweep(cfg, cases, options, backend, t_start)
        except BaseException as exc:
            backend.close(cancel=True)
            if isinstance(exc, (KeyboardInterrupt, Interrupted)):
                exc.kept = kept(out, len(cases))  # type: ignore[union-attr]
            raise
        backend.close()
    return result


def _checked_sweep(cfg: Any, cases: CaseSet, options: SweepOptions, backend: Backend, t_start: float) -> SweepResult:
    """:func:`run_sweep` from the validation of the cases on (the backend prepared)."""
    # Validation before any work: every case's plant is built here, once per distinct plant (the
    # parameters that change it, PlantFamily.plant_key; rate and env_* do not).
    family = PlantFamily(cfg.problem, cases.settings)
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
    backend.open()  # Dask: connect, now that the cases are known to be good
    return _run_sweep(cfg, cases, options, backend, t_start)


def _run_sweep(cfg: Any, cases: CaseSet, options: SweepOptions, backend: Backend, t_start: float) -> SweepResult:
    """:func:`run_sweep` after the checks: the manifest, the rows, the design phase, the summary and the figures."""
    from .summary import prepare_figures, summarize, write_summary

    problem, mode, out = cfg.problem, options.mode, options.out
    results_path = out / RESULTS
    if mode is Mode.EVALUATE:
        with single_thread():  # the same gains on every run: a resumed sweep recognizes its design
            fixed = _resolve_design(options.design, problem, problem.gamma, cfg.gamma_margin)
    else:
        fixed = None
    scenario = cfg.scenario if options.simulate else None
    spec = SweepSpec(problem, cases.settings, mode, fixed, float(cfg.scenario.rate), scenario, problem.gamma,
                     float(cfg.gamma_margin), envelope=_cell_envelope(cfg) if options.envelope else None)
    spec = replace(spec, token=fingerprint(spec))
    header = columns(cases, mode, options.simulate, envelope=options.envelope)
    manifest_path = open_manifest(out, manifest(cfg, cases, mode, spec.token, header, spec.default_rate),
                                  options.resume)

    done_rows = check_resumed(results_path, header, cases)
    done_ids = {r["case_id"] for r in done_rows}
    by_id = {c.case_id: c for c in cases.cases}
    todo: list[tuple[str, dict[str, Any]]] = [(c.case_id, dict(c.params)) for c in cases.cases
                                              if c.case_id not in done_ids]
    if spec.envelope is not None:  # each case with its grid cell
        params = {c.case_id: c.params for c in cases.cases}
        near = cases.neighbours()
        todo = [(cid, {"params": p, "cell": cell_ranges(p, [(axis, params[nid][axis]) for nid, axis, _ in near[cid]])})
                for cid, p in todo]
    writer = TableWriter(results_path, header)

    def on_rows(rows: list[dict[str, Any]]) -> None:
        for r in rows:
            c = by_id[r["case_id"]]
            r.update(c.params)
            if c.grid_index is not None:
                r["grid_index"] = "-".join(str(i) for i in c.grid_index)
        writer.write(rows)

    try:
        times = execute(backend, spec, batches(todo, options.batch), on_rows, progress=options.progress,
                        label="cases", then=prepare_figures if options.figures else None)
    finally:
        writer.close()
    files = [manifest_path, results_path]
    order = {c.case_id: i for i, c in enumerate(cases.cases)}
    rows = sorted(read_rows(results_path, header), key=lambda r: order.get(r["case_id"], len(order)))
    extra: dict[str, Any] = {}
    if mode is Mode.DESIGN:
        extra, more, cross_times = design_phase(spec, cases, rows, out, backend, options.progress)
        files += more
        times += cross_times
    setup = problem.metadata.get("robot")  # a URDF model: the pose parameters' nominal values are its pose
    pose = {} if setup is None else {f"q{i + 1}": float(v) for i, v in enumerate(setup.linearization.pose)}
    summary = summarize(rows, cases, mode.value, gamma=fixed.gamma if fixed is not None else None,
                        default_rate=spec.default_rate, nominal=pose, **extra)
    summary["seconds"] = time.perf_counter() - t_start
    summary["out"] = str(out)
    files.append(write_summary(summary, out))
    if options.figures:
        files += _figures(rows, cases, out, options.heatmap, backend)
    return SweepResult(rows, summary, files, len(todo), time.perf_counter() - t_start, times)


def _cell_envelope(cfg: Any) -> CellEnvelope:
    """The configuration's environment, deployment and passivity index for the design of each grid cell."""
    env = getattr(cfg, "envelope", None)
    if env is None:
        return CellEnvelope()
    return CellEnvelope(env.environment, env.deployment, float(env.passivity_index), bool(env.align_stiffness))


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


def _figures(rows: list[dict[str, Any]], cases: CaseSet, out: Path, heatmap: Sequence[str] | None,
             backend: Backend) -> list[Path]:
    """Draw the figures: side by side on the backend's workers (local), or here (a Dask sweep)."""
    from .summary import figure_tasks, render_figure

    tasks = figure_tasks(rows, cases, out, heatmap)
    if not backend.draws_figures:
        return [p for fn, args in tasks for p in fn(*args)]
    drawn: dict[int, list[tuple[Path, bytes]]] = {}
    backend.map(render_figure, tasks, drawn.__setitem__)  # drawn there, written here: no worker leaves a temporary file
    written = []
    for i in sorted(drawn):
        for path, png in drawn[i]:
            write_atomic(path, png)
            written.append(path)
    return written


def _fmt_params(params: Mapping[str, float]) -> str:
    return ", ".join(f"{k} = {v:g}" for k, v in params.items())
