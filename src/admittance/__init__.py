"""admittance: robust admittance control with complementary passivity.

Implements Xu, Chen, Tan and Zou, *Robust Admittance Control with
Complementary Passivity*: a nominal observer-based H2 controller (13),
passivity-constrained feed-forward gains (14), a residual-driven
robustification controller (Theorem 1) and the decoupling of nominal and
robust performance (Theorem 2). The modules, in the order of the method:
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

__all__ = ["__version__", "examples", *_exc_all, *_problem_all]
