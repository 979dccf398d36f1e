"""The accepted range of every number a user gives, each with the reason it is there.

Inside these ranges a design is computed in double precision without overflow
or underflow; outside them the input is refused with a message that names the
quantity, the range and why, instead of an ``OverflowError`` or a misleading
diagnosis (an inertia of ``1e308`` makes ``B3 = M^{-1}`` underflow, which then
looks like an uncontrollable mode).

* ``gamma`` in ``[GAMMA_MIN, GAMMA_MAX] = [1e-150, 1e150]``: (17) involves
  ``γ²`` and ``γ^{-2}``, which must be finite, normal doubles (``|log10 γ| <= 154``);
  ``1e150`` is also the bracket of the bisection for ``gamma_opt``. A large
  ``γ`` is a valid request: the central controller tends to the H2 one and
  ``Q`` to zero, and the Riccati equations (17) are solved with ``B1/γ`` so
  that they stay as accurate as at a small ``γ``.
* Physical parameters of the mechanical models, in SI units: ``inertia`` (its
  eigenvalues, for a matrix), ``noise`` and the weights in
  ``[PARAMETER_MIN, PARAMETER_MAX] = [1e-7, 1e6]``; ``damping`` and
  ``stiffness`` (entries, plant and desired model) of magnitude at most
  ``PARAMETER_MAX``, zero and small values included (they only add to ``A``):
  the plant is built from ``M^{-1} K``, ``M^{-1} B`` and ``M^{-1}`` and the
  Riccati and Hamiltonian tests decide the imaginary axis relative to the
  largest eigenvalue (``1e-10``); thirteen decades between parameters keep the
  products of (13), (17) well inside the range of doubles and the time scales
  of the loop within what those relative tests resolve.
* Inertia eigenvalues (plant and desired model) at least ``INERTIA_MIN = 1e-6``:
  below it (with the other parameters of order one) the feed-forward design
  (14) finds no gains that pass the exact passivity test. The tracking weights
  (position, velocity) at most ``WEIGHT_RATIO_MAX = 1e7`` times the smallest
  effort weight: the H2 gains grow with that ratio and the feed-forward must
  cancel them, beyond which the loop's realization rounds ``T_z2w2`` and the
  Theorem 2 residuals past what the exact tests resolve.
* Entries of a state-space model: magnitude at most ``ENTRY_MAX = 1e100``, so
  the products of three matrices formed by (13) and (17) (``C1'C1``,
  ``P B R^{-1} B' P``) stay finite.
* Problem size: estimated memory below what the machine has available
  (:func:`admittance.resources.check_fits`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .exceptions import InvalidInputError

__all__ = [
    "GAMMA_MIN",
    "GAMMA_MAX",
    "PARAMETER_MIN",
    "PARAMETER_MAX",
    "ENTRY_MAX",
    "INERTIA_MIN",
    "WEIGHT_RATIO_MAX",
    "check_gamma",
    "check_gamma_margin",
    "check_parameter",
    "check_inertia",
    "check_weight_ratio",
    "check_entries",
]

#: Smallest accepted gamma: ``γ^{-2}`` must be a finite double.
GAMMA_MIN = 1e-150
#: Largest accepted gamma: ``γ²`` must be a finite double; also the bisection's bracket.
GAMMA_MAX = 1e150
#: Smallest nonzero magnitude of a physical parameter [SI units]; a sensor noise of 1e-7 (a fine encoder)
#: still designs, at 1e-8 the filter Riccati equation of (17) is singular (paper's joint).
PARAMETER_MIN = 1e-7
#: Largest magnitude of a physical parameter [SI units].
PARAMETER_MAX = 1e6
#: Smallest eigenvalue of an inertia (plant or desired model) [SI units]: ``M^{-1}`` puts ``1/inertia`` into ``A``,
#: and below 1e-6 (with the other parameters of order one) the feed-forward design (14) can no longer certify
#: passivity: measured on the paper's joint, 1e-6 designs (gap 1e-12), 5e-7 and 2e-7 find no gains passing the
#: exact test.
INERTIA_MIN = 1e-6
#: Largest ratio of a tracking weight (position or velocity) to the smallest effort weight: the H2 gains (13)
#: grow like that ratio, the feed-forward gains of (14) cancel them, and the loop's realization then rounds
#: ``T_z2w2`` and the Theorem 2 residuals beyond what the exact tests resolve. Measured on the paper's joint
#: (position weight 1000): effort weight 3e-5 (ratio 3.3e7) designs, 1e-5 (1e8) fails the Theorem 2 check and
#: 1e-6 (1e9) finds no exactly passive feed-forward; effort weight 1e-6 designs with position weight 10 or 1.
WEIGHT_RATIO_MAX = 1e7
#: Largest magnitude of a state-space entry.
ENTRY_MAX = 1e100


def check_gamma(value: Any, name: str = "gamma") -> float:
    """``value`` as a float in ``[GAMMA_MIN, GAMMA_MAX]``, or a clear :class:`InvalidInputError`.

    Parameters
    ----------
    value
        The requested bound (a number; ``"optimal"`` is handled by the callers).
    name
        Its name in the message (``"--gamma"``, ``"robust.gamma"``).

    Returns
    -------
    float

    Examples
    --------
    >>> check_gamma(1e6)
    1000000.0
    """
    if isinstance(value, bool):
        raise InvalidInputError(f'{name} must be a positive number or "optimal"; found {value!r}')
    try:
        g = float(value)
    except (TypeError, ValueError, OverflowError):
        raise InvalidInputError(f'{name} must be a positive number or "optimal"; found {value!r}') from None
    if not (math.isfinite(g) and g > 0):
        raise InvalidInputError(f'{name} must be a positive finite number or "optimal"; found {value!r}')
    if not GAMMA_MIN <= g <= GAMMA_MAX:
        why = ("beyond it the design is the H2 one to working precision: use 1e150 for that limit"
               if g > GAMMA_MAX else "no plant in range has gamma_opt that small")
        raise InvalidInputError(
            f"{name} = {g:.6g} is outside the accepted range [{GAMMA_MIN:.0e}, {GAMMA_MAX:.0e}] "
            f"(gamma² and 1/gamma² must be finite doubles; {why})"
        )
    return g


def check_gamma_margin(value: Any, name: str = "gamma_margin") -> float:
    """The relative margin above ``gamma_opt`` for ``gamma = "optimal"``: a positive number at most 1e6.

    Zero is refused: at ``gamma_opt`` itself the central controller degenerates
    (``I - γ^{-2} P2 P1`` or ``P1`` become singular), so some margin is needed.

    Parameters
    ----------
    value
        The margin.
    name
        Its name in the message (``"--gamma-margin"``, ``"robust.gamma_margin"``).

    Returns
    -------
    float

    Examples
    --------
    >>> check_gamma_margin(0.01)
    0.01
    """
    if isinstance(value, bool):
        raise InvalidInputError(f"{name} must be a positive number; found {value!r}")
    try:
        m = float(value)
    except (TypeError, ValueError, OverflowError):
        raise InvalidInputError(f"{name} must be a positive number; found {value!r}") from None
    if not (math.isfinite(m) and 0 < m <= 1e6):
        raise InvalidInputError(
            f"{name} must be a positive number (at most 1e6; at gamma_opt itself, margin 0, the central "
            f"controller degenerates); found {value!r}"
        )
    return m


def check_parameter(name: str, value: float, *, small_ok: bool = False) -> float:
    """A physical parameter of magnitude in ``[PARAMETER_MIN, PARAMETER_MAX]``.

    Parameters
    ----------
    name
        Its name in the message.
    value
        The value (already checked to be finite, and positive where required).
    small_ok
        Accept any magnitude below ``PARAMETER_MAX``, zero included (damping, stiffness).

    Returns
    -------
    float

    Examples
    --------
    >>> check_parameter("damping", 0.0, small_ok=True)
    0.0
    """
    v = float(value)
    if small_ok and abs(v) <= PARAMETER_MAX:
        return v
    if not PARAMETER_MIN <= abs(v) <= PARAMETER_MAX:
        raise InvalidInputError(
            f"{name} = {v:.6g} is outside the accepted range: "
            + (f"magnitude at most {PARAMETER_MAX:.0e}" if small_ok else f"[{PARAMETER_MIN:.0e}, {PARAMETER_MAX:.0e}]")
            + " (SI units); rescale the model (units of "
            "time, angle or torque) or give it as a state-space model"
        )
    return v


def check_inertia(name: str, value: float) -> float:
    """An inertia eigenvalue in ``[INERTIA_MIN, PARAMETER_MAX]``, or a clear :class:`InvalidInputError`.

    Parameters
    ----------
    name
        Its name in the message.
    value
        The eigenvalue (positive).

    Returns
    -------
    float

    Examples
    --------
    >>> check_inertia("inertia", 1e-6)
    1e-06
    """
    v = check_parameter(name, value)
    if v < INERTIA_MIN:
        raise InvalidInputError(
            f"{name} = {v:.6g} is outside the accepted range [{INERTIA_MIN:.0e}, {PARAMETER_MAX:.0e}] (SI units): "
            "1/inertia enters the state matrix, and below it the feed-forward design (14) cannot certify passivity "
            "in double precision; rescale the model (units of time, angle or torque)"
        )
    return v


def check_weight_ratio(position: NDArray[np.float64], velocity: NDArray[np.float64],
                       effort: NDArray[np.float64]) -> None:
    """Refuse tracking weights more than :data:`WEIGHT_RATIO_MAX` times the smallest effort weight.

    Parameters
    ----------
    position, velocity, effort
        The per-joint weights of ``z1`` (9), positive.

    Examples
    --------
    >>> check_weight_ratio(np.array([1000.0]), np.array([10.0]), np.array([1e-4]))
    """
    track = max(float(np.max(position)), float(np.max(velocity)))
    low = float(np.min(effort))
    if track > WEIGHT_RATIO_MAX * low:
        raise InvalidInputError(
            f"effort weight = {low:.6g} is too small next to the tracking weight {track:.6g} (ratio "
            f"{track / low:.2g} > {WEIGHT_RATIO_MAX:.0e}): the H2 gains (13) grow with that ratio and the "
            "feed-forward (14) must cancel them, so the loop's realization rounds T_z2w2 beyond what its exact "
            "passivity and Theorem 2 tests resolve in double precision; raise the effort weight or lower the "
            "position and velocity weights"
        )


def check_entries(name: str, M: NDArray[np.float64]) -> None:
    """Refuse a matrix with an entry of magnitude above :data:`ENTRY_MAX`.

    Parameters
    ----------
    name
        The matrix's name in the message.
    M
        The matrix (finite).
    """
    if M.size and float(np.abs(M).max()) > ENTRY_MAX:
        i, j = np.unravel_index(np.argmax(np.abs(M)), M.shape)
        raise InvalidInputError(
            f"{name}[{i}, {j}] = {M[i, j]:.6g} is outside the accepted range (magnitude at most "
            f"{ENTRY_MAX:.0e}, so that the products formed by the Riccati equations stay finite); "
            "rescale the model"
        )
