"""Command-line interface: ``admittance design``, ``simulate``, ``plot``, ``export`` and ``report``.

Exit codes: 0 success; 2 bad input, failed assumption or infeasible design
(one ``error:`` line on stderr, never a traceback); 1 internal error (a bug:
please report it with the traceback printed).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from ._progress import step_display
from .exceptions import AdmittanceError

__all__ = ["app", "main"]

app = typer.Typer(
    name="admittance",
    help="Design, verify and simulate robust admittance controllers with a passivity guarantee.",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # plain help: "[s]", "[Hz]" are units, not markup
)


def _print_version(value: bool) -> None:
    if value:
        from . import __version__

        sys.stdout.write(f"admittance {__version__}\n")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", help="Print the version and exit.", is_eager=True,
                                          callback=_print_version)] = False,
) -> None:
    """Robust admittance control with complementary passivity (Xu, Chen, Tan, Zou)."""


def _jsonable(obj: Any) -> Any:
    """Replace non-finite floats by the strings "inf", "-inf", "nan" (JSON has no such numbers)."""
    if isinstance(obj, float):
        if math.isfinite(obj):
            return obj
        return "nan" if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj


from .output import write_atomic  # noqa: E402  (re-exported: the CLI's atomic writer)

#: Largest matrix the human table prints entry by entry (rows, columns); larger ones are summarised.
SMALL_MATRIX = (4, 6)


def _fmt_matrix(M: Any, digits: int = 4) -> str:
    import numpy as np

    M = np.atleast_2d(np.asarray(M, dtype=float))
    if M.shape[0] > SMALL_MATRIX[0] or M.shape[1] > SMALL_MATRIX[1]:
        i, j = np.unravel_index(np.argmax(np.abs(M)), M.shape)
        return (f"{M.shape[0]} x {M.shape[1]} matrix: norm {np.linalg.norm(M, 2):.4g}, "
                f"largest entry {M[i, j]:.4g} at [{i}, {j}] (whole in --json)")
    rows = ["[" + "  ".join(f"{v:.{digits}f}" for v in row) + "]" for row in M]
    return "\n".join(rows)


def _fmt_vector(v: Any) -> str:
    return "[" + "  ".join(f"{x:.4g}" for x in v) + "]"


def _fmt_freq(w: float) -> str:
    return "∞" if math.isinf(w) else f"{w:.4g} rad/s"


def _console() -> Any:
    import shutil

    from rich.console import Console

    # Not a terminal (a pipe, a file): use a width that keeps the tables unwrapped.
    return Console(width=shutil.get_terminal_size((120, 24)).columns)


def _print_human(result: Any) -> None:
    from rich.table import Table

    console = _console()
    P = result.problem
    console.print(f"[bold]admittance design[/bold] — {P.description or 'design problem'}")
    console.print(
        f"plant: n = {P.plant.n} states, m = {P.plant.m} controls, p = {P.plant.p} measurements, "
        f"q1 = {P.plant.q1} disturbances, q2 = {P.plant.q2} interaction forces"
    )

    from .robots.problem import robot_summary

    robot = robot_summary(P)
    if robot is not None:
        where = (f"Cartesian admittance at {robot['frame']} on {', '.join(robot['axes'])}" if robot["frame"]
                 else "joint-space admittance")
        console.print(f"robot: {robot['source']}, {len(robot['joints'])} joints, {where}; "
                      f"gravity torque g(q0) compensated: {_fmt_vector(robot['gravity_torque'])} N·m")

    checks = Table(title="Assumption checks")
    checks.add_column("assumption")
    checks.add_column("holds")
    checks.add_column("evidence")
    for c in result.checks:
        checks.add_row(c.name, "[green]yes[/green]" if c.ok else "[red]no[/red]", c.detail)
    console.print(checks)

    N, FF, R, pas = result.nominal, result.feedforward, result.robust, result.admittance_passivity
    gains = Table(title="Design")
    gains.add_column("step")
    gains.add_column("quantity")
    gains.add_column("value")
    gains.add_row("nominal H2 (13)", "F  (state feedback)", _fmt_matrix(N.F))
    gains.add_row("", "L  (observer)", _fmt_matrix(N.L))
    gains.add_row("", "||T_z1w1||_2", f"{N.h2_z1w1:.6g}")
    gains.add_row("feed-forward (14)", "F_d", _fmt_matrix(FF.Fd))
    gains.add_row("", "F_w2", _fmt_matrix(FF.Fw2))
    gains.add_row("", "||T_z1w2||_inf (exact)", f"{FF.hinf_z1w2:.10g} at {_fmt_freq(FF.peak_frequency)}")
    gains.add_row("", "certified lower bound", f"{FF.lower_bound:.10g} (gap {FF.gap:.1e}; {FF.lower_bound_source})")
    gains.add_row("", "solver", FF.solver + (f" — {FF.note}" if FF.note else ""))
    gains.add_row("robust (Theorem 1)", "gamma  (gamma_opt)", f"{R.gamma:.6g}  ({R.gamma_opt:.6g})")
    gains.add_row("", "||T_z1w1||_inf with Q", f"{R.hinf_z1w1:.6g} at {_fmt_freq(R.peak_frequency)}")
    gains.add_row("", "||T_z1w1||_inf without Q", f"{R.hinf_z1w1_without_q:.6g} at {_fmt_freq(R.peak_frequency_without_q)}")
    gains.add_row("", "Q states", str(R.Q.A.shape[0]))
    verdict = f"[green]{pas.verdict}[/green]" if pas.passive else "[red]NOT passive[/red]"
    gains.add_row("admittance T_z2w2", "exact passivity test", f"{verdict}, margin {pas.margin:.3g} at {_fmt_freq(pas.frequency)}")
    gains.add_row("", "indices (input, output, relative)",
                  f"{pas.input_index:.4g}, {pas.output_index:.4g}, {pas.relative_index:.4g}")
    unchanged, central = result.theorem2_summary()
    tol = result.theorem2.rtol
    gains.add_row("Theorem 2", "(i) nominal maps unchanged by Q", f"{unchanged:.1e} (relative, tol {tol:.0e})")
    gains.add_row("", "(ii) T_z1w1 equals central loop", f"{central:.1e} (relative, tol {tol:.0e})")
    res = [N.control.residual, N.filter.residual, *result.robust.residuals.values()]
    gains.add_row("checks", "largest Riccati residual", f"{max(res):.1e}")
    gains.add_row("", "design time", f"{result.timings['total']:.3f} s")
    console.print(gains)


_GAMMA_HELP = 'H-infinity bound of the robustification: a number, or "optimal" (overrides the config).'


def _gamma(value: Optional[str]) -> float | str | None:
    from .limits import check_gamma

    if value is None or value == "optimal":
        return value
    return check_gamma(value, "--gamma")


def _run_design(cfg: Any, gamma: Optional[str] = None, gamma_margin: Optional[float] = None,
                method: Optional[str] = None, progress: Any = None) -> Any:
    from .exceptions import InvalidInputError
    from .limits import check_gamma_margin
    from .synthesis import design as run_design

    g = _gamma(gamma)
    g = cfg.problem.gamma if g is None else g
    if gamma_margin is not None:
        check_gamma_margin(gamma_margin, "--gamma-margin")
        if g != "optimal":
            raise InvalidInputError(
                f"--gamma-margin applies only when gamma is \"optimal\" (here gamma = {g:g}); "
                "drop it, or pass --gamma optimal"
            )
    margin = cfg.gamma_margin if gamma_margin is None else gamma_margin
    from .resources import check_fits

    est = check_fits(cfg.problem.plant.n, cfg.problem.description or "the design")
    if est.seconds > 60:
        sys.stderr.write(f"note: {cfg.problem.plant.n} plant states: the design needs {est.describe()} "
                         "(estimated for a 2-core machine)\n")
    from .config import feedforward_method

    ff_method = cfg.feedforward_method if method is None else feedforward_method(method, "--method")
    return run_design(cfg.problem, gamma=g, gamma_margin=margin, feedforward_method=ff_method,
                      progress=progress)


ConfigArg = Annotated[
    Optional[Path],
    typer.Argument(help="Problem file (TOML). Omit for the paper's Section IV example.", show_default=False),
]
ExampleOpt = Annotated[
    Optional[str],
    typer.Option("--example", help='A shipped example instead of a file: "paper" or "chain:N" (N joints).',
                 show_default=False),
]


def _load(config: Optional[Path], example: Optional[str]) -> Any:
    """The configuration from a file, a named example, or the paper's default."""
    from dataclasses import replace

    from .config import load_config
    from .examples import by_name
    from .exceptions import InvalidInputError

    if example is None:
        return load_config(config)
    if config is not None:
        raise InvalidInputError("give a CONFIG file or --example, not both")
    return replace(load_config(None), problem=by_name(example), source=f"example {example}")


