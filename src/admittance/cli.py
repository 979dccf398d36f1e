"""Command-line interface: ``admittance design``.

Exit codes: 0 success; 2 bad input, failed assumption or infeasible design
(one ``error:`` line on stderr, never a traceback); 1 internal error (a bug:
please report it with the traceback printed).
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from .exceptions import AdmittanceError

__all__ = ["app", "main"]

app = typer.Typer(
    name="admittance",
    help="Design, verify and simulate robust admittance controllers with a passivity guarantee.",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)


@app.callback()
def _root() -> None:
    """Robust admittance control with complementary passivity (Xu, Chen, Tan, Zou)."""


def _jsonable(obj: Any) -> Any:
    """Replace non-finite floats by the strings "inf", "-inf", "nan" (JSON has no such numbers)."""
    if isinstance(obj, float):
        if math.isfinite(obj):
            return obj
        return "nan" if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename: never a half-written file."""
    from .exceptions import InvalidInputError

    directory = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=directory)
    except OSError as exc:
        raise InvalidInputError(f"cannot write {path}: {exc.strerror}") from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise InvalidInputError(f"cannot write {path}: {exc.strerror}") from None


def _fmt_matrix(M: Any, digits: int = 4) -> str:
    import numpy as np

    M = np.atleast_2d(np.asarray(M, dtype=float))
    rows = ["[" + "  ".join(f"{v:.{digits}f}" for v in row) + "]" for row in M]
    return "\n".join(rows)


def _print_human(result: Any) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    P = result.problem
    console.print(f"[bold]admittance design[/bold] — {P.description or 'design problem'}")
    console.print(
        f"plant: n = {P.plant.n} states, m = {P.plant.m} controls, p = {P.plant.p} measurements, "
        f"q1 = {P.plant.q1} disturbances, q2 = {P.plant.q2} interaction forces"
    )

    checks = Table(title="Assumption checks", show_lines=False)
    checks.add_column("assumption")
    checks.add_column("holds")
    checks.add_column("evidence")
    for c in result.checks:
        checks.add_row(c.name, "[green]yes[/green]" if c.ok else "[red]no[/red]", c.detail)
    console.print(checks)

    gains = Table(title="Nominal H2 design, equation (13)")
    gains.add_column("quantity")
    gains.add_column("value")
    N = result.nominal
    gains.add_row("F  (state feedback)", _fmt_matrix(N.F))
    gains.add_row("L  (observer)", _fmt_matrix(N.L))
    gains.add_row("||T_z1w1||_2  (nominal)", f"{N.h2_z1w1:.6g}")
    gains.add_row("Riccati residuals", f"{N.control.residual:.1e} (control), {N.filter.residual:.1e} (filter)")
    console.print(gains)


@app.command()
def design(
    config: Annotated[
        Optional[Path],
        typer.Argument(help="Problem file (TOML). Omit for the paper's Section IV example.", show_default=False),
    ] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
    save: Annotated[
        Optional[Path], typer.Option("--save", help="Also write the JSON object to this file (atomically).")
    ] = None,
) -> None:
    """Design the controller: assumption checks and nominal H2 gains (13)."""
    from .config import load_config
    from .design import design as run_design

    cfg = load_config(config)
    result = run_design(cfg.problem)
    report = _jsonable(result.to_dict())
    text = json.dumps(report, indent=2, allow_nan=False)
    if save is not None:
        write_atomic(save, text + "\n")
    if json_out:
        sys.stdout.write(text + "\n")
    else:
        _print_human(result)


def _one_line(message: str) -> str:
    return " ".join(str(message).split())


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``admittance`` console script; returns the exit code."""
    from typer.exceptions import TyperException

    try:
        code = app(args=argv, standalone_mode=False)
    except AdmittanceError as exc:
        sys.stderr.write(f"error: {_one_line(exc)}\n")
        return 2
    except typer.Exit as exc:
        return exc.exit_code
    except typer.Abort:
        sys.stderr.write("error: aborted\n")
        return 2
    except TyperException as exc:  # usage errors: unknown option, bad value, ...
        message = _one_line(exc.format_message())
        if message:  # empty for "no arguments": the help text was already printed
            sys.stderr.write(f"error: {message}\n")
        return 2 if getattr(exc, "exit_code", 2) != 0 else 0
    except Exception:
        import traceback

        sys.stderr.write("internal error (a bug in admittance; please report it with this traceback):\n")
        traceback.print_exc()
        return 1
    return code if isinstance(code, int) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
