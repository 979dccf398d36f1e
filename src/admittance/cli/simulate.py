"""``admittance simulate``: Section IV's comparison of the complementary controller with three others.

A mechanical model (joints) runs the four controllers of :func:`controllers` through
:func:`admittance.simulation.simulate` and checks the sampled-data passivity at the rate
(:func:`simulation_and_sampled`); a state-space model gets the linear simulation of
:mod:`admittance.linear_simulation` (the interaction force only); a URDF robot is handed to
:func:`admittance.robots.cli.simulate_robot_command`. With ``--out``: one CSV per controller
(:func:`write_csv`) and the figures (:func:`figures`, :func:`frequency_figures`, shared with
``admittance plot``), written all at once.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Callable, Optional

import typer

from .._progress import step_display
from ..frontend import (
    SAMPLED_ASSUMES,
    console,
    json_text,
    load_config_or_example,
    prepare_out,
    run_design,
    sampled_verdict,
    scenario_changes,
    write_outputs,
)
from ..sampled import MAX_RATE
from ..simulation import DIVERGENCE_LIMIT
from .options import ConfigArg, ExampleOpt

if TYPE_CHECKING:
    from ..config import DesignConfig
    from ..problem import AdmittanceProblem
    from ..simulation import Scenario, SimulationResult
    from ..synthesis import Design

__all__ = ["simulate", "controllers", "simulation_and_sampled", "write_csv", "figures", "frequency_figures"]


def controllers(problem: AdmittanceProblem, result: Design, rate: float) -> dict[str, Any]:
    """The four compared controllers, by their report names, as deployed at ``rate`` Hz.

    Parameters
    ----------
    problem
        The design problem.
    result
        Its design.
    rate
        Sampling rate [Hz].

    Returns
    -------
    dict
        ``complementary`` (with Q: the exported controller, :func:`admittance.export.deploy`), ``nominal``
        (its gains without Q), ``pd_position`` and ``force_feedforward``.
    """
    from ..export.simulated import simulation_controllers

    return simulation_controllers(result, rate, baselines=True).controllers


def simulation_and_sampled(cfg: DesignConfig, result: Design, scenario: Scenario,
                           step: Optional[Callable[[str], None]] = None) -> tuple[SimulationResult, dict[str, Any]]:
    """The four controllers simulated, and the sampled-data passivity at the rate with the lowest passive rate.

    Parameters
    ----------
    cfg
        The configuration (a mechanical model).
    result
        Its design.
    scenario
        The simulation scenario.
    step
        Progress callback, called with the name of each step.

    Returns
    -------
    tuple
        The :class:`~admittance.simulation.SimulationResult` and the report's ``sampled_data`` entry.
    """
    from ..export.simulated import simulation_controllers
    from ..sampled import lowest_passive_rate
    from ..simulation import simulate as run_simulation

    step = step or (lambda name: None)
    problem = cfg.problem
    step(f"deploying at {scenario.rate:g} Hz (the exported controller)")
    ran = simulation_controllers(result, scenario.rate, baselines=True)
    step(f"simulating the four controllers ({scenario.duration:g} s at {scenario.rate:g} Hz)")
    sim = run_simulation(problem, ran.controllers, scenario)
    from ..exceptions import InfeasibleError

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


def write_csv(sim: SimulationResult, out: Path) -> list[Path]:
    """One CSV per controller that did not diverge: time, angles, velocities, control, force, disturbance.

    Parameters
    ----------
    sim
        The simulation.
    out
        Directory.

    Returns
    -------
    list of Path
    """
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


def figures(result: Design, sim: SimulationResult, directory: Path) -> list[Path]:
    """Fig. 6 (time response), Fig. 7 (Bode) and the passivity plot (:func:`admittance.plots.write_all`).

    Parameters
    ----------
    result
        The design.
    sim
        Its simulation.
    directory
        Where the figures go.

    Returns
    -------
    list of Path
    """
    from ..plots import write_all

    desired, names, unit = _desired_and_channels(result)
    figs = write_all(sim, result.admittance, desired, result.admittance_passivity, directory, channels=names, unit=unit)
    return [p for paths in figs.values() for p in paths]


def _desired_and_channels(result: Design) -> tuple[Any, list[str], str]:
    """The desired admittance as a system, and the port's channel names and velocity unit (the figures' labels)."""
    import numpy as np

    from .._lti import SS
    from ..export.deployed import port_channels

    Dm = result.problem.desired
    q2 = result.problem.plant.q2
    names, unit = port_channels(result.problem)
    return SS(Dm.Ad, Dm.Bd, Dm.Cd, np.zeros((q2, q2))), names, unit


def frequency_figures(result: Design, directory: Path) -> list[Path]:
    """Fig. 7 and the passivity plot: they need the closed loop only, no mechanical model.

    Parameters
    ----------
    result
        The design.
    directory
        Where the figures go.

    Returns
    -------
    list of Path
    """
    from ..plots import plot_bode, plot_passivity

    desired, names, unit = _desired_and_channels(result)
    return (plot_bode(result.admittance, desired, directory, channels=names, unit=unit)
            + plot_passivity(result.admittance, result.admittance_passivity, directory, unit=unit))


def simulate(
    config: ConfigArg = None,
    example: ExampleOpt = None,
    duration: Annotated[Optional[float], typer.Option("--duration", help="Simulated time [s] (default 20).", show_default=False)] = None,
    rate: Annotated[Optional[float], typer.Option("--rate", help="Controller sampling rate [Hz] (default 1000).", show_default=False)] = None,
    noise: Annotated[Optional[float], typer.Option("--noise", help="Angle-sensor noise standard deviation [rad].", show_default=False)] = None,
    out: Annotated[Optional[str], typer.Option("--out", help="Write CSV time series and figures to this directory.", show_default=False)] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
    guarded: Annotated[Optional[str], typer.Option("--guarded", help="URDF robot: the exported step function (C via ctypes) with and without its guard; SPEC e.g. 'contact=8e4 tap=5 jitter=0.05 lost=0.01', 'person=M,B,K push=F', 'push=5'.", show_default=False)] = None,
) -> None:
    """Simulate Section IV: the complementary controller against nominal and classical controllers.

    A state-space model gets the linear simulation (interaction force only, no joint disturbance).
    """
    from dataclasses import replace

    cfg = load_config_or_example(config, example)
    if guarded is not None:  # admittance.robots.guarded_cli
        from ..exceptions import InvalidInputError
        from ..robots.guarded_cli import simulate_guarded_command

        if "robot" not in cfg.problem.metadata:
            raise InvalidInputError("--guarded runs the step function on a URDF robot (model = \"urdf\")")
        simulate_guarded_command(cfg, run_design(cfg), guarded, rate, duration, json_out)
        return
    if "robot" in cfg.problem.metadata:  # a URDF robot: the nonlinear multibody simulation
        from ..robots.cli import simulate_robot_command

        simulate_robot_command(cfg, duration, rate, noise, out, json_out)
        return
    scenario = replace(cfg.scenario, **scenario_changes(duration, rate, noise))
    out_dir = None if out is None else prepare_out(out)
    linear = cfg.problem.metadata.get("mechanics") is None
    with step_display("simulate", enabled=not json_out) as step:
        result = run_design(cfg, progress=step)
        if not linear:
            sim, sampled = simulation_and_sampled(cfg, result, scenario, step)
    if linear:
        _simulate_linear(cfg, result, scenario, out_dir, json_out)
        return
    lowest = sampled["lowest_passive_rate"]
    lowest_text = (f"the lowest stable and passive rate is {lowest:.4g} Hz" if lowest is not None
                   else f"no rate up to {MAX_RATE:.4g} Hz makes it stable and passive")
    if not sampled["passive"]:
        sys.stderr.write(f"warning: at {scenario.rate:g} Hz ({SAMPLED_ASSUMES}) the sampled closed-loop admittance is "
                         f"{sampled_verdict(sampled)}; {lowest_text}\n")
    for name, t in sim.diverged.items():
        sys.stderr.write(f"warning: the loop with controller {name!r} diverged (a joint state beyond "
                         f"{DIVERGENCE_LIMIT:.0e} at t = {t:.4g} s): no metrics"
                         + (" and no CSV" if out_dir is not None else "") + " for it\n")
    written: list[Path] = []
    if out_dir is not None:
        written = write_outputs(out_dir, lambda d: write_csv(sim, d) + figures(result, sim, d))
    report = {"controllers": sim.metrics, "diverged": sim.diverged, "scenario": scenario.to_dict(),
              "sampled_data": sampled, "files": [str(p) for p in written]}
    if json_out:
        sys.stdout.write(json_text(report) + "\n")
        return
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=f"Simulation: {scenario.duration:g} s at {scenario.rate:g} Hz, disturbance from t = {scenario.onset:g} s")
    table.add_column("controller")
    for head in ("RMS θ−θ_d before [rad]", "after [rad]", "RMS θ'−θ_d' before [rad/s]", "after [rad/s]", "peak |u| [N·m]"):
        table.add_column(escape(head), justify="right")  # "[rad]" is not markup
    for name, m in sim.metrics.items():
        if name in sim.diverged:
            table.add_row(name, f"diverged at t = {sim.diverged[name]:.4g} s", *[""] * 4)
            continue
        table.add_row(name, *(f"{m[k]:.4g}" for k in ("rms_position_before", "rms_position_after",
                                                      "rms_velocity_before", "rms_velocity_after", "peak_u")))
    screen = console()
    screen.print(table)
    screen.print(f"sampled-data admittance at {scenario.rate:g} Hz ({SAMPLED_ASSUMES}): {sampled_verdict(sampled)}; {lowest_text}",
                 markup=False)
    from ..export.simulated import ran_text

    screen.print(ran_text(sampled["controller"]), markup=False)
    for p in written:
        screen.print(f"wrote {p}")


def _simulate_linear(cfg: DesignConfig, result: Design, scenario: Scenario, out_dir: Optional[Path],
                     json_out: bool) -> None:
    """``simulate`` for a state-space model: :func:`admittance.linear_simulation.simulate_linear`."""
    import numpy as np

    from ..export.simulated import simulation_controllers
    from ..linear_simulation import LINEAR_METRIC_KEYS, simulate_linear
    from ..output import csv_column

    sys.stderr.write("note: a state-space model identifies no joint torque: linear simulation with the "
                     "interaction force only (no disturbance), complementary and nominal controllers\n")
    ran = simulation_controllers(result, scenario.rate)
    sim = simulate_linear(cfg.problem, ran.controllers, scenario)
    at = ran.sampled
    sampled = {"rate": scenario.rate, "stable": at.stable, "spectral_radius": at.spectral_radius,
               "passive": at.passive, "margin": at.margin if at.stable else None,
               "verdict": at.verdict if at.stable else "unstable", "tolerance": at.tolerance if at.stable else None,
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
        return paths + frequency_figures(result, d)

    written = write_outputs(out_dir, write) if out_dir is not None else []
    report = {"controllers": sim.metrics, "diverged": sim.diverged, "scenario": scenario.to_dict(),
              "model": "linear (state-space): interaction force only", "sampled_data": sampled,
              "files": [str(p) for p in written]}
    if json_out:
        sys.stdout.write(json_text(report) + "\n")
        return
    from rich.table import Table

    table = Table(title=f"Linear simulation: {scenario.duration:g} s at {scenario.rate:g} Hz, interaction force only")
    table.add_column("controller")
    for head in ("RMS z2 − y_d", "RMS z1", "peak |u|"):
        table.add_column(head, justify="right")
    for name, mm in sim.metrics.items():
        if name in sim.diverged:
            table.add_row(name, f"diverged at t = {sim.diverged[name]:.4g} s", "", "")
        else:
            table.add_row(name, *(f"{mm[k]:.4g}" for k in LINEAR_METRIC_KEYS))
    screen = console()
    screen.print(table)
    screen.print(f"sampled-data admittance at {scenario.rate:g} Hz ({SAMPLED_ASSUMES}): {sampled_verdict(sampled)}", markup=False)
    from ..export.simulated import ran_text

    screen.print(ran_text(sampled["controller"]), markup=False)
    for p in written:
        screen.print(f"wrote {p}")