@app.command()
def design(
    config: ConfigArg = None,
    example: ExampleOpt = None,
    gamma: Annotated[Optional[str], typer.Option("--gamma", help=_GAMMA_HELP, show_default=False)] = None,
    gamma_margin: Annotated[
        Optional[float],
        typer.Option("--gamma-margin", help="With gamma = optimal: design at (1 + margin)·gamma_opt.", show_default=False),
    ] = None,
    method: Annotated[
        Optional[str],
        typer.Option("--method", help="Feed-forward (14) method: auto, kyp or cutting-plane (default: the config's, "
                     "else auto).", show_default=False),
    ] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
    save: Annotated[
        Optional[str], typer.Option("--save", help="Also write the JSON object to this file (atomically).",
                                    show_default=False)
    ] = None,
) -> None:
    """Design the controller: assumption checks, H2 gains (13), feed-forward (14), Q (Theorem 1), Theorem 2."""
    from .output import check_output_file

    save_path = None if save is None else check_output_file(save, "--save")
    cfg = _load(config, example)
    with step_display("design", enabled=not json_out) as step:
        result = _run_design(cfg, gamma, gamma_margin, method, progress=step)
    report = result.to_dict()
    from .robots.problem import robot_summary

    robot = robot_summary(result.problem)
    if robot is not None:
        report["robot"] = robot
    report = _jsonable(report)
    _warn_residuals(report["checks"]["riccati_residuals"])
    _warn_gap(result.feedforward)
    text = json.dumps(report, indent=2, allow_nan=False)
    if save_path is not None:
        write_atomic(save_path, text + "\n")
    if json_out:
        sys.stdout.write(text + "\n")
    else:
        _print_human(result)


