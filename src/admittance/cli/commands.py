"""The ``typer`` application: its commands, in the order ``--help`` lists them, and :func:`main`.

:func:`main` turns every outcome into an exit code: 0 success; 2 bad input, failed assumption or
infeasible design (one ``error:`` line on stderr); 128 + the signal for an interrupted run; 1 an
internal error (a bug, with its traceback). A failed or interrupted run removes the output
directories it created (:func:`admittance.frontend.remove_created`).
"""

from __future__ import annotations

import sys
from typing import Annotated

import typer

from ..exceptions import AdmittanceError
from ..frontend import clear_created, remove_created
from ..sweep.command import sweep
from .design import design
from .envelope import envelope
from .export import export_cmd
from .plot import plot
from .report import report
from .simulate import simulate

__all__ = ["app", "main"]

app = typer.Typer(
    name="admittance",
    help="Design, verify and simulate robust admittance controllers with a passivity guarantee.",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # plain help: "[s]", "[Hz]" are units, not markup
)


def _print_version(value: bool) -> None:
    if value:
        from .. import __version__

        sys.stdout.write(f"admittance {__version__}\n")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", help="Print the version and exit.", is_eager=True,
                                          callback=_print_version)] = False,
) -> None:
    """Robust admittance control with complementary passivity (Xu, Chen, Tan, Zou)."""


app.command()(design)
app.command()(simulate)
app.command(short_help="Write the figures alone: time response (Fig. 6), Bode (Fig. 7), passivity.")(plot)
app.command("export")(export_cmd)
app.command(short_help="The deployed loop with a person or a contact on the port: coupled stability over the "
                       "environment box, port passivity, Z-width map.")(envelope)
app.command()(report)
app.command(name="sweep")(sweep)


def _one_line(message: str) -> str:
    return " ".join(str(message).split())


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``admittance`` console script; returns the exit code.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default: ``sys.argv[1:]``).
    """
    from typer.exceptions import TyperException

    from ..output import Interrupted, interrupts_as_exceptions

    clear_created()
    try:
        with interrupts_as_exceptions():
            code = app(args=argv, standalone_mode=False)
    except (KeyboardInterrupt, Interrupted) as exc:
        remove_created()
        name = "SIGINT" if isinstance(exc, KeyboardInterrupt) else str(exc)
        kept = getattr(exc, "kept", None)  # a sweep keeps its finished rows for --resume
        sys.stderr.write(f"error: interrupted ({name}); {kept or 'partial output removed'}\n")
        return 130 if isinstance(exc, KeyboardInterrupt) else 128 + exc.signum
    except AdmittanceError as exc:
        remove_created()
        sys.stderr.write(f"error: {_one_line(str(exc))}\n")
        return 2
    except typer.Exit as exc:
        return exc.exit_code
    except typer.Abort as exc:  # end of input at a prompt, or SIGINT in older typer versions
        remove_created()
        kept = getattr(exc.__cause__ or exc.__context__, "kept", None)
        sys.stderr.write(f"error: interrupted (SIGINT); {kept or 'partial output removed'}\n")
        return 130
    except TyperException as exc:  # usage errors: unknown option, bad value, ...
        message = _one_line(exc.format_message())
        if message:  # empty for "no arguments": the help text was already printed
            sys.stderr.write(f"error: {message}\n")
        return 2 if getattr(exc, "exit_code", 2) != 0 else 0
    except Exception:
        import traceback

        remove_created()
        sys.stderr.write("internal error (a bug in admittance; please report it with this traceback):\n")
        traceback.print_exc()
        return 1
    if code == 130:  # typer returns 130 for a KeyboardInterrupt (SIGINT) in non-standalone mode
        remove_created()
        sys.stderr.write("error: interrupted (SIGINT); partial output removed\n")
    return code if isinstance(code, int) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
