"""The arguments every command shares: the problem file ``CONFIG`` and ``--example``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

__all__ = ["ConfigArg", "ExampleOpt"]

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
