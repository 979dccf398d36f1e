"""``python -m admittance``: the command-line interface (:func:`admittance.cli.main`)."""

import sys

from .cli import main

__all__: list[str] = []

if __name__ == "__main__":
    sys.exit(main())
