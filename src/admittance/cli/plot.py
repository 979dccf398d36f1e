"""``admittance plot``: the figures alone — Fig. 6 (time response), Fig. 7 (Bode) and the passivity plot.

With the envelope's options (``--mass``, ``--damping``, ``--stiffness``, ``--delay``, ``--filter-cutoff``,
``--filter-order``, ``--rate``, as ``admittance envelope`` takes them) also the Z-width map of the
deployed loop (``zwidth.png``, ``zwidth.svg``: :func:`admittance.envelope.certificate.zwidth_around`).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Optional

import typer

from .._progress import step_display
from ..frontend import load_config_or_example, prepare_out, run_design, write_outputs
from .envelope import EnvelopeOptions, config_envelope, port_units, write_zwidth
from .options import (
    ConfigArg,
    DampingOpt,
    DelayOpt,
    ExampleOpt,
    FilterCutoffOpt,
    FilterOrderOpt,
    MassOpt,
    StiffnessOpt,
)
from .simulate import controllers, figures, frequency_figures

if TYPE_CHECKING:
    from ..synthesis import Design

__all__ = ["plot"]


def _zwidth(result: Design, env: EnvelopeOptions, points: int, directory: Path) -> list[Path]:
    """The Z-width map of the design deployed as ``admittance export`` deploys it."""
    from .._lti import SS
    from ..envelope import EnvironmentBox
    from ..envelope.certificate import zwidth_around
    from ..export import deploy

    dep = deploy(result, env.deployment.rate, measure_float=False)
    box = env.box if env.box is not None else EnvironmentBox.uniform(result.problem.plant.q2)
    zmap = zwidth_around(result.problem, SS(dep.A, dep.B, dep.C, dep.D), env.deployment, box, points)
    return write_zwidth(zmap, port_units(result.problem), directory)


def plot(
    config: ConfigArg = None,
    example: ExampleOpt = None,
    out: Annotated[str, typer.Option("--out", help="Directory for the figures.")] = "out",
    rate: Annotated[Optional[float], typer.Option(
        "--rate", help="Deployment rate [Hz] of the Z-width map (default: the scenario's); draws the map.",
        show_default=False)] = None,
    delay: DelayOpt = None,
    filter_cutoff: FilterCutoffOpt = None,
    filter_order: FilterOrderOpt = None,
    mass: MassOpt = None,
    damping: DampingOpt = None,
    stiffness: StiffnessOpt = None,
    points: Annotated[int, typer.Option("--points", help="Grid points per axis of the Z-width map.")] = 30,
) -> None:
    """Write the figures alone: Fig. 6 (time response), Fig. 7 (Bode) and the passivity plot.

    A state-space model (no joints to simulate) gets the two frequency-domain figures. With the
    envelope's options, also the Z-width map of the deployed loop.
    """
    from ..exceptions import InvalidInputError

    if points < 2:
        raise InvalidInputError(f"--points must be an integer >= 2; found {points}")
    cfg = load_config_or_example(config, example)
    env = config_envelope(cfg, rate=rate, delay=delay, filter_cutoff=filter_cutoff, filter_order=filter_order,
                          mass=mass, damping=damping, stiffness=stiffness)
    zmap = env.given or rate is not None
    if "robot" in cfg.problem.metadata:  # a URDF robot: its motion on the nonlinear model, Bode, passivity
        if zmap:
            raise InvalidInputError("the Z-width map of a URDF robot is written by `admittance envelope CONFIG "
                                    "--out DIR`; `plot` draws it for the linear models")
        from ..robots.cli import plot_robot_command

        plot_robot_command(cfg, out)
        return
    out_dir = prepare_out(out)
    with step_display("plot") as step:
        result = run_design(cfg, progress=step)

    def extra(d: Path) -> list[Path]:
        return _zwidth(result, env, points, d) if zmap else []

    if cfg.problem.metadata.get("mechanics") is None:
        sys.stderr.write("note: a state-space model has no joint to simulate: Fig. 7 (Bode) and the passivity "
                         "plot only\n")
        files = write_outputs(out_dir, lambda d: frequency_figures(result, d) + extra(d))
    else:
        from ..simulation import simulate as run_simulation

        sim = run_simulation(cfg.problem, controllers(cfg.problem, result, cfg.scenario.rate), cfg.scenario)
        files = write_outputs(out_dir, lambda d: figures(result, sim, d) + extra(d))
    for p in files:
        sys.stdout.write(f"wrote {p}\n")
