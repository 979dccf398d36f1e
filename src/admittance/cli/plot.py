"""``admittance plot``: the figures alone — Fig. 6 (time response), Fig. 7 (Bode) and the passivity plot."""

from __future__ import annotations

import sys
from typing import Annotated

import typer

from .._progress import step_display
from ..frontend import load_config_or_example, prepare_out, run_design, write_outputs
from .options import ConfigArg, ExampleOpt
from .simulate import controllers, figures, frequency_figures

__all__ = ["plot"]


def plot(
    config: ConfigArg = None,
    example: ExampleOpt = None,
    out: Annotated[str, typer.Option("--out", help="Directory for the figures.")] = "out",
) -> None:
    """Write the figures alone: Fig. 6 (time response), Fig. 7 (Bode) and the passivity plot.

    A state-space model (no joints to simulate) gets the two frequency-domain figures.
    """
    cfg = load_config_or_example(config, example)
    if "robot" in cfg.problem.metadata:  # a URDF robot: its motion on the nonlinear model, Bode, passivity
        from ..robots.cli import plot_robot_command

        plot_robot_command(cfg, out)
        return
    out_dir = prepare_out(out)
    with step_display("plot") as step:
        result = run_design(cfg, progress=step)
    if cfg.problem.metadata.get("mechanics") is None:
        sys.stderr.write("note: a state-space model has no joint to simulate: Fig. 7 (Bode) and the passivity "
                         "plot only\n")
        files = write_outputs(out_dir, lambda d: frequency_figures(result, d))
    else:
        from ..simulation import simulate as run_simulation

        sim = run_simulation(cfg.problem, controllers(cfg.problem, result, cfg.scenario.rate), cfg.scenario)
        files = write_outputs(out_dir, lambda d: figures(result, sim, d))
    for p in files:
        sys.stdout.write(f"wrote {p}\n")
