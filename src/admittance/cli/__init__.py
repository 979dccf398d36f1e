"""Command-line interface: ``admittance design``, ``simulate``, ``plot``, ``export``, ``envelope``, ``report``, ``sweep``.

Exit codes: 0 success; 2 bad input, failed assumption or infeasible design
(one ``error:`` line on stderr, never a traceback); 1 internal error (a bug:
please report it with the traceback printed).

One module per command, and the table of commands with the entry point:

* :mod:`~admittance.cli.commands` — the ``typer`` application, its commands in help order, and
  :func:`main` (exit codes, clean-up of a failed run);
* :mod:`~admittance.cli.design`, :mod:`~admittance.cli.simulate`, :mod:`~admittance.cli.plot`,
  :mod:`~admittance.cli.export`, :mod:`~admittance.cli.envelope`, :mod:`~admittance.cli.report` — the commands (``sweep`` is
  :mod:`admittance.sweep.command`; a URDF robot's ``simulate`` and ``plot`` are
  :mod:`admittance.robots.cli`);
* :mod:`~admittance.cli.options` — the arguments the commands share (``CONFIG``, ``--example``, the
  envelope's ``--mass``, ``--delay``, ...).

What the commands and their add-ons share (console, JSON, output directories, verdict wording,
table formatting, the design with its overrides) is :mod:`admittance.frontend`, below them all.
"""

from __future__ import annotations

from .commands import app, main

__all__ = ["app", "main"]
