"""Plain state-space data and conversion to and from python-control.

Numerical kernels work on ``(A, B, C, D)`` NumPy arrays; the public API
accepts and returns :class:`control.StateSpace`. python-control is imported
only when a conversion needs it, so that ``import admittance`` and the CLI's
``--help`` stay fast.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from .exceptions import InvalidInputError

__all__ = ["SS", "ss_data", "to_statespace", "hold_matrices"]

Matrix = NDArray[np.float64]


class SS(NamedTuple):
    """A continuous-time realization ``C (sI - A)^{-1} B + D`` as four arrays."""

    A: Matrix
    B: Matrix
    C: Matrix
    D: Matrix

    @property
    def shape(self) -> tuple[int, int]:
        """``(outputs, inputs)``."""
        return self.D.shape

    @property
    def nstates(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    def __call__(self, s: complex) -> NDArray[np.complex128]:
        """Frequency response at the complex point ``s``."""
        n = self.A.shape[0]
        if n == 0:
            return self.D.astype(complex)
        return self.C @ np.linalg.solve(s * np.eye(n) - self.A, self.B) + self.D


def ss_data(G: Any, name: str = "G") -> SS:
    """Realization of ``G`` as float arrays.

    Parameters
    ----------
    G
        A :class:`control.StateSpace`, anything :func:`control.ss` converts
        (a transfer function, ...), an :class:`SS` or an ``(A, B, C, D)`` tuple.
    name
        Used in error messages.

    Raises
    ------
    InvalidInputError
        If ``G`` is discrete-time, has inconsistent shapes or non-finite entries.
    """
    if isinstance(G, SS):
        A, B, C, D = G
    elif isinstance(G, tuple) and len(G) == 4:
        A, B, C, D = G
    else:
        dt = getattr(G, "dt", 0)
        if dt not in (0, None):
            raise InvalidInputError(f"{name} must be a continuous-time system; found dt = {dt}")
        if not all(hasattr(G, k) for k in "ABCD"):
            import control  # deferred: python-control is slow to import

            try:
                G = control.ss(G)
            except Exception as exc:  # python-control raises many kinds here
                raise InvalidInputError(f"{name} cannot be converted to a state-space system: {exc}") from None
        A, B, C, D = G.A, G.B, G.C, G.D
    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C, D))
    n = A.shape[0] if A.size else 0
    if n == 0:
        A = np.zeros((0, 0))
        B = np.zeros((0, D.shape[1]))
        C = np.zeros((D.shape[0], 0))
    if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n or D.shape != (C.shape[0], B.shape[1]):
        raise InvalidInputError(
            f"{name} has inconsistent shapes: A {A.shape}, B {B.shape}, C {C.shape}, D {D.shape}"
        )
    for k, M in zip("ABCD", (A, B, C, D)):
        if not np.all(np.isfinite(M)):
            raise InvalidInputError(f"{name}.{k} has non-finite entries")
    return SS(A, B, C, D)


def to_statespace(G: SS, inputs: list[str] | None = None, outputs: list[str] | None = None,
                  states: list[str] | None = None, name: str | None = None) -> Any:
    """Return ``G`` as a :class:`control.StateSpace` with optional signal names."""
    import control  # deferred: python-control is slow to import

    kwargs: dict[str, Any] = {}
    if inputs is not None:
        kwargs["inputs"] = inputs
    if outputs is not None:
        kwargs["outputs"] = outputs
    if states is not None:
        kwargs["states"] = states
    if name is not None:
        kwargs["name"] = name
    return control.StateSpace(G.A, G.B, G.C, G.D, **kwargs)




def hold_matrices(A: Matrix, B: Matrix, h: float) -> tuple[Matrix, Matrix, Matrix]:
    """``Φ = e^{Ah}``, ``Γ0 = ∫ e^{A(h-s)} B ds`` and ``Γ1 = ∫ e^{A(h-s)} B (s/h) ds`` over ``[0, h]``.

    The state after one step of length ``h`` under an input that ramps linearly from
    ``v0`` to ``v1`` is ``Φ x + Γ0 v0 + Γ1 (v1 - v0)``; with ``v1 = v0`` it is a zero-order hold.
    One matrix exponential of the system augmented with the ramp's integrator chain.
    """
    import scipy.linalg as sla  # deferred: keeps `import admittance` light

    n, m = B.shape
    M = np.zeros((n + 2 * m, n + 2 * m))
    M[:n, :n], M[:n, n : n + m], M[n : n + m, n + m :] = A, B, np.eye(m) / h
    E = sla.expm(M * h)
    return E[:n, :n], E[:n, n : n + m], E[:n, n + m :]