def _warn_gap(ff: Any) -> None:
    """A feed-forward design certified only to a gap above the target gets a warning on stderr."""
    from .feedforward import GAP_TARGET

    if ff.gap > GAP_TARGET:
        sys.stderr.write(f"warning: the feed-forward gains (14) are certified optimal only to a relative gap of "
                         f"{ff.gap:.1e} (> {GAP_TARGET:g}); try --method cutting-plane\n")


def _warn_residuals(residuals: dict[str, float]) -> None:
    """Warn on stderr (not a failure) about Riccati solutions that are accurate to less than 1e-8."""
    from .riccati import RESIDUAL_WARN

    for name, value in residuals.items():
        if value > RESIDUAL_WARN:
            sys.stderr.write(
                f"warning: Riccati equation {name} has relative residual {value:.1e} (> {RESIDUAL_WARN:.0e}); "
                "the design was verified on the closed loop, but the problem is poorly conditioned\n"
            )


def _prepare_out(out: str) -> Path:
    """Create the output directory, or fail with a clear message before any work is done.

    A directory created here is registered so that :func:`main` removes it again (if still empty)
    when the command fails or is interrupted later: a failed run leaves nothing behind.
    """
    from .output import prepare_directory

    return prepare_directory(out, _CREATED)


from .sampled import MAX_RATE  # noqa: E402
from .simulation import DIVERGENCE_LIMIT  # noqa: E402


def _controllers(problem: Any, result: Any, rate: float) -> dict[str, Any]:
    """The four compared controllers, by their report names, as deployed at ``rate`` Hz (the exported one)."""
    from .export.simulated import simulation_controllers

    return simulation_controllers(result, rate, baselines=True).controllers


