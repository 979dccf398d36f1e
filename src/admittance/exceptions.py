"""Exceptions raised by :mod:`admittance`.

Errors are split by kind, following SciPy and python-control: bad input is a
:class:`ValueError` subclass, a numerical failure a
:class:`numpy.linalg.LinAlgError` subclass. Every message says what was
expected, what was found and what to try. The CLI turns any
:class:`AdmittanceError` into one ``error:`` line on stderr and exit code 2.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "AdmittanceError",
    "InvalidInputError",
    "ConfigError",
    "AssumptionError",
    "UnstableSystemError",
    "InfeasibleError",
    "NumericalError",
    "RiccatiError",
    "UndecidedStabilityError",
    "EnvelopeError",
    "VerificationError",
    "MissingExtraError",
    "CompilerUnavailableError",
    "OutputError",
]


class AdmittanceError(Exception):
    """Base class of every error this package raises on purpose."""


class InvalidInputError(AdmittanceError, ValueError):
    """Input data of the wrong shape, type or value."""


class ConfigError(InvalidInputError):
    """A configuration file that cannot be read or does not validate.

    Parameters
    ----------
    message
        What is wrong and what to do.
    key
        Dotted name of the offending key (``"plant.inertia"``), if any.
    """

    def __init__(self, message: str, key: str | None = None) -> None:
        super().__init__(message)
        self.key = key


class AssumptionError(InvalidInputError):
    """A standing assumption of the method (Assumption 1, 2, 3, R1 > 0, R3 > 0) fails.

    Parameters
    ----------
    message
        Names the assumption and the evidence.
    assumption
        Short name of the assumption (``"Assumption 1"``, ``"R1 > 0"``, ...).
    """

    def __init__(self, message: str, assumption: str) -> None:
        super().__init__(message)
        self.assumption = assumption


class UnstableSystemError(InvalidInputError):
    """A stable system was required (for example by an H2 or H-infinity norm)."""


class InfeasibleError(AdmittanceError, ValueError):
    """A design problem has no solution for the data given (gamma too small, ...).

    Parameters
    ----------
    message
        What has no solution, the evidence and what to change.
    margin
        For an infeasible passivity constraint (14): the best achievable
        ``min_w lambda_min(T_z2w2 + T_z2w2^H)`` (negative), if known.
    Fd, Fw2
        The feed-forward gains that reach ``margin``, if computed.
    """

    def __init__(self, message: str, *, margin: float | None = None, Fd: Any = None, Fw2: Any = None) -> None:
        super().__init__(message)
        self.margin = margin
        self.Fd = Fd
        self.Fw2 = Fw2


class EnvelopeError(InfeasibleError):
    """The declared operating envelope cannot be certified at the deployment rate (issue #23, item 3).

    Parameters
    ----------
    message
        What failed, the largest envelope that is certified and what would buy the rest.
    largest_mass
        Largest environment (limb) mass per port certified with the declared damping and the lowest
        stiffness, or ``None`` if not searched.
    largest_stiffness
        Largest contact stiffness certified with the declared damping and the lowest mass, or ``None``.
    design
        The best envelope design found (an :class:`~admittance.envelope.design.EnvelopeDesign` whose
        verdicts say what failed), if any.
    """

    def __init__(self, message: str, *, largest_mass: float | None = None, largest_stiffness: float | None = None,
                 design: Any = None) -> None:
        super().__init__(message)
        self.largest_mass = largest_mass
        self.largest_stiffness = largest_stiffness
        self.design = design


class NumericalError(AdmittanceError, np.linalg.LinAlgError):
    """A numerical computation failed or produced a result that fails its checks."""


class RiccatiError(NumericalError):
    """A Riccati equation has no acceptable (stabilizing, accurate) solution."""


class UndecidedStabilityError(RiccatiError):
    """Whether a Riccati solution is stabilizing is decided by rounding: a closed-loop pole lies within
    its rounding level (estimated from the data) of the imaginary axis, so neither "stabilizing" nor
    "not stabilizing" can be told from the computed solution.

    Parameters
    ----------
    message
        The equation, the pole, its rounding level and what to try.
    pole
        The closed-loop pole that is undecided.
    threshold
        Its distance from the axis below which the sign of its real part is not known.
    """

    def __init__(self, message: str, *, pole: complex | None = None, threshold: float | None = None) -> None:
        super().__init__(message)
        self.pole = pole
        self.threshold = threshold


class VerificationError(NumericalError):
    """A synthesis result failed its verification on the closed loop.

    Parameters
    ----------
    message
        What failed, by how much, and what to try.
    report
        The full report of the verification that failed (for example the
        :class:`~admittance.verification.Theorem2Report`), if there is one.
    """

    def __init__(self, message: str, *, report: Any = None) -> None:
        super().__init__(message)
        self.report = report


class MissingExtraError(AdmittanceError, ImportError):
    """An optional dependency (a pip extra, e.g. ``admittance[report]``) is not installed.

    Parameters
    ----------
    message
        What needs it and the ``pip install "admittance[EXTRA]"`` line.
    extra
        Name of the extra (``"robots"``, ``"report"``), if known.
    """

    def __init__(self, message: str, extra: str | None = None) -> None:
        super().__init__(message)
        self.extra = extra


class CompilerUnavailableError(MissingExtraError):
    """The exported C step function cannot be built on the fly: no C compiler (``$CC``, ``cc``,
    ``gcc``) was found, or it failed; the message says which, with the compiler's output.

    Parameters
    ----------
    message
        Why, and what to do (install a C compiler, set ``CC``, or use the Python runtime model).
    """

    def __init__(self, message: str) -> None:
        super().__init__(message, None)


class OutputError(AdmittanceError, OSError):
    """A result could not be written (no space left, permission denied, ...); nothing half-written remains."""
