"""Imported first by a sweep's fork server (:data:`admittance.sweep.local.PRELOAD`): the server ends with the sweep.

The fork server is a child of the sweep's process; when that process dies, even by SIGKILL, the
server must not stay behind with its workers. In the fork server (a ``python -c`` process running
``multiprocessing.forkserver.main`` whose parent is the process named by
:data:`~admittance.sweep.local.PARENT_ENV`), importing this module calls
:func:`~admittance.sweep.local.guard_parent`; anywhere else it does nothing.
"""

from __future__ import annotations

import os
import sys

from .local import PARENT_ENV, guard_parent

__all__: list[str] = []


def _in_fork_server() -> bool:
    parent = os.environ.get(PARENT_ENV, "")
    command = " ".join(getattr(sys, "orig_argv", sys.argv))
    return parent.isdigit() and int(parent) == os.getppid() and "multiprocessing.forkserver" in command


if _in_fork_server():
    guard_parent(os.getppid())
