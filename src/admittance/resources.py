"""Time and memory a design will need, estimated before it starts, against what the machine has.

The design's cost is dominated by dense eigenvalue problems of the closed
loops it verifies: the ``w1`` loop with the complete controller (11) has
``4n`` states (plant, observer, ``Q``'s two copies), its Hamiltonian
``8n x 8n``, and the exact norms and the Theorem 2 checks hold a few complex
copies of it (Schur factors, workspace). Hence the model, for ``n`` plant states:

* memory ``MEMORY_BASE + MEMORY_PER_STATE2 * n²`` bytes: four complex
  ``8n x 8n`` arrays (``4 * 16 * 64 = 4096`` bytes per ``n²``) above the
  interpreter with numpy, scipy and the solvers loaded (about 200 MB);
* time ``SECONDS_PER_STATE3 * n³``: the ``O(n³)`` factorizations, with the
  constant measured on the 2-core reference machine (``chain:50``, ``n = 100``,
  about 17 s: ``1.7e-5 s``); a loaded machine is slower.

:func:`check_fits` refuses a problem whose memory estimate exceeds what the
machine has available (``MemAvailable`` of ``/proc/meminfo``, or a smaller
cgroup limit), naming the estimate, before anything is allocated; the CLI
prints the estimate when the design will take more than a minute.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from .exceptions import InvalidInputError

__all__ = ["Estimate", "estimate", "available_memory", "check_fits", "MEMORY_BASE", "MEMORY_PER_STATE2",
           "SECONDS_PER_STATE3"]

#: Interpreter, numpy, scipy, the solvers and the small arrays [bytes].
MEMORY_BASE = 200e6
#: Four complex 8n x 8n Hamiltonian-sized arrays [bytes per plant state squared].
MEMORY_PER_STATE2 = 4096.0
#: Reference-machine seconds per plant state cubed (chain:50, n = 100: about 17 s).
SECONDS_PER_STATE3 = 1.7e-5


@dataclass(frozen=True)
class Estimate:
    """Estimated cost of designing for a plant with ``states`` states.

    Attributes
    ----------
    states
        Plant states ``n``.
    memory
        Peak memory [bytes].
    seconds
        Design time on the 2-core reference machine [s].
    """

    states: int
    memory: float
    seconds: float

    def describe(self) -> str:
        """``"about 16 GiB and 38 h"``: the estimate in words."""
        return f"about {_bytes(self.memory)} and {_duration(self.seconds)}"


def _bytes(b: float) -> str:
    for unit, size in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if b >= size:
            return f"{b / size:.3g} {unit}"
    return f"{b / 2**10:.3g} KiB"


def _duration(s: float) -> str:
    for unit, size in (("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if s >= size:
            return f"{s / size:.3g} {unit}"
    return f"{s:.2g} s"


def estimate(states: int) -> Estimate:
    """Memory and time estimate for a design with ``states`` plant states (model in the module docstring).

    Parameters
    ----------
    states
        Plant states ``n``.

    Returns
    -------
    Estimate

    Examples
    --------
    >>> estimate(100).seconds
    17.0
    """
    n = float(states)
    return Estimate(int(states), MEMORY_BASE + MEMORY_PER_STATE2 * n * n, round(SECONDS_PER_STATE3 * n**3, 12))


def available_memory() -> float:
    """Bytes of memory available to this process: ``MemAvailable``, or a smaller cgroup limit.

    Returns
    -------
    float
        ``inf`` where neither can be read.
    """
    avail = float("inf")
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                avail = float(line.split()[1]) * 1024
                break
    except (OSError, ValueError, IndexError):
        try:
            avail = float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (OSError, ValueError, AttributeError):
            pass
    for limit_file, usage_file in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                                   ("/sys/fs/cgroup/memory/memory.limit_in_bytes",
                                    "/sys/fs/cgroup/memory/memory.usage_in_bytes")):
        try:
            raw = Path(limit_file).read_text().strip()
            if raw != "max" and float(raw) < 2**60:
                avail = min(avail, float(raw) - float(Path(usage_file).read_text().strip()))
        except (OSError, ValueError):
            continue
    return avail


def check_fits(states: int, what: str = "the design") -> Estimate:
    """Refuse a design whose memory estimate exceeds the memory available now.

    Parameters
    ----------
    states
        Plant states ``n``.
    what
        Names the problem in the message (``"chain:1000"``).

    Returns
    -------
    Estimate
        The estimate, for a caller that reports it.

    Raises
    ------
    InvalidInputError
        Naming the estimate and the available memory.
    """
    est = estimate(states)
    avail = available_memory()
    if est.memory > avail:
        raise InvalidInputError(
            f"{what} ({states} plant states) needs {est.describe()} (estimated), but only "
            f"{_bytes(avail)} of memory is available; use a smaller problem or a larger machine"
        )
    return est
