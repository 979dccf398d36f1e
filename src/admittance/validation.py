"""Input validation: one helper per kind of value, each raising :class:`~admittance.exceptions.InvalidInputError`.

Every public function validates its arguments at the boundary with these
helpers, so that one kind of value is checked by one rule everywhere and the
message names the argument, what was expected and what was found:

* :func:`real_array` — an array of real numbers (complex data is refused: the method is
  for real systems, and a cast would drop the imaginary parts silently);
* :func:`as_matrix` — a finite real matrix of a given shape;
* :func:`finite_number`, :func:`positive_number`, :func:`nonnegative_number` — scalars;
* :func:`check_gamma` — the H-infinity bound, and :func:`check_gamma_margin` — the relative
  margin above ``gamma_opt`` (defined with the accepted ranges in :mod:`admittance.limits`);
* :func:`relative_tolerance` — a relative tolerance in a stated range;
* :func:`rate_value` — a sampling rate [Hz] (positive, finite);
* :func:`positive_numbers` — one positive number or a list of them (per-joint limits);
* :func:`below_nyquist` — a signal frequency the sampling rate can represent.

``name`` is what the user wrote: a keyword (``"gamma"``), a configuration key
(``"robust.gamma"``) or a command-line flag (``"--gamma"``). The configuration
reader turns the error into a :class:`~admittance.exceptions.ConfigError` for that key.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .exceptions import InvalidInputError
from .limits import check_gamma, check_gamma_margin

__all__ = ["real_array", "as_matrix", "finite_number", "positive_number", "nonnegative_number", "check_gamma",
           "check_gamma_margin", "relative_tolerance", "rate_value", "positive_numbers", "below_nyquist"]

Matrix = NDArray[np.float64]


def real_array(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """``value`` as a float array (any shape), refusing complex data.

    A complex array whose imaginary parts are all exactly zero is real data and is
    accepted; anything else complex is refused, since casting it to float would drop the
    imaginary parts (NumPy only warns) and every result would belong to another system.

    Parameters
    ----------
    name : str
        The array's name, for messages.
    value : array_like
        The data.

    Returns
    -------
    ndarray
        A float array.

    Raises
    ------
    InvalidInputError
        If ``value`` has a nonzero imaginary part or is not numeric.

    Examples
    --------
    >>> real_array("A", [[1.0, 2.0 + 0j]]).dtype
    dtype('float64')
    """
    try:
        arr = np.asarray(value)
        if np.iscomplexobj(arr):
            bad = np.argwhere(arr.imag != 0)  # nan counts as nonzero
            if bad.size:
                k = tuple(int(i) for i in bad[0])
                where = f"{name}[{', '.join(map(str, k))}]" if k else name
                raise InvalidInputError(
                    f"{name} has complex entries ({where} = {complex(arr[k])}); complex state-space data are "
                    "not supported: the method is for real systems (a complex realization would be made real "
                    "by dropping its imaginary parts)")
            arr = arr.real
        return np.array(arr, dtype=float)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, InvalidInputError):
            raise
        raise InvalidInputError(f"{name} must be a real matrix of numbers: {exc}") from None


def as_matrix(name: str, value: ArrayLike, shape: tuple[int | None, int | None]) -> Matrix:
    """Return ``value`` as a finite 2-D float array of the given shape.

    ``None`` in ``shape`` accepts any size along that axis. A scalar or 1-D
    input is accepted only where it is unambiguous (a 1x1 matrix from a scalar).

    Parameters
    ----------
    name : str
        The matrix's name, for messages.
    value : array_like
        The matrix.
    shape : tuple of (int or None)
        Expected ``(rows, columns)``; ``None`` accepts any size.

    Returns
    -------
    ndarray
        A new float array.

    Raises
    ------
    InvalidInputError
        Naming the matrix, the expected and the found shape, or the first
        non-finite entry.

    Examples
    --------
    >>> as_matrix("F", [[1.0, 2.0]], (1, 2)).shape
    (1, 2)
    """
    arr = real_array(name, value)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        # A flat list is a row if a single row is expected, a column if a single column is.
        if shape[0] == 1:
            arr = arr.reshape(1, -1)
        elif shape[1] == 1:
            arr = arr.reshape(-1, 1)
        else:
            raise InvalidInputError(
                f"{name} must be a 2-D matrix (a list of rows); found a flat list of length {arr.size}"
            )
    elif arr.ndim != 2:
        raise InvalidInputError(f"{name} must be a 2-D matrix; found an array with {arr.ndim} dimensions")
    expected = tuple("any" if s is None else s for s in shape)
    if any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        raise InvalidInputError(
            f"{name} has the wrong shape: expected ({expected[0]}, {expected[1]}) but found {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        i, j = np.argwhere(~np.isfinite(arr))[0]
        raise InvalidInputError(f"{name}[{i}, {j}] is {arr[i, j]}; every entry must be finite")
    return arr


def _float(name: str, value: Any, what: str) -> float:
    if isinstance(value, (bool, np.bool_)):  # True is 1.0 to float(), never a number the user meant
        raise InvalidInputError(f"{name} must be {what}; found {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be {what}; found {value!r}") from None


def finite_number(name: str, value: Any) -> float:
    """``value`` as a finite float.

    Parameters
    ----------
    name : str
        The argument's name, for messages.
    value : Any
        The value.

    Returns
    -------
    float
        The value.

    Raises
    ------
    InvalidInputError
        If it is not a number or not finite.
    """
    v = _float(name, value, "a number")
    if not math.isfinite(v):
        raise InvalidInputError(f"{name} must be finite; found {value!r}")
    return v


def positive_number(name: str, value: Any) -> float:
    """``value`` as a positive finite float.

    Parameters
    ----------
    name : str
        The argument's name, for messages.
    value : Any
        The value.

    Returns
    -------
    float
        The value.

    Raises
    ------
    InvalidInputError
        If it is not a number, not finite or not positive.

    Examples
    --------
    >>> positive_number("noise", 0.01)
    0.01
    """
    v = _float(name, value, "a number")
    if not math.isfinite(v) or v <= 0:
        raise InvalidInputError(f"{name} must be positive and finite; found {value!r}")
    return v


def nonnegative_number(name: str, value: Any) -> float:
    """``value`` as a finite float ``>= 0``.

    Parameters
    ----------
    name : str
        The argument's name, for messages.
    value : Any
        The value.

    Returns
    -------
    float
        The value.

    Raises
    ------
    InvalidInputError
        If it is not a number, not finite or negative.
    """
    v = _float(name, value, "a number")
    if not math.isfinite(v) or v < 0:
        raise InvalidInputError(f"{name} must be a number >= 0; found {value!r}")
    return v


def relative_tolerance(name: str, value: Any, lo: float, hi: float, why: str = "") -> float:
    """A relative tolerance in ``[lo, hi]``.

    Parameters
    ----------
    name : str
        The argument's name, for messages.
    value : Any
        The tolerance.
    lo, hi : float
        The accepted range.
    why : str
        Why the range is what it is, appended to the message (e.g. ``"below 1e-12 the test itself is not
        that accurate"``).

    Returns
    -------
    float
        The tolerance.

    Raises
    ------
    InvalidInputError
        If it is not a number in the range.
    """
    what = f"a number in [{lo:g}, {hi:g}]"
    v = _float(name, value, what)
    if not lo <= v <= hi:
        reason = f" ({why})" if why else ""
        raise InvalidInputError(f"{name} must be {what}{reason}; found {value!r}")
    return v


def rate_value(name: str, value: Any) -> float:
    """A sampling rate [Hz]: positive and finite.

    Parameters
    ----------
    name : str
        The argument's name, for messages.
    value : Any
        The rate.

    Returns
    -------
    float
        The rate.

    Raises
    ------
    InvalidInputError
        If it is not a positive finite number.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidInputError(f"{name} must be a positive number of Hz; found {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise InvalidInputError(f"{name} must be a positive number of Hz; found {value!r}")
    return v


def positive_numbers(name: str, value: Any) -> tuple[float, ...]:
    """One positive finite number, or a non-empty list of them (e.g. one limit per joint).

    Parameters
    ----------
    name : str
        The argument's name, for messages.
    value : Any
        A number or a list of numbers.

    Returns
    -------
    tuple of float
        The numbers (one element for a single number).

    Raises
    ------
    InvalidInputError
        If it is not a number or a non-empty list of positive finite numbers.

    Examples
    --------
    >>> positive_numbers("guard.torque_limit", [87, 12.5])
    (87.0, 12.5)
    """
    items = list(value) if isinstance(value, (list, tuple, np.ndarray)) else [value]
    if not items:
        raise InvalidInputError(f"{name} must be a positive number or a non-empty list of them; found {value!r}")
    out = []
    for i, v in enumerate(items):
        label = name if len(items) == 1 and not isinstance(value, (list, tuple, np.ndarray)) else f"{name}[{i}]"
        if isinstance(v, (bool, np.bool_)):
            raise InvalidInputError(f"{label} must be a positive number; found {v!r}")
        out.append(positive_number(label, v))
    return tuple(out)


def below_nyquist(name: str, frequency: float, rate: float, rate_name: str = "rate") -> float:
    """A frequency [Hz] of a sampled signal: below half the sampling rate (Nyquist), else refused.

    A sinusoid at or above ``rate / 2`` is aliased by the sampling: the controller would see
    another frequency than the one asked for (``1e6`` Hz sampled at 1 kHz is a constant).

    Parameters
    ----------
    name : str
        The frequency's name, for messages (``"scenario.force_frequency"``).
    frequency : float
        The frequency [Hz] (finite, >= 0).
    rate : float
        The sampling rate [Hz] (positive).
    rate_name : str
        The rate's name, for messages.

    Returns
    -------
    float
        The frequency.

    Raises
    ------
    InvalidInputError
        If ``frequency >= rate / 2``.

    Examples
    --------
    >>> below_nyquist("force_frequency", 0.5, 1000.0)
    0.5
    """
    f, r = float(frequency), float(rate)
    if f >= r / 2:
        raise InvalidInputError(
            f"{name} = {f:g} Hz is at or above the Nyquist frequency {r / 2:g} Hz of {rate_name} = {r:g} Hz: the "
            "sampled signal would alias to another frequency; give a frequency below rate / 2 (or raise the rate)")
    return f
