"""The one number and matrix validator of the configuration, on top of :mod:`admittance.validation`.

TOML has types, the library's validators take anything :func:`float` accepts: a configuration value
must *be* a number (a string ``"1.5"`` or a boolean is refused here), then the library's rule applies
(:func:`~admittance.validation.finite_number`). Every error is a
:class:`~admittance.exceptions.ConfigError` naming the key (``plant.A[0][1]``); :func:`keyed` turns
the library's :class:`~admittance.exceptions.InvalidInputError` into one.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Any, Iterator

from ..exceptions import ConfigError, InvalidInputError
from ..validation import finite_number

__all__ = ["keyed", "number", "integer", "matrix", "numbers", "strings", "choice"]


@contextmanager
def keyed(key: str | None, prefix: str = "") -> Iterator[None]:
    """Turn an :class:`~admittance.exceptions.InvalidInputError` raised inside into a :class:`ConfigError`.

    Parameters
    ----------
    key
        The key named by the error (``None``: the document as a whole).
    prefix
        Put before the library's message (``"scenario: "``, the file name).

    Examples
    --------
    >>> from admittance.validation import positive_number
    >>> try:
    ...     with keyed("plant.noise"):
    ...         positive_number("plant.noise", -1)
    ... except ConfigError as exc:
    ...     print(exc.key)
    plant.noise
    """
    try:
        yield
    except ConfigError:
        raise
    except InvalidInputError as exc:
        raise ConfigError(f"{prefix}{exc}", key) from None


def number(key: str, value: Any) -> float:
    """A TOML number (integer or float, not a boolean), finite.

    Parameters
    ----------
    key
        The key, for messages.
    value
        The value.

    Returns
    -------
    float

    Raises
    ------
    ConfigError
        Not a number, or not finite.

    Examples
    --------
    >>> number("plant.inertia", 1)
    1.0
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{key} must be a number; found {type(value).__name__} {value!r}", key)
    with keyed(key):
        return finite_number(key, value)


def integer(key: str, value: Any) -> int:
    """A TOML integer (not a boolean).

    Parameters
    ----------
    key
        The key, for messages.
    value
        The value.

    Returns
    -------
    int

    Raises
    ------
    ConfigError
        Anything else.
    """
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{key} must be an integer; found {value!r}", key)
    return value


def matrix(key: str, value: Any) -> list[list[float]]:
    """A matrix written as a list of rows of numbers, every row as long.

    Parameters
    ----------
    key
        The key, for messages (entries are named ``key[i][j]``).
    value
        The value.

    Returns
    -------
    list of list of float

    Raises
    ------
    ConfigError
        Not a list of rows, an entry that is not a finite number, or rows of different lengths.

    Examples
    --------
    >>> matrix("plant.A", [[0, 1], [-2, -3]])
    [[0.0, 1.0], [-2.0, -3.0]]
    """
    if not isinstance(value, list) or not value or not all(isinstance(r, list) for r in value):
        raise ConfigError(f"{key} must be a matrix written as a list of rows, e.g. [[1.0, 0.0]]", key)
    rows = [[number(f"{key}[{i}][{j}]", v) for j, v in enumerate(r)] for i, r in enumerate(value)]
    if len({len(r) for r in rows}) != 1:
        raise ConfigError(f"{key} has rows of different lengths: {[len(r) for r in rows]}", key)
    return rows


def numbers(key: str, value: Any) -> float | list[float] | list[list[float]]:
    """A number, a non-empty list of numbers or a matrix (list of rows), validated.

    Parameters
    ----------
    key
        The key, for messages.
    value
        The value.

    Returns
    -------
    float, list of float or list of list of float

    Examples
    --------
    >>> numbers("desired.stiffness", [0, 0, 200])
    [0.0, 0.0, 200.0]
    """
    if isinstance(value, list) and value and all(isinstance(r, list) for r in value):
        return matrix(key, value)
    if isinstance(value, list):
        if not value:
            raise ConfigError(f"{key} is an empty list", key)
        return [number(f"{key}[{i}]", v) for i, v in enumerate(value)]
    return number(key, value)


def strings(key: str, value: Any) -> list[str]:
    """A list of names.

    Parameters
    ----------
    key
        The key, for messages.
    value
        The value.

    Returns
    -------
    list of str
    """
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{key} must be a list of names, e.g. [\"x\", \"y\"]; found {value!r}", key)
    return list(value)


def choice(key: str, value: Any, options: tuple[str, ...]) -> str:
    """One of a few names.

    Parameters
    ----------
    key
        The key, for messages.
    value
        The value.
    options
        The valid names.

    Returns
    -------
    str

    Raises
    ------
    ConfigError
        Anything else.

    Examples
    --------
    >>> choice("weights.effort_reference", "holding", ("auto", "absolute", "holding"))
    'holding'
    """
    if not isinstance(value, str) or value not in options:
        names = ", ".join(f'"{o}"' for o in options[:-1]) + f' or "{options[-1]}"' if len(options) > 1 else f'"{options[0]}"'
        raise ConfigError(f"{key} must be {names}; found {value!r}", key)
    return value
