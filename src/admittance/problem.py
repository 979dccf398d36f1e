"""Problem model: the generalized plant (6), (9), (10) and the desired admittance (7).

The paper (Xu, Chen, Tan, Zou, *Robust Admittance Control with Complementary
Passivity*) writes the controlled system as

.. math::

    \\dot x = A x + B_1 w_1 + B_2 w_2 + B_3 u, \\qquad y = C_3 x + D_{31} w_1   \\quad (6)

    \\dot x_d = A_d x_d + B_d w_2, \\qquad y_d = C_d x_d                      \\quad (7)

    z_1 = C_1 (x - x_d) + D_{13} u \\quad (9), \\qquad z_2 = C_d x \\quad (10)

with ``w1`` the unknown disturbance and noise, ``w2`` the measured interaction
force, ``u`` the control input, ``y`` the measurement, ``z1`` the tracking and
effort output and ``z2`` the output that must be passive with ``w2``.

**Generalisation of (9) and (7).** The paper's ``x_d`` lives in the plant's
coordinates. Here the desired model may have its own state (``n_d`` states, e.g. a
Cartesian mass-damper of the tool driven by the wrench, or a desired model
without the plant's actuator states), so

.. math::

    z_1 = C_1 x - C_{1d} x_d + D_{13} u \\quad (9'), \\qquad y_d = C_{dd} x_d \\quad (7')

with ``C1d`` (``q3 x n_d``) on :class:`AdmittanceProblem` and ``Cdd`` the desired
model's own output matrix (``DesiredAdmittance.Cd``, also available as
``DesiredAdmittance.Cdd``). The defaults ``C1d = C1`` and ``Cdd = Cd`` (with
``n_d = n``) are the paper's (9), (7): every problem written for the paper is
unchanged. Everything downstream (15), (11), (14), Theorem 2 uses ``C1d`` and
``Cdd``; nothing assumes ``x`` and ``x_d`` share coordinates.

This module holds the matrices (math names, as in the paper); the builders
that make them from physical parameters (descriptive names) are in
:mod:`admittance.builders`. Shapes are checked once, here, with messages that
name the matrix and its expected shape.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .defaults import DEFAULT_GAMMA
from .exceptions import InvalidInputError
from .limits import check_entries, check_gamma
from .validation import as_matrix

__all__ = [
    "GeneralizedPlant",
    "DesiredAdmittance",
    "AdmittanceProblem",
]

Matrix = NDArray[np.float64]


def _freeze(arr: Matrix) -> Matrix:
    arr = np.array(arr, dtype=float)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class GeneralizedPlant:
    """The generalized plant of equations (6), (9) and (10).

    Parameters
    ----------
    A : (n, n) array
        State matrix.
    B1 : (n, q1) array
        Input matrix of the unknown disturbance and noise ``w1``.
    B2 : (n, q2) array
        Input matrix of the measured interaction force ``w2``.
    B3 : (n, m) array
        Input matrix of the control input ``u``.
    C1 : (q3, n) array
        Tracking weight on the plant state in ``z1 = C1 x - C1d x_d + D13 u`` (9').
    D13 : (q3, m) array
        Control-effort weight in ``z1``.
    C3 : (p, n) array
        Measurement matrix, ``y = C3 x + D31 w1``.
    D31 : (p, q1) array
        Noise feed-through of the measurement.
    Cd : (q2, n) array
        Passivity output ``z2 = Cd x`` (10); square with ``w2``.

    Notes
    -----
    The paper's example has ``z1`` without a direct ``w1`` term (``D11 = 0``)
    and ``y`` without a ``u`` term (``D33 = 0``); the model keeps that structure.
    """

    A: Matrix
    B1: Matrix
    B2: Matrix
    B3: Matrix
    C1: Matrix
    D13: Matrix
    C3: Matrix
    D31: Matrix
    Cd: Matrix

    def __post_init__(self) -> None:
        A = as_matrix("A", self.A, (None, None))
        n = A.shape[0]
        if A.shape != (n, n):
            raise InvalidInputError(f"A must be square: expected ({n}, {n}) but found {A.shape}")
        if n == 0:
            raise InvalidInputError("A is empty: the plant needs at least one state")
        B1 = as_matrix("B1", self.B1, (n, None))
        B2 = as_matrix("B2", self.B2, (n, None))
        B3 = as_matrix("B3", self.B3, (n, None))
        C1 = as_matrix("C1", self.C1, (None, n))
        D13 = as_matrix("D13", self.D13, (C1.shape[0], B3.shape[1]))
        C3 = as_matrix("C3", self.C3, (None, n))
        D31 = as_matrix("D31", self.D31, (C3.shape[0], B1.shape[1]))
        Cd = as_matrix("Cd", self.Cd, (B2.shape[1], n))
        for name, mat in (("B1", B1), ("B2", B2), ("B3", B3), ("C1", C1), ("C3", C3)):
            if 0 in mat.shape:
                raise InvalidInputError(f"{name} is empty (shape {mat.shape}); every channel needs a signal")
        for name, mat in dict(A=A, B1=B1, B2=B2, B3=B3, C1=C1, D13=D13, C3=C3, D31=D31, Cd=Cd).items():
            check_entries(name, mat)
            object.__setattr__(self, name, _freeze(mat))

    @property
    def n(self) -> int:
        """Number of plant states."""
        return int(self.A.shape[0])

    @property
    def m(self) -> int:
        """Number of control inputs ``u``."""
        return int(self.B3.shape[1])

    @property
    def p(self) -> int:
        """Number of measurements ``y``."""
        return int(self.C3.shape[0])

    @property
    def q1(self) -> int:
        """Number of disturbance inputs ``w1``."""
        return int(self.B1.shape[1])

    @property
    def q2(self) -> int:
        """Number of interaction inputs ``w2`` (and of passivity outputs ``z2``)."""
        return int(self.B2.shape[1])

    @property
    def q3(self) -> int:
        """Number of performance outputs ``z1``."""
        return int(self.C1.shape[0])

    @property
    def R1(self) -> Matrix:
        """``R1 = D13' D13``, which must be positive definite."""
        return self.D13.T @ self.D13

    @property
    def R3(self) -> Matrix:
        """``R3 = D31 D31'``, which must be positive definite."""
        return self.D31 @ self.D31.T

    def matrices(self) -> dict[str, Matrix]:
        """The plant's matrices by their paper names, in the paper's order."""
        return {k: getattr(self, k) for k in ("A", "B1", "B2", "B3", "C1", "D13", "C3", "D31", "Cd")}


@dataclass(frozen=True)
class DesiredAdmittance:
    """The desired admittance model (7): ``x_d' = Ad x_d + Bd w2``, ``y_d = Cd x_d``.

    Parameters
    ----------
    Ad : (n_d, n_d) array
        Must be Hurwitz (Assumption 2).
    Bd : (n_d, q2) array
        Input matrix of the interaction force.
    Cd : (q2, n_d) array
        The desired model's own output map ``y_d = Cd x_d`` (called ``Cdd`` in
        (7') to tell it from the plant's ``Cd``; the passivity of ``w2 -> y_d``
        is Assumption 2). It equals the plant's ``Cd`` when ``x_d`` lives in the
        plant's coordinates, as in the paper.
    """

    Ad: Matrix
    Bd: Matrix
    Cd: Matrix

    def __post_init__(self) -> None:
        Ad = as_matrix("Ad", self.Ad, (None, None))
        n = Ad.shape[0]
        if Ad.shape != (n, n):
            raise InvalidInputError(f"Ad must be square: expected ({n}, {n}) but found {Ad.shape}")
        Bd = as_matrix("Bd", self.Bd, (n, None))
        Cd = as_matrix("Cd", self.Cd, (Bd.shape[1], n))
        for name, mat in dict(Ad=Ad, Bd=Bd, Cd=Cd).items():
            check_entries(name, mat)
            object.__setattr__(self, name, _freeze(mat))

    @property
    def nd(self) -> int:
        """Number of desired-model states ``n_d``."""
        return int(self.Ad.shape[0])

    @property
    def Cdd(self) -> Matrix:
        """``Cdd = Cd``: the desired model's output matrix of (7')."""
        return self.Cd

    def matrices(self) -> dict[str, Matrix]:
        """The model's matrices by their paper names."""
        return {"Ad": self.Ad, "Bd": self.Bd, "Cd": self.Cd}


@dataclass(frozen=True)
class AdmittanceProblem:
    """A complete design problem: generalized plant, desired admittance and design options.

    Parameters
    ----------
    plant
        The generalized plant (6), (9), (10).
    desired
        The desired admittance (7'), on ``n_d`` states of its own.
    gamma
        H-infinity bound for the robustification controller, or ``"optimal"``.
    description
        Free text shown in reports.
    metadata
        Builder-specific data (see the attribute).
    C1d : (q3, n_d) array, optional
        Tracking weight on the desired state in ``z1 = C1 x - C1d x_d + D13 u``
        (9'). Default ``C1``, the paper's ``C1 (x - x_d)``, which needs
        ``n_d = n``.
    """

    plant: GeneralizedPlant
    desired: DesiredAdmittance
    gamma: float | str = DEFAULT_GAMMA
    description: str = ""
    metadata: dict[str, Any] = field(default_factory=dict, compare=False)
    """Builder-specific data; the mechanical builders store ``"mechanics"``: the
    joint matrices ``inertia``, ``damping``, ``stiffness`` and their desired
    counterparts, used by the time-domain simulation."""
    # ``None`` (the default C1d = C1) is replaced by the array in __post_init__: never None afterwards.
    C1d: Matrix = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        n, q2, q3 = self.plant.n, self.plant.q2, self.plant.q3
        nd = self.desired.nd
        if self.desired.Bd.shape[1] != q2:
            raise InvalidInputError(
                f"Bd has the wrong shape: expected ({nd}, {q2}) (one column per interaction force) but "
                f"found {self.desired.Bd.shape}"
            )
        if self.C1d is None:
            if nd != n:
                raise InvalidInputError(
                    f"the desired model has {nd} states and the plant {n}: z1 = C1 x - C1d x_d + D13 u (9') "
                    f"needs the tracking weight C1d ({q3}, {nd}) on x_d; pass C1d (the default C1d = C1 "
                    "holds only when x_d lives in the plant's coordinates)"
                )
            C1d = self.plant.C1
        else:
            C1d = as_matrix("C1d", self.C1d, (q3, nd))
        object.__setattr__(self, "C1d", _freeze(C1d))
        g = self.gamma
        if isinstance(g, str):
            if g != "optimal":
                raise InvalidInputError(f'gamma must be a positive number or "optimal"; found {g!r}')
        else:
            object.__setattr__(self, "gamma", check_gamma(g))

    @property
    def nd(self) -> int:
        """Number of desired-model states ``n_d``."""
        return self.desired.nd

    @property
    def Cdd(self) -> Matrix:
        """The desired model's output matrix ``Cdd`` of (7')."""
        return self.desired.Cd

    @property
    def shared_coordinates(self) -> bool:
        """Whether ``x_d`` lives in the plant's coordinates exactly as in the paper.

        True when ``n_d = n``, ``C1d = C1`` and ``Cdd = Cd`` (to rounding), so
        that ``z1 = C1 (x - x_d) + D13 u`` (9) and ``y_d = Cd x_d`` (7) as printed.
        """
        P = self.plant
        if self.nd != P.n:
            return False

        def same(X: Matrix, Y: Matrix) -> bool:
            return bool(np.allclose(X, Y, rtol=1e-12, atol=1e-12 * max(1.0, float(np.abs(Y).max(initial=0.0)))))

        return same(self.C1d, P.C1) and same(self.desired.Cd, P.Cd)
