"""``python -m admittance.cli``: the command-line interface (:func:`admittance.cli.main`)."""

import sys

from .commands import main

__all__: list[str] = []

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
