"""``admittance design``: the assumption checks, the H2 gains (13), the feed-forward (14), Q (Theorem 1), Theorem 2.

The result is a table on the terminal (:func:`print_design`) or one JSON object (``--json``), and
with ``--save`` the same JSON object in a file; warnings on stderr for a poorly conditioned Riccati
solution and a feed-forward design certified only to a gap above the target.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Annotated, Any, Optional

import typer

from .._progress import step_display
from ..frontend import (
    console,
    envelope_design,
    format_frequency,
    format_matrix,
    format_vector,
    json_text,
    jsonable,
    load_config_or_example,
    run_design,
)
from ..output import write_atomic
from .options import ConfigArg, ExampleOpt

if TYPE_CHECKING:
    from ..synthesis import Design

__all__ = ["design", "print_design"]

_GAMMA_HELP = 'H-infinity bound of the robustification: a number, or "optimal" (overrides the config).'


def print_design(result: Design) -> None:
    """Print a design as the tables of ``admittance design``: the plant, the assumption checks, each step.

    Parameters
    ----------
    result
        The design (:func:`admittance.frontend.run_design`).
    """
    from rich.table import Table

    out = console()
    P = result.problem
    out.print(f"[bold]admittance design[/bold] — {P.description or 'design problem'}")
    out.print(
        f"plant: n = {P.plant.n} states, m = {P.plant.m} controls, p = {P.plant.p} measurements, "
        f"q1 = {P.plant.q1} disturbances, q2 = {P.plant.q2} interaction forces"
    )

    from ..robots.problem import robot_summary

    robot = robot_summary(P)
    if robot is not None:
        where = (f"Cartesian admittance at {robot['frame']} on {', '.join(robot['axes'])}" if robot["frame"]
                 else "joint-space admittance")
        out.print(f"robot: {robot['source']}, {len(robot['joints'])} joints, {where}; "
                  f"gravity torque g(q0) compensated: {format_vector(robot['gravity_torque'])} N·m")

    checks = Table(title="Assumption checks")
    checks.add_column("assumption")
    checks.add_column("holds")
    checks.add_column("evidence")
    for c in result.checks:
        checks.add_row(c.name, "[green]yes[/green]" if c.ok else "[red]no[/red]", c.detail)
    out.print(checks)

    N, FF, R, pas = result.nominal, result.feedforward, result.robust, result.admittance_passivity
    gains = Table(title="Design")
    gains.add_column("step")
    gains.add_column("quantity")
    gains.add_column("value")
    gains.add_row("nominal H2 (13)", "F  (state feedback)", format_matrix(N.F))
    gains.add_row("", "L  (observer)", format_matrix(N.L))
    gains.add_row("", "||T_z1w1||_2", f"{N.h2_z1w1:.6g}")
    gains.add_row("feed-forward (14)", "F_d", format_matrix(FF.Fd))
    gains.add_row("", "F_w2", format_matrix(FF.Fw2))
    gains.add_row("", "||T_z1w2||_inf (exact)", f"{FF.hinf_z1w2:.10g} at {format_frequency(FF.peak_frequency)}")
    gains.add_row("", "certified lower bound", f"{FF.lower_bound:.10g} (gap {FF.gap:.1e}; {FF.lower_bound_source})")
    gains.add_row("", "solver", FF.solver + (f" — {FF.note}" if FF.note else ""))
    gains.add_row("robust (Theorem 1)" if not R.note else "robust (Q aligned: not Theorem 1's)", "gamma  (gamma_opt)",
                  f"{R.gamma:.6g}  ({R.gamma_opt:.6g})" + ("" if not R.note else
                                                          f"; {'met' if R.hinf_z1w1 < R.gamma else 'NOT met'}"))
    gains.add_row("", "||T_z1w1||_inf with Q", f"{R.hinf_z1w1:.6g} at {format_frequency(R.peak_frequency)}")
    gains.add_row("", "||T_z1w1||_inf without Q",
                  f"{R.hinf_z1w1_without_q:.6g} at {format_frequency(R.peak_frequency_without_q)}")
    gains.add_row("", "Q states", str(R.Q.A.shape[0]))
    verdict = f"[green]{pas.verdict}[/green]" if pas.passive else "[red]NOT passive[/red]"
    gains.add_row("admittance T_z2w2", "exact passivity test",
                  f"{verdict}, margin {pas.margin:.3g} at {format_frequency(pas.frequency)}")
    gains.add_row("", "indices (input, output, relative)",
                  f"{pas.input_index:.4g}, {pas.output_index:.4g}, {pas.relative_index:.4g}")
    unchanged, central = result.theorem2_summary()
    tol = result.theorem2.rtol
    gains.add_row("Theorem 2", "(i) nominal maps unchanged by Q", f"{unchanged:.1e} (relative, tol {tol:.0e})")
    gains.add_row("", "(ii) T_z1w1 equals central loop" if not R.note else "(ii) T_z1w1 equals aligned feedback loop",
                  f"{central:.1e} (relative, tol {tol:.0e})")
    res = [N.control.residual, N.filter.residual, *result.robust.residuals.values()]
    gains.add_row("checks", "largest Riccati residual", f"{max(res):.1e}")
    gains.add_row("", "design time", f"{result.timings['total']:.3f} s")
    out.print(gains)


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
    from ..output import check_output_file

    save_path = None if save is None else check_output_file(save, "--save")
    cfg = load_config_or_example(config, example)
    with step_display("design", enabled=not json_out) as step:
        nominal = run_design(cfg, gamma, gamma_margin, method, progress=step, for_envelope=False)
        envelope = envelope_design(cfg, nominal, step)
    result = nominal
    if envelope is not None:  # the design that carries the declared envelope is the one reported and saved
        result = envelope.design
    report = result.to_dict()
    if envelope is not None:
        report["envelope"] = envelope.to_dict()
    from ..robots.problem import robot_summary

    robot = robot_summary(result.problem)
    if robot is not None:
        report["robot"] = robot
    report = jsonable(report)
    _warn_residuals(report["checks"]["riccati_residuals"])
    _warn_gap(nominal.feedforward)  # the envelope's program has its own optimum: the nominal (14) is the one
    text = json_text(report)
    if save_path is not None:
        write_atomic(save_path, text + "\n")
    if json_out:
        sys.stdout.write(text + "\n")
    else:
        print_design(result)
        if envelope is not None:
            console().print(envelope.describe(), markup=False)



def _warn_gap(ff: Any) -> None:
    """A feed-forward design certified only to a gap above the target gets a warning on stderr."""
    from ..feedforward import GAP_TARGET

    if ff.gap > GAP_TARGET:
        sys.stderr.write(f"warning: the feed-forward gains (14) are certified optimal only to a relative gap of "
                         f"{ff.gap:.1e} (> {GAP_TARGET:g}); try --method cutting-plane\n")


def _warn_residuals(residuals: dict[str, float]) -> None:
    """Warn on stderr (not a failure) about Riccati solutions that are accurate to less than 1e-8."""
    from ..riccati import RESIDUAL_WARN

    for name, value in residuals.items():
        if value > RESIDUAL_WARN:
            sys.stderr.write(
                f"warning: Riccati equation {name} has relative residual {value:.1e} (> {RESIDUAL_WARN:.0e}); "
                "the design was verified on the closed loop, but the problem is poorly conditioned\n"
            )