def _simulation(cfg: Any, result: Any, scenario: Any, step: Any = None) -> tuple[Any, dict[str, Any]]:
    from .sampled import lowest_passive_rate
    from .simulation import simulate

    step = step or (lambda name: None)
    problem = cfg.problem
    from .export.simulated import simulation_controllers

    step(f"deploying at {scenario.rate:g} Hz (the exported controller)")
    ran = simulation_controllers(result, scenario.rate, baselines=True)
    step(f"simulating the four controllers ({scenario.duration:g} s at {scenario.rate:g} Hz)")
    sim = simulate(problem, ran.controllers, scenario)
    from .exceptions import InfeasibleError

    step("sampled-data passivity and the lowest passive rate")
    at_rate = ran.sampled
    try:
        lowest: float | None = lowest_passive_rate(problem, result.sampled_controller, start=scenario.rate)
    except InfeasibleError:  # a diagnostic, not a failure of the run: report that none was found
        lowest = None
    sampled = {
        "rate": scenario.rate,
        "stable": at_rate.stable,
        "spectral_radius": at_rate.spectral_radius,
        "passive": at_rate.passive,
        # An unstable loop has no passivity margin (its frequency response means nothing): null, not -inf.
        "margin": at_rate.margin if at_rate.stable else None,
        "verdict": at_rate.verdict if at_rate.stable else "unstable",
        "tolerance": at_rate.tolerance if at_rate.stable else None,
        "frequency": at_rate.frequency if at_rate.stable else None,
        "lowest_passive_rate": lowest,
        "output": "sample-averaged velocity",
        "controller_discretization": "observer-consistent (admittance.controller.sampled_controller)",
        "controller": ran.info,
    }
    return sim, sampled


def _sampled_verdict(sampled: dict[str, Any]) -> str:
    """"passive (margin ...)", "NOT passive (margin ...)" or "unstable (spectral radius ...)": one wording."""
    if not sampled["stable"]:
        return f"unstable (spectral radius {sampled['spectral_radius']:.4g} >= 1)"
    verdict = sampled["verdict"] if sampled["passive"] else "NOT passive"
    return f"{verdict} (margin {sampled['margin']:.3g})"


def _write_csv(sim: Any, out: Path) -> list[Path]:
    import numpy as np

    paths = []
    k = sim.q_desired.shape[1]
    j = (lambda i: f"[{i}]") if k > 1 else (lambda i: "")
    for name in sim.q:
        if name in sim.diverged:  # its series end in nan: not a result to export
            continue
        cols = ["time [s]"]
        data = [sim.time[:, None]]
        for label, arr in (("theta", sim.q[name]), ("theta_d", sim.q_desired), ("theta_dot", sim.dq[name]),
                           ("theta_d_dot", sim.dq_desired)):
            unit = "rad" if "dot" not in label else "rad/s"
            cols += [f"{label}{j(i)} [{unit}]" for i in range(k)]
            data.append(arr)
        for label, arr in (("u", sim.u[name]), ("tau", sim.tau), ("d", sim.disturbance[name])):
            cols += [f"{label}{j(i)} [N m]" for i in range(arr.shape[1])]
            data.append(arr)
        path = out / f"simulation_{name}.csv"
        np.savetxt(path, np.hstack(data), delimiter=",", header=",".join(cols), comments="", fmt="%.9g")
        paths.append(path)
    return paths


def _write_outputs(out: Path, writer: Any) -> list[Path]:
    """Run ``writer(tmpdir)`` and move its files into ``out``: no partial set on failure."""
    from .output import staged_directory

    return staged_directory(out, writer)


def _figures(result: Any, sim: Any, directory: Path) -> list[Path]:
    import numpy as np

    from ._lti import SS
    from .plots import write_all

    Dm = result.problem.desired
    q2 = result.problem.plant.q2
    desired = SS(Dm.Ad, Dm.Bd, Dm.Cd, np.zeros((q2, q2)))
    from .export.deployed import port_channels

    names, unit = port_channels(result.problem)
    figs = write_all(sim, result.admittance, desired, result.admittance_passivity, directory, channels=names, unit=unit)
    return [p for paths in figs.values() for p in paths]


