"""admittance: robust admittance control with complementary passivity.

Implements Xu, Chen, Tan and Zou, *Robust Admittance Control with
Complementary Passivity*. The package reads as the method, in order:

* :mod:`~admittance.problem` — the generalized plant (6), (9), (10) and the
  desired admittance (7), with builders from physical parameters;
* :mod:`~admittance.assumptions` — Assumptions 1-3, ``R1 > 0``, ``R3 > 0``;
* :mod:`~admittance.riccati` — verified Riccati solutions;
* :mod:`~admittance.nominal` — the H2 gains ``(F, L)`` of (13);
* :mod:`~admittance.feedforward` — the passivity-constrained gains ``(F_d, F_w2)`` of (14);
* :mod:`~admittance.freedrive` — free-drive desired models (Remark 1: ``Ad`` with eigenvalues at 0);
* :mod:`~admittance.robust` — the robustification ``Q`` of Theorem 1 and ``gamma_opt``;
* :mod:`~admittance.controller` — the complete controller (11), continuous and sampled;
* :mod:`~admittance.verification` — Theorem 2, measured;
* :mod:`~admittance.analysis` — exact H2/H-infinity norms and passivity tests;
* :mod:`~admittance.closedloop` — the closed-loop maps (15) and the interconnection;
* :mod:`~admittance.synthesis` — the whole design, :func:`design`;
* :mod:`~admittance.simulation`, :mod:`~admittance.baselines`, :mod:`~admittance.sampled`,
  :mod:`~admittance.plots` — Section IV in the time domain, Fig. 1's controllers,
  sampled-data passivity, Fig. 6 and 7;
* :mod:`~admittance.taskspace`, :mod:`~admittance.robots` — Cartesian admittance at a frame;
  robots from URDF through pinocchio (the ``robots`` extra), validated on the nonlinear robot;
* :mod:`~admittance.export`, :mod:`~admittance.report` — the hand-over: the controller a robot
  runs (sampled, passive at its rate; JSON and C99) and the HTML design report;
* :mod:`~admittance.config`, :mod:`~admittance.cli` — the TOML format and the command line.
"""

from __future__ import annotations

__version__ = "0.1.0"

# Errors, by kind.
from .exceptions import *  # noqa: F403
from .exceptions import __all__ as _exc_all

# Problem model (6), (7), (9), (10) and builders.
from .problem import *  # noqa: F403
from .problem import __all__ as _problem_all

from . import examples


def __getattr__(name: str):
    # The whole design (assumptions, (13), (14), Theorem 1, (11), Theorem 2), imported on first use:
    # it pulls in scipy.linalg, which the CLI's --help does not need.
    if name in ("Design", "design"):
        from . import synthesis

        return getattr(synthesis, name)
    raise AttributeError(f"module 'admittance' has no attribute {name!r}")

__all__ = ["__version__", "examples", "Design", "design", *_exc_all, *_problem_all]
