"""``admittance export``: the controller sampled at ``--rate`` as C99 code or JSON, with its certificates.

The work is :func:`admittance.export.export`; this module checks the options and prints the
sampled-data verdict at the rate and the files written. With the envelope's options (``--mass``,
``--damping``, ``--stiffness``, ``--delay``, ``--filter-cutoff``, ``--filter-order``, as
``admittance envelope`` takes them: :func:`admittance.cli.envelope.envelope_from_options`) the
deployed loop is certified too, and the files state it.
"""

from __future__ import annotations

import math
import sys
from typing import Annotated, Optional

import typer

from ..frontend import load_config_or_example, prepare_out, run_design
from .envelope import config_envelope, port_units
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

__all__ = ["export_cmd"]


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
    delay: DelayOpt = None,
    filter_cutoff: FilterCutoffOpt = None,
    filter_order: FilterOrderOpt = None,
    mass: MassOpt = None,
    damping: DampingOpt = None,
    stiffness: StiffnessOpt = None,
    max_cells: Annotated[
        Optional[int], typer.Option("--max-cells", help="With the envelope: cells each box certification may "
                                    "evaluate (default 2000).", show_default=False)
    ] = None,
) -> None:
    """Export the controller sampled at --rate (passive there) as C99 code or JSON, with its certificates."""
    from ..exceptions import InvalidInputError
    from ..export import FORMATS, PRECISIONS, export

    if fmt not in FORMATS:
        raise InvalidInputError(f"--format must be one of {', '.join(FORMATS)}; found {fmt!r}")
    if precision not in PRECISIONS:
        raise InvalidInputError(f"--precision must be one of {', '.join(PRECISIONS)}; found {precision!r}")
    if not (math.isfinite(rate) and rate > 0):
        raise InvalidInputError(f"--rate must be a positive number of Hz; found {rate!r}")
    if u_max is not None and not (math.isfinite(u_max) and u_max > 0):
        raise InvalidInputError(f"--u-max must be a positive number; found {u_max!r}")
    if max_cells is not None and max_cells < 1:
        raise InvalidInputError(f"--max-cells must be an integer >= 1; found {max_cells}")
    cfg = load_config_or_example(config, example)
    env = config_envelope(cfg, rate=rate, delay=delay, filter_cutoff=filter_cutoff, filter_order=filter_order,
                          mass=mass, damping=damping, stiffness=stiffness)
    if max_cells is not None and not env.given:
        raise InvalidInputError("--max-cells applies to the envelope: give --mass, --damping, --stiffness, --delay "
                                "or --filter-cutoff too")
    out_dir = prepare_out(out)
    result = run_design(cfg)
    from dataclasses import replace

    res = export(result, rate, out_dir, format=fmt, precision=precision, u_max=u_max,
                 scenario=replace(cfg.scenario, rate=rate), guard=cfg.guard,
                 environment=env.box if env.given else None, deployment=env.deployment if env.given else None,
                 max_cells=max_cells)
    sp = res.controller.rate_design.sampled
    sys.stdout.write(
        f"sampled-data admittance at {rate:g} Hz: {sp.verdict} "
        f"(margin {sp.margin:.3g} at {sp.frequency:.4g} rad/s); {res.controller.rate_design.note}\n")
    if res.controller.envelope is not None:
        for line in res.controller.envelope.lines(port_units(result.problem)):
            sys.stdout.write(f"envelope: {line}\n")
    for p in res.files:
        sys.stdout.write(f"wrote {p}\n")