def _frequency_figures(result: Any, directory: Path) -> list[Path]:
    """Fig. 7 and the passivity plot: they need the closed loop only, no mechanical model."""
    import numpy as np

    from ._lti import SS
    from .plots import plot_bode, plot_passivity

    Dm = result.problem.desired
    q2 = result.problem.plant.q2
    desired = SS(Dm.Ad, Dm.Bd, Dm.Cd, np.zeros((q2, q2)))
    from .export.deployed import port_channels

    names, unit = port_channels(result.problem)
    return (plot_bode(result.admittance, desired, directory, channels=names, unit=unit)
            + plot_passivity(result.admittance, result.admittance_passivity, directory, unit=unit))


def _scenario_from(cfg: Any, duration: Optional[float], rate: Optional[float], noise: Optional[float]) -> Any:
    from dataclasses import replace

    return replace(cfg.scenario, **_scenario_changes(duration, rate, noise))


def _scenario_changes(duration: Optional[float], rate: Optional[float], noise: Optional[float]) -> dict[str, float]:
    """The validated command-line overrides of the scenario."""
    from .exceptions import InvalidInputError

    changes = {}
    for name, value in (("duration", duration), ("rate", rate)):
        if value is not None:
            if not (math.isfinite(value) and value > 0):
                raise InvalidInputError(f"--{name} must be a positive number; found {value!r}")
            changes[name] = value
    if noise is not None:
        if not (math.isfinite(noise) and noise >= 0):
            raise InvalidInputError(f"--noise must be a number >= 0; found {noise!r}")
        changes["noise"] = noise
    return changes


@app.command()
def simulate(
    config: ConfigArg = None,
    example: ExampleOpt = None,
    duration: Annotated[Optional[float], typer.Option("--duration", help="Simulated time [s] (default 20).", show_default=False)] = None,
    rate: Annotated[Optional[float], typer.Option("--rate", help="Controller sampling rate [Hz] (default 1000).", show_default=False)] = None,
    noise: Annotated[Optional[float], typer.Option("--noise", help="Angle-sensor noise standard deviation [rad].", show_default=False)] = None,
    out: Annotated[Optional[str], typer.Option("--out", help="Write CSV time series and figures to this directory.", show_default=False)] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
) -> None:
    """Simulate Section IV: the complementary controller against nominal and classical controllers.

    A state-space model gets the linear simulation (interaction force only, no joint disturbance).
    """
    cfg = _load(config, example)
    if "robot" in cfg.problem.metadata:  # a URDF robot: the nonlinear multibody simulation
        from .robots.cli import simulate_robot_command

        simulate_robot_command(cfg, duration, rate, noise, out, json_out)
        return
    scenario = _scenario_from(cfg, duration, rate, noise)
    out_dir = None if out is None else _prepare_out(out)
    linear = cfg.problem.metadata.get("mechanics") is None
    with step_display("simulate", enabled=not json_out) as step:
        result = _run_design(cfg, progress=step)
        if not linear:
            sim, sampled = _simulation(cfg, result, scenario, step)
    if linear:
        _simulate_linear(cfg, result, scenario, out_dir, json_out)
        return
    lowest = sampled["lowest_passive_rate"]
    lowest_text = (f"the lowest stable and passive rate is {lowest:.4g} Hz" if lowest is not None
                   else f"no rate up to {MAX_RATE:.4g} Hz makes it stable and passive")
    if not sampled["passive"]:
        sys.stderr.write(f"warning: at {scenario.rate:g} Hz the sampled closed-loop admittance is "
                         f"{_sampled_verdict(sampled)}; {lowest_text}\n")
    for name, t in sim.diverged.items():
        sys.stderr.write(f"warning: the loop with controller {name!r} diverged (a joint state beyond "
                         f"{DIVERGENCE_LIMIT:.0e} at t = {t:.4g} s): no metrics"
                         + (" and no CSV" if out_dir is not None else "") + " for it\n")
    written: list[Path] = []
    if out_dir is not None:
        written = _write_outputs(out_dir, lambda d: _write_csv(sim, d) + _figures(result, sim, d))
    report = {"controllers": sim.metrics, "diverged": sim.diverged, "scenario": scenario.to_dict(),
              "sampled_data": sampled, "files": [str(p) for p in written]}
    if json_out:
        sys.stdout.write(json.dumps(_jsonable(report), indent=2, allow_nan=False) + "\n")
        return
    from rich.table import Table

    console = _console()
    table = Table(title=f"Simulation: {scenario.duration:g} s at {scenario.rate:g} Hz, disturbance from t = {scenario.onset:g} s")
    table.add_column("controller")
    from rich.markup import escape

    for head in ("RMS θ−θ_d before [rad]", "after [rad]", "RMS θ'−θ_d' before [rad/s]", "after [rad/s]", "peak |u| [N·m]"):
        table.add_column(escape(head), justify="right")  # "[rad]" is not markup
    for name, m in sim.metrics.items():
        if name in sim.diverged:
            table.add_row(name, f"diverged at t = {sim.diverged[name]:.4g} s", *[""] * 4)
            continue
        table.add_row(name, *(f"{m[k]:.4g}" for k in ("rms_position_before", "rms_position_after",
                                                      "rms_velocity_before", "rms_velocity_after", "peak_u")))
    console.print(table)
    console.print(f"sampled-data admittance at {scenario.rate:g} Hz: {_sampled_verdict(sampled)}; {lowest_text}",
                  markup=False)
    from .export.simulated import ran_text

    console.print(ran_text(sampled["controller"]), markup=False)
    for p in written:
        console.print(f"wrote {p}")


