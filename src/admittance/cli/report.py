"""``admittance report``: the design report, one self-contained HTML file (:mod:`admittance.report`).

With the envelope's options (as ``admittance envelope`` takes them) the report shows the deployed
loop's certificate too.
"""

from __future__ import annotations

import math
import sys
from typing import Annotated, Optional

import typer

from ..frontend import load_config_or_example, run_design
from .envelope import config_envelope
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

__all__ = ["report"]


def report(
    config: ConfigArg = None,
    example: ExampleOpt = None,
    out: Annotated[str, typer.Option("--out", help="The HTML file to write.")] = "out/report.html",
    rate: Annotated[
        Optional[float], typer.Option("--rate", help="Deployment rate [Hz] (default: the scenario's).", show_default=False)
    ] = None,
    delay: DelayOpt = None,
    filter_cutoff: FilterCutoffOpt = None,
    filter_order: FilterOrderOpt = None,
    mass: MassOpt = None,
    damping: DampingOpt = None,
    stiffness: StiffnessOpt = None,
) -> None:
    """Write the design report: one self-contained HTML file (figures inline, no network, no JavaScript)."""
    from ..exceptions import InvalidInputError
    from ..report import build_report, write_report

    if rate is not None and not (math.isfinite(rate) and rate > 0):
        raise InvalidInputError(f"--rate must be a positive number of Hz; found {rate!r}")
    from ..output import check_output_file

    cfg = load_config_or_example(config, example)
    target = check_output_file(out, "--out")
    if target.suffix.lower() not in (".html", ".htm"):
        raise InvalidInputError(f"--out must name an .html file; found {out}")
    env = config_envelope(cfg, rate=rate, delay=delay, filter_cutoff=filter_cutoff, filter_order=filter_order,
                          mass=mass, damping=damping, stiffness=stiffness)
    declared = {"environment": env.box, "deployment": env.deployment} if env.given else {}
    # the design every command deploys: the envelope design when the configuration declares an envelope
    path = write_report(build_report(cfg, rate=rate, design=run_design(cfg), **declared), target)
    sys.stdout.write(f"wrote {path}\n")
