"""``admittance report``: the design report, one self-contained HTML file (:mod:`admittance.report`)."""

from __future__ import annotations

import math
import sys
from typing import Annotated, Optional

import typer

from ..frontend import load_config_or_example
from .options import ConfigArg, ExampleOpt

__all__ = ["report"]


def report(
    config: ConfigArg = None,
    example: ExampleOpt = None,
    out: Annotated[str, typer.Option("--out", help="The HTML file to write.")] = "out/report.html",
    rate: Annotated[
        Optional[float], typer.Option("--rate", help="Deployment rate [Hz] (default: the scenario's).", show_default=False)
    ] = None,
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
    path = write_report(build_report(cfg, rate=rate), target)
    sys.stdout.write(f"wrote {path}\n")