def _simulate_linear(cfg: Any, result: Any, scenario: Any, out_dir: Optional[Path], json_out: bool) -> None:
    """``simulate`` for a state-space model: :func:`admittance.linear_simulation.simulate_linear`."""
    import numpy as np

    from .linear_simulation import LINEAR_METRIC_KEYS, simulate_linear
    from .output import csv_column

    sys.stderr.write("note: a state-space model identifies no joint torque: linear simulation with the "
                     "interaction force only (no disturbance), complementary and nominal controllers\n")
    from .export.simulated import simulation_controllers

    ran = simulation_controllers(result, scenario.rate)
    sim = simulate_linear(cfg.problem, ran.controllers, scenario)
    at = ran.sampled
    sampled = {"rate": scenario.rate, "stable": at.stable, "spectral_radius": at.spectral_radius,
               "passive": at.passive, "margin": at.margin if at.stable else None,
               "frequency": at.frequency if at.stable else None, "controller": ran.info}
    for name, t in sim.diverged.items():
        sys.stderr.write(f"warning: the loop with controller {name!r} diverged (a state beyond "
                         f"{DIVERGENCE_LIMIT:.0e} at t = {t:.4g} s): no metrics for it\n")

    def write(d: Path) -> list[Path]:
        paths = []
        for name in sim.z2:
            if name in sim.diverged:
                continue
            q2, m = sim.tau.shape[1], sim.u[name].shape[1]
            cols = ([csv_column("time", "s")] + [csv_column(s, "", i) for s in ("tau", "z2", "y_d") for i in range(q2)]
                    + [csv_column("u", "", i) for i in range(m)])  # a raw model: units unspecified
            path = d / f"simulation_{name}.csv"
            np.savetxt(path, np.hstack([sim.time[:, None], sim.tau, sim.z2[name], sim.y_desired, sim.u[name]]),
                       delimiter=",", header=",".join(cols), comments="", fmt="%.9g")
            paths.append(path)
        return paths + _frequency_figures(result, d)

    written = _write_outputs(out_dir, write) if out_dir is not None else []
    report = {"controllers": sim.metrics, "diverged": sim.diverged, "scenario": scenario.to_dict(),
              "model": "linear (state-space): interaction force only", "sampled_data": sampled,
              "files": [str(p) for p in written]}
    if json_out:
        sys.stdout.write(json.dumps(_jsonable(report), indent=2, allow_nan=False) + "\n")
        return
    from rich.table import Table

    console = _console()
    table = Table(title=f"Linear simulation: {scenario.duration:g} s at {scenario.rate:g} Hz, interaction force only")
    table.add_column("controller")
    for head in ("RMS z2 − y_d", "RMS z1", "peak |u|"):
        table.add_column(head, justify="right")
    for name, mm in sim.metrics.items():
        if name in sim.diverged:
            table.add_row(name, f"diverged at t = {sim.diverged[name]:.4g} s", "", "")
        else:
            table.add_row(name, *(f"{mm[k]:.4g}" for k in LINEAR_METRIC_KEYS))
    console.print(table)
    console.print(f"sampled-data admittance at {scenario.rate:g} Hz: {_sampled_verdict(sampled)}", markup=False)
    from .export.simulated import ran_text

    console.print(ran_text(sampled["controller"]), markup=False)
    for p in written:
        console.print(f"wrote {p}")


