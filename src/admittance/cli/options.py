"""The arguments the commands share: the problem file ``CONFIG``, ``--example``, and the deployed envelope's options."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

__all__ = ["ConfigArg", "ExampleOpt", "MassOpt", "DampingOpt", "StiffnessOpt", "DelayOpt", "FilterCutoffOpt",
           "FilterOrderOpt"]

#: ``CONFIG``: the problem file (TOML); omitted, the paper's example.
ConfigArg = Annotated[
    Optional[Path],
    typer.Argument(help="Problem file (TOML). Omit for the paper's Section IV example.", show_default=False),
]
#: ``--example``: a shipped example instead of a file.
ExampleOpt = Annotated[
    Optional[str],
    typer.Option("--example", help='A shipped example instead of a file: "paper" or "chain:N" (N joints).',
                 show_default=False),
]


def _range_help(quantity: str, unit: str) -> str:
    return (f"Environment {quantity} range LO:HI [{unit}], on every port (LO:HI,LO:HI,...: one per port; "
            "X: exactly X).")


#: ``--mass``, ``--damping``, ``--stiffness``: the environment box (:class:`admittance.envelope.EnvironmentBox`).
MassOpt = Annotated[Optional[str], typer.Option("--mass", help=_range_help("mass", "kg or kg m^2"),
                                                show_default=False)]
DampingOpt = Annotated[Optional[str], typer.Option("--damping", help=_range_help("damping", "N s/m or N m s/rad"),
                                                   show_default=False)]
StiffnessOpt = Annotated[Optional[str], typer.Option("--stiffness", help=_range_help("stiffness", "N/m or N m/rad"),
                                                     show_default=False)]
#: ``--delay``, ``--filter-cutoff``, ``--filter-order``: the deployment (:class:`admittance.envelope.Deployment`).
DelayOpt = Annotated[Optional[int], typer.Option(
    "--delay", help="Computational delay: 0 or 1 sample between the measurement and the new u (default 0).",
    show_default=False)]
FilterCutoffOpt = Annotated[Optional[float], typer.Option(
    "--filter-cutoff", help="Cut-off [Hz] of the force sensor's Butterworth low-pass, below Nyquist (default: none).",
    show_default=False)]
FilterOrderOpt = Annotated[Optional[int], typer.Option(
    "--filter-order", help="Order of that low-pass, 1 to 8 (default 2).", show_default=False)]
