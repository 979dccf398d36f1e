"""``admittance simulate`` and ``admittance plot`` for a URDF robot (``model = "urdf"``).

The command-line entry points in :mod:`admittance.cli` hand a robot configuration to these two
functions: the design, then the sampled controllers (with and without ``Q``) against pinocchio's
forward dynamics (:func:`~admittance.robots.simulate.simulate_robot`), the sampled-data passivity
at the rate, a table or one JSON object, and with ``--out`` the figure ``robot_motion`` (the tool's
motion against the desired model's) and one CSV per controller.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any, Optional

__all__ = ["simulate_robot_command", "plot_robot_command", "write_robot_csv"]


def simulate_robot_command(cfg: Any, duration: Optional[float], rate: Optional[float], noise: Optional[float],
                           out: Optional[str], json_out: bool) -> None:
    """``admittance simulate`` for a URDF robot.

    Parameters
    ----------
    cfg
        The :class:`~admittance.config.DesignConfig` of a ``model = "urdf"`` file.
    duration, rate, noise
        Command-line overrides of the scenario (``None``: the file's).
    out
        Directory for the CSV files and the figure, or ``None``.
    json_out
        Print one JSON object instead of the table.
    """
    from dataclasses import replace

    from ..export.simulated import ran_text, simulation_controllers
    from ..frontend import (
    SAMPLED_ASSUMES,
        console,
        format_vector,
        json_text,
        prepare_out,
        run_design,
        sampled_verdict,
        scenario_changes,
        write_outputs,
    )
    from .simulate import simulate_robot

    scenario = replace(cfg.scenario, **scenario_changes(duration, rate, noise))
    out_dir = None if out is None else prepare_out(out)
    result = run_design(cfg)
    problem = cfg.problem
    ran = simulation_controllers(result, scenario.rate)  # the exported controller, and its gains without Q
    sim = simulate_robot(problem, ran.controllers, scenario)
    at = ran.sampled
    sampled = {"rate": scenario.rate, "stable": at.stable, "spectral_radius": at.spectral_radius,
               "passive": at.passive, "margin": at.margin if at.stable else None,
               "verdict": at.verdict if at.stable else "unstable", "tolerance": at.tolerance if at.stable else None,
               "frequency": at.frequency if at.stable else None, "output": "sample-averaged twist",
               "controller": ran.info}
    if not at.passive:
        sys.stderr.write(f"warning: at {scenario.rate:g} Hz ({SAMPLED_ASSUMES}) the sampled closed-loop admittance is "
                         f"{sampled_verdict(sampled)}\n")
    written: list[Path] = []
    if out_dir is not None:
        from ..plots import plot_robot_motion

        written = write_outputs(out_dir, lambda d: write_robot_csv(sim, d) + plot_robot_motion(sim, d))
    report = {"controllers": sim.metrics, "scenario": scenario.to_dict(), "onset": sim.onset, "axes": list(sim.axes),
              "sampled_data": sampled,
              "design": {"gamma_opt": result.robust.gamma_opt, "gamma": result.robust.gamma,
                         "hinf_z1w2": result.feedforward.hinf_z1w2, "gap": result.feedforward.gap,
                         "passive": result.admittance_passivity.passive, "design_time": result.timings["total"]},
              "files": [str(p) for p in written]}
    if json_out:
        sys.stdout.write(json_text(report) + "\n")
        return
    from rich.table import Table

    screen = console()
    unit = "m" if any(a in ("x", "y", "z") for a in sim.axes) else "rad"
    table = Table(title=f"Nonlinear robot (pinocchio ABA): {sim.time[-1] + 1 / scenario.rate:g} s at "
                        f"{scenario.rate:g} Hz, pushes on {', '.join(sim.axes)}, payload {scenario.payload:g} kg "
                        f"from t = {sim.onset:g} s")
    table.add_column("controller")
    for head in (f"RMS e before [{unit}]", f"after [{unit}]", f"RMS e' before [{unit}/s]", f"after [{unit}/s]",
                 "rel. e", "torque/limit", f"frame moved [{unit}]", "joints moved [rad]"):
        table.add_column(head, justify="right")
    for name, m in sim.metrics.items():
        exc = m["max_frame_excursion"]
        table.add_row(name, *(f"{m[k]:.4g}" for k in ("rms_position_before", "rms_position_after",
                                                      "rms_velocity_before", "rms_velocity_after",
                                                      "relative_position_error", "peak_torque_ratio")),
                      "-" if math.isnan(exc) else f"{exc:.4g}", f"{m['max_joint_excursion']:.4g}")
    screen.print(table)
    m = sim.metrics["complementary"]
    screen.print("peak joint torques [N·m] (complementary): " + format_vector(m["peak_torque"])
                  + "  limits " + format_vector(m["effort_limit"]), markup=False)
    screen.print(f"sampled-data admittance at {scenario.rate:g} Hz ({SAMPLED_ASSUMES}): {sampled_verdict(sampled)}", markup=False)
    screen.print(ran_text(ran.info), markup=False)
    for p in written:
        screen.print(f"wrote {p}")


def plot_robot_command(cfg: Any, out: str) -> None:
    """``admittance plot`` for a URDF robot: ``robot_motion``, the Bode plot and the passivity plot.

    Parameters
    ----------
    cfg
        The :class:`~admittance.config.DesignConfig` of a ``model = "urdf"`` file.
    out
        Directory for the figures.
    """
    import numpy as np

    from .._lti import SS
    from ..frontend import prepare_out, run_design, write_outputs
    from ..plots import plot_bode, plot_passivity, plot_robot_motion
    from .simulate import simulate_robot

    out_dir = prepare_out(out)
    result = run_design(cfg)
    from ..export.simulated import simulation_controllers

    ran = simulation_controllers(result, cfg.scenario.rate)
    sim = simulate_robot(cfg.problem, {"complementary": ran.controllers["complementary"]}, cfg.scenario)
    Dm, q2 = cfg.problem.desired, cfg.problem.plant.q2
    desired = SS(Dm.Ad, Dm.Bd, Dm.Cd, np.zeros((q2, q2)))
    from ..export.deployed import port_channels

    names, unit = port_channels(cfg.problem)
    files = write_outputs(out_dir, lambda d: plot_robot_motion(sim, d)
                          + plot_bode(result.admittance, desired, d, channels=names, unit=unit)
                          + plot_passivity(result.admittance, result.admittance_passivity, d, unit=unit))
    for p in files:
        sys.stdout.write(f"wrote {p}\n")


def write_robot_csv(sim: Any, out: Path) -> list[Path]:
    """One CSV per controller: time, force, desired and actual motion and twist, joints, torques.

    Columns by :func:`admittance.output.csv_column`: ``time [s]``, then per selected axis (or joint)
    ``w2_x [N]``, ``p_d_x [m]``, ``p_x [m]``, ``v_d_x [m/s]``, ``v_x [m/s]``, then per joint
    ``q_<joint> [rad]`` and ``tau_<joint> [N·m]`` (the applied torque ``g(q0) + u``).

    Parameters
    ----------
    sim
        A :class:`~admittance.robots.simulate.RobotSimulation`.
    out
        Directory.

    Returns
    -------
    list of Path
    """
    import numpy as np

    from ..output import csv_column

    units = sim.units or tuple(("", "", "") for _ in sim.axes)
    joints = sim.joints or tuple(range(sim.q[next(iter(sim.q))].shape[1])) if sim.q else ()
    junits = sim.joint_units or tuple(("", "") for _ in joints)
    paths = []
    for name in sim.motion:
        cols = ([csv_column("time", "s")] + [csv_column("w2", u[0], a) for a, u in zip(sim.axes, units)]
                + [csv_column("p_d", u[1], a) for a, u in zip(sim.axes, units)]
                + [csv_column("p", u[1], a) for a, u in zip(sim.axes, units)]
                + [csv_column("v_d", u[2], a) for a, u in zip(sim.axes, units)]
                + [csv_column("v", u[2], a) for a, u in zip(sim.axes, units)]
                + [csv_column("q", u[0], j) for j, u in zip(joints, junits)]
                + [csv_column("tau", u[1], j) for j, u in zip(joints, junits)])
        data = np.hstack([sim.time[:, None], sim.force, sim.desired, sim.motion[name], sim.desired_velocity,
                          sim.velocity[name], sim.q[name], sim.torque[name]])
        path = out / f"robot_{name}.csv"
        np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.9g", encoding="utf-8")
        paths.append(path)
    return paths