@app.command(short_help="Write the figures alone: time response (Fig. 6), Bode (Fig. 7), passivity.")
def plot(
    config: ConfigArg = None,
    example: ExampleOpt = None,
    out: Annotated[str, typer.Option("--out", help="Directory for the figures.")] = "out",
) -> None:
    """Write the figures alone: Fig. 6 (time response), Fig. 7 (Bode) and the passivity plot.

    A state-space model (no joints to simulate) gets the two frequency-domain figures.
    """
    cfg = _load(config, example)
    if "robot" in cfg.problem.metadata:  # a URDF robot: its motion on the nonlinear model, Bode, passivity
        from .robots.cli import plot_robot_command

        plot_robot_command(cfg, out)
        return
    out_dir = _prepare_out(out)
    with step_display("plot") as step:
        result = _run_design(cfg, progress=step)
    if cfg.problem.metadata.get("mechanics") is None:
        sys.stderr.write("note: a state-space model has no joint to simulate: Fig. 7 (Bode) and the passivity "
                         "plot only\n")
        files = _write_outputs(out_dir, lambda d: _frequency_figures(result, d))
    else:
        from .simulation import simulate as run_simulation

        sim = run_simulation(cfg.problem, _controllers(cfg.problem, result, cfg.scenario.rate), cfg.scenario)
        files = _write_outputs(out_dir, lambda d: _figures(result, sim, d))
    for p in files:
        sys.stdout.write(f"wrote {p}\n")


@app.command("export")
def export_cmd(
    config: ConfigArg = None,
    example: ExampleOpt = None,
    rate: Annotated[float, typer.Option("--rate", help="Sampling rate of the robot's loop [Hz].")] = ...,  # type: ignore[assignment]
    out: Annotated[str, typer.Option("--out", help="Directory for the generated files.")] = ...,  # type: ignore[assignment]
    fmt: Annotated[str, typer.Option("--format", help='"c" (admittance_controller.h/.c) or "json".')] = "c",
    precision: Annotated[str, typer.Option("--precision", help='"double" or "float" (C only).')] = "double",
    u_max: Annotated[
        Optional[float], typer.Option("--u-max", help="Saturate every control at +-U_MAX.", show_default=False)
    ] = None,
) -> None:
    """Export the controller sampled at --rate (passive there) as C99 code or JSON, with its certificates."""
    from .exceptions import InvalidInputError
    from .export import FORMATS, PRECISIONS, export

    if fmt not in FORMATS:
        raise InvalidInputError(f"--format must be one of {', '.join(FORMATS)}; found {fmt!r}")
    if precision not in PRECISIONS:
        raise InvalidInputError(f"--precision must be one of {', '.join(PRECISIONS)}; found {precision!r}")
    if not (math.isfinite(rate) and rate > 0):
        raise InvalidInputError(f"--rate must be a positive number of Hz; found {rate!r}")
    if u_max is not None and not (math.isfinite(u_max) and u_max > 0):
        raise InvalidInputError(f"--u-max must be a positive number; found {u_max!r}")
    cfg = _load(config, example)
    out_dir = _prepare_out(out)
    result = _run_design(cfg)
    from dataclasses import replace

    res = export(result, rate, out_dir, format=fmt, precision=precision, u_max=u_max,
                 scenario=replace(cfg.scenario, rate=rate), guard=cfg.guard)
    sp = res.controller.rate_design.sampled
    sys.stdout.write(
        f"sampled-data admittance at {rate:g} Hz: {sp.verdict} "
        f"(margin {sp.margin:.3g} at {sp.frequency:.4g} rad/s); {res.controller.rate_design.note}\n")
    for p in res.files:
        sys.stdout.write(f"wrote {p}\n")


