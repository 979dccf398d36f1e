"""Where a result came from: toolkit version, a hash of the problem and the options requested.

The design JSON carries a ``provenance`` object so that a stored controller can be traced to
the problem and the request that produced it:

* ``toolkit``, ``version``: this package;
* ``problem_sha256``: :func:`problem_hash`, SHA-256 of the problem's matrices (plant (6), (9),
  (10), desired model (7), and ``C1d`` of (9') when it is not the paper's ``C1d = C1``), each as
  its name, its shape and its float64 little-endian bytes, in the paper's order: equal for equal
  matrices, whatever file or builder they came from. It is the one problem hash of the package:
  the export (JSON and C header) and the report write the same value. Design settings (gamma,
  its margin) are not part of it; they are recorded as they are, below;
* ``gamma_requested``: the gamma asked for (a number or ``"optimal"``), and ``gamma_margin``
  when it applies (the gamma designed for is in ``robust.gamma``);
* ``python``, ``numpy``, ``scipy``: the versions of the numerical stack.
"""

from __future__ import annotations

import hashlib
import platform
from typing import Any

import numpy as np
import scipy

from .problem import AdmittanceProblem

__all__ = ["problem_hash", "provenance"]


def problem_hash(problem: AdmittanceProblem) -> str:
    """SHA-256 (hex) of the problem's matrices, names and shapes included.

    The plant's matrices, the desired model's, and ``C1d`` when it differs from the
    plant's ``C1`` (so that the paper's problems keep the hash they had before (9')
    existed); not ``gamma`` or any other design setting. The one definition used by
    ``design --json``, ``export`` and ``report``.

    Parameters
    ----------
    problem
        The design problem.

    Returns
    -------
    str
        64 hexadecimal digits.

    Examples
    --------
    >>> from admittance.examples import paper
    >>> problem_hash(paper()) == problem_hash(paper())
    True
    """
    h = hashlib.sha256()
    items = [*problem.plant.matrices().items(), *(("desired." + k, v) for k, v in problem.desired.matrices().items())]
    if not np.array_equal(problem.C1d, problem.plant.C1):  # (9'): only when it is not the paper's C1d = C1
        items.append(("C1d", problem.C1d))
    for name, M in items:
        arr = np.ascontiguousarray(M, dtype="<f8")
        h.update(f"{name}:{arr.shape[0]}x{arr.shape[1] if arr.ndim > 1 else 1};".encode())
        h.update(arr.tobytes())
    return h.hexdigest()


def provenance(problem: AdmittanceProblem, gamma_requested: float | str, gamma_margin: float | None) -> dict[str, Any]:
    """The ``provenance`` object of the design JSON (keys in the module docstring).

    Parameters
    ----------
    problem
        The design problem.
    gamma_requested
        The gamma asked for: a number or ``"optimal"``.
    gamma_margin
        The margin used with ``"optimal"`` (``None`` otherwise).

    Returns
    -------
    dict
    """
    from . import __version__

    return {
        "toolkit": "admittance",
        "version": __version__,
        "problem_sha256": problem_hash(problem),
        "gamma_requested": gamma_requested,
        "gamma_margin": gamma_margin if gamma_requested == "optimal" else None,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
    }
