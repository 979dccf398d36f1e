"""``admittance export``: the controller sampled at ``--rate`` as C99 code or JSON, with its certificates.

The work is :func:`admittance.export.export`; this module checks the options and prints the
sampled-data verdict at the rate and the files written.
"""

from __future__ import annotations

import math
import sys
from typing import Annotated, Optional

import typer

from ..frontend import load_config_or_example, prepare_out, run_design
from .options import ConfigArg, ExampleOpt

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
    cfg = load_config_or_example(config, example)
    out_dir = prepare_out(out)
    result = run_design(cfg)
    from dataclasses import replace

    res = export(result, rate, out_dir, format=fmt, precision=precision, u_max=u_max,
                 scenario=replace(cfg.scenario, rate=rate), guard=cfg.guard)
    sp = res.controller.rate_design.sampled
    sys.stdout.write(
        f"sampled-data admittance at {rate:g} Hz: {sp.verdict} "
        f"(margin {sp.margin:.3g} at {sp.frequency:.4g} rad/s); {res.controller.rate_design.note}\n")
    for p in res.files:
        sys.stdout.write(f"wrote {p}\n")