@app.command()
def report(
    config: ConfigArg = None,
    example: ExampleOpt = None,
    out: Annotated[str, typer.Option("--out", help="The HTML file to write.")] = "out/report.html",
    rate: Annotated[
        Optional[float], typer.Option("--rate", help="Deployment rate [Hz] (default: the scenario's).", show_default=False)
    ] = None,
) -> None:
    """Write the design report: one self-contained HTML file (figures inline, no network, no JavaScript)."""
    from .exceptions import InvalidInputError
    from .report import build_report, write_report

    if rate is not None and not (math.isfinite(rate) and rate > 0):
        raise InvalidInputError(f"--rate must be a positive number of Hz; found {rate!r}")
    from .output import check_output_file

    cfg = _load(config, example)
    target = check_output_file(out, "--out")
    if target.suffix.lower() not in (".html", ".htm"):
        raise InvalidInputError(f"--out must name an .html file; found {out}")
    path = write_report(build_report(cfg, rate=rate), target)
    sys.stdout.write(f"wrote {path}\n")

from .sweep.command import sweep as _sweep  # noqa: E402 - the sweep subpackage's command

app.command(name="sweep")(_sweep)

_CREATED: list[Path] = []


def _remove_created() -> None:
    from .output import remove_created

    remove_created(_CREATED)


def _one_line(message: str) -> str:
    return " ".join(str(message).split())


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``admittance`` console script; returns the exit code.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default: ``sys.argv[1:]``).
    """
    from typer.exceptions import TyperException

    from .output import Interrupted, interrupts_as_exceptions

    _CREATED.clear()
    try:
        with interrupts_as_exceptions():
            code = app(args=argv, standalone_mode=False)
    except (KeyboardInterrupt, Interrupted) as exc:
        _remove_created()
        name = "SIGINT" if isinstance(exc, KeyboardInterrupt) else str(exc)
        kept = getattr(exc, "kept", None)  # a sweep keeps its finished rows for --resume
        sys.stderr.write(f"error: interrupted ({name}); {kept or 'partial output removed'}\n")
        return 130 if isinstance(exc, KeyboardInterrupt) else 128 + exc.signum
    except AdmittanceError as exc:
        _remove_created()
        sys.stderr.write(f"error: {_one_line(exc)}\n")
        return 2
    except typer.Exit as exc:
        return exc.exit_code
    except typer.Abort as exc:  # end of input at a prompt, or SIGINT in older typer versions
        _remove_created()
        kept = getattr(exc.__cause__ or exc.__context__, "kept", None)
        sys.stderr.write(f"error: interrupted (SIGINT); {kept or 'partial output removed'}\n")
        return 130
    except TyperException as exc:  # usage errors: unknown option, bad value, ...
        message = _one_line(exc.format_message())
        if message:  # empty for "no arguments": the help text was already printed
            sys.stderr.write(f"error: {message}\n")
        return 2 if getattr(exc, "exit_code", 2) != 0 else 0
    except Exception:
        import traceback

        _remove_created()
        sys.stderr.write("internal error (a bug in admittance; please report it with this traceback):\n")
        traceback.print_exc()
        return 1
    if code == 130:  # typer returns 130 for a KeyboardInterrupt (SIGINT) in non-standalone mode
        _remove_created()
        sys.stderr.write("error: interrupted (SIGINT); partial output removed\n")
    return code if isinstance(code, int) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
