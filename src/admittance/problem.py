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

This module holds the matrices (math names, as in the paper) and the builders
that make them from physical parameters (descriptive names). Shapes are checked
once, here, with messages that name the matrix and its expected shape.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .exceptions import InvalidInputError
from .limits import check_entries, check_gamma, check_parameter

__all__ = [
    "GeneralizedPlant",
    "DesiredAdmittance",
    "AdmittanceProblem",
    "joint_problem",
    "joints_problem",
    "state_space_problem",
    "problem_from_statespace",
]

Matrix = NDArray[np.float64]


def as_matrix(name: str, value: ArrayLike, shape: tuple[int | None, int | None]) -> Matrix:
    """Return ``value`` as a finite 2-D float array of the given shape.

    ``None`` in ``shape`` accepts any size along that axis. A scalar or 1-D
    input is accepted only where it is unambiguous (a 1x1 matrix from a scalar).

    Raises
    ------
    InvalidInputError
        Naming the matrix, the expected and the found shape, or the first
        non-finite entry.
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a real matrix of numbers: {exc}") from None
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
        return self.A.shape[0]

    @property
    def m(self) -> int:
        """Number of control inputs ``u``."""
        return self.B3.shape[1]

    @property
    def p(self) -> int:
        """Number of measurements ``y``."""
        return self.C3.shape[0]

    @property
    def q1(self) -> int:
        """Number of disturbance inputs ``w1``."""
        return self.B1.shape[1]

    @property
    def q2(self) -> int:
        """Number of interaction inputs ``w2`` (and of passivity outputs ``z2``)."""
        return self.B2.shape[1]

    @property
    def q3(self) -> int:
        """Number of performance outputs ``z1``."""
        return self.C1.shape[0]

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
        return self.Ad.shape[0]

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
    gamma: float | str = "optimal"
    description: str = ""
    metadata: dict[str, Any] = field(default_factory=dict, compare=False)
    """Builder-specific data; the mechanical builders store ``"mechanics"``: the
    joint matrices ``inertia``, ``damping``, ``stiffness`` and their desired
    counterparts, used by the time-domain simulation."""
    C1d: Matrix | None = None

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


def _positive(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a number; found {value!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise InvalidInputError(f"{name} must be positive and finite; found {value!r}")
    return v


def _finite(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a number; found {value!r}") from None
    if not np.isfinite(v):
        raise InvalidInputError(f"{name} must be finite; found {value!r}")
    return v


def _spd(name: str, value: ArrayLike, k: int | None = None) -> Matrix:
    """A symmetric positive definite matrix (a scalar is a 1x1 matrix)."""
    M = as_matrix(name, value, (k, k))
    if M.shape[0] != M.shape[1]:
        raise InvalidInputError(f"{name} must be square: found {M.shape}")
    _symmetric(name, M)
    eig = np.linalg.eigvalsh(M)
    if eig.min() > 0:  # positive: its range first (1e-300 is positive, but out of range)
        for which, e in (("smallest", eig.min()), ("largest", eig.max())):
            check_parameter(f"{name} ({which} eigenvalue)" if M.shape[0] > 1 else name, e)
    if eig.min() <= 1e-12 * max(1.0, abs(eig).max()):
        raise InvalidInputError(
            f"{name} must be positive definite; its smallest eigenvalue is {eig.min():.6g}"
        )
    return M


def _bounded(name: str, M: Matrix) -> Matrix:
    """Damping or stiffness: every entry of magnitude at most :data:`~admittance.limits.PARAMETER_MAX`."""
    i, j = np.unravel_index(np.argmax(np.abs(M)), M.shape)
    check_parameter(name if M.size == 1 else f"{name}[{i}, {j}]", M[i, j], small_ok=True)
    return M


def _symmetric(name: str, M: Matrix) -> Matrix:
    scale = max(1.0, float(np.abs(M).max()))
    if not np.allclose(M, M.T, rtol=0.0, atol=1e-12 * scale):
        i, j = np.unravel_index(np.argmax(np.abs(M - M.T)), M.shape)
        raise InvalidInputError(
            f"{name} must be symmetric; {name}[{i}, {j}] = {M[i, j]:.6g} but {name}[{j}, {i}] = {M[j, i]:.6g}"
        )
    return M


def _second_order(Mm: Matrix, Bm: Matrix, Km: Matrix) -> tuple[Matrix, Matrix]:
    """State-space ``(A, B)`` of ``M q'' + B q' + K q = f`` with state ``[q; q']``."""
    k = Mm.shape[0]
    Minv = np.linalg.inv(Mm)
    A = np.block([[np.zeros((k, k)), np.eye(k)], [-Minv @ Km, -Minv @ Bm]])
    B = np.vstack([np.zeros((k, k)), Minv])
    return A, B


def joints_problem(
    inertia: ArrayLike,
    damping: ArrayLike,
    stiffness: ArrayLike,
    desired_inertia: ArrayLike,
    desired_damping: ArrayLike,
    desired_stiffness: ArrayLike,
    noise: ArrayLike = 0.01,
    position_weight: ArrayLike = 1000.0,
    velocity_weight: ArrayLike = 10.0,
    effort_weight: ArrayLike = 1.0,
    gamma: float | str = "optimal",
    description: str = "",
    effort_reference: str = "auto",
) -> AdmittanceProblem:
    """Problem for a ``k``-joint robot ``M q'' + B q' + K q = u + d + tau``.

    The state is ``x = [q; q']``, ``w1 = [d; n]`` (disturbance torques and
    angle-sensor noise), ``w2 = tau`` (interaction torques), ``y = q + noise * n``,
    ``z1 = [Wp (q - q_d); Wv (q' - q_d'); Wu u]`` and ``z2 = q'`` (Section IV,
    generalized to several joints).

    Parameters
    ----------
    inertia, damping, stiffness
        ``M`` (symmetric positive definite), ``B`` and ``K`` (symmetric), each a
        ``(k, k)`` matrix or a scalar for one joint.
    desired_inertia, desired_damping, desired_stiffness
        ``(M_d, B_d, K_d)`` of the desired model ``M_d q_d'' + B_d q_d' + K_d q_d = tau``.
    noise
        Standard deviation scale of the angle sensor noise per joint (scalar or length ``k``).
    position_weight, velocity_weight, effort_weight
        Per-joint weights of ``z1`` (scalar or length ``k``).
    gamma
        H-infinity bound of the robustification, or ``"optimal"``.
    description
        Free text for reports.
    effort_reference
        What the effort row of ``z1`` penalises: ``"absolute"``, ``Wu u`` (the paper's (9));
        ``"holding"``, ``Wu (u - K q_d)``, the effort beyond the static effort that holds the
        desired pose (a ``C1d`` term of (9'): ``z1 = C1 x - C1d x_d + D13 u`` with
        ``C1d = C1 + [0; 0; Wu K, 0]``), which keeps ``||T_z1w2||`` finite for a free-drive
        desired model (:mod:`admittance.freedrive`); ``"auto"`` (default): ``"holding"`` when the
        desired model has a free axis (``Ad`` singular: a zero desired stiffness), else ``"absolute"``.

    Returns
    -------
    AdmittanceProblem

    Examples
    --------
    >>> p = joints_problem(1.2, 7.232, 10.0, 0.24, 1.4464, 2.0)
    >>> p.plant.A.shape, p.plant.B1.shape, p.plant.C1.shape
    ((2, 2), (2, 2), (3, 2))
    """
    M = _spd("inertia", inertia)
    k = M.shape[0]
    Bm = _bounded("damping", _symmetric("damping", as_matrix("damping", damping, (k, k))))
    Km = _bounded("stiffness", _symmetric("stiffness", as_matrix("stiffness", stiffness, (k, k))))
    Md = _spd("desired inertia", desired_inertia, k)
    Bmd = _bounded("desired damping", _symmetric("desired damping", as_matrix("desired damping", desired_damping, (k, k))))
    Kmd = _bounded("desired stiffness",
                   _symmetric("desired stiffness", as_matrix("desired stiffness", desired_stiffness, (k, k))))

    def per_joint(name: str, value: ArrayLike, positive: bool) -> NDArray[np.float64]:
        arr = np.atleast_1d(np.array(value, dtype=float)) if not isinstance(value, str) else None
        if arr is None or arr.ndim != 1 or arr.size not in (1, k):
            raise InvalidInputError(f"{name} must be a number or a list of {k} numbers; found {value!r}")
        arr = np.broadcast_to(arr, (k,)).copy()
        check = _positive if positive else _finite
        for i, v in enumerate(arr):
            label = name if k == 1 else f"{name}[{i}]"
            check(label, v)
            check_parameter(label, v)
        return arr

    noise_v = per_joint("noise", noise, True)
    wp = per_joint("position weight", position_weight, True)
    wv = per_joint("velocity weight", velocity_weight, True)
    wu = per_joint("effort weight", effort_weight, True)

    A, Bf = _second_order(M, Bm, Km)
    Ad, Bd = _second_order(Md, Bmd, Kmd)
    if effort_reference not in ("auto", "absolute", "holding"):
        raise InvalidInputError(
            f'effort_reference must be "auto", "absolute" or "holding"; found {effort_reference!r}')
    if effort_reference == "auto":
        from .freedrive import free_directions

        effort_reference = "holding" if free_directions(Ad) else "absolute"
    Z = np.zeros((k, k))
    I = np.eye(k)
    plant = GeneralizedPlant(
        A=A,
        B1=np.hstack([Bf, np.zeros((2 * k, k))]),
        B2=Bf,
        B3=Bf,
        C1=np.block([[np.diag(wp), Z], [Z, np.diag(wv)], [Z, Z]]),
        D13=np.vstack([Z, Z, np.diag(wu)]),
        C3=np.hstack([I, Z]),
        D31=np.hstack([Z, np.diag(noise_v)]),
        Cd=np.hstack([Z, I]),
    )
    desired = DesiredAdmittance(Ad=Ad, Bd=Bd, Cd=np.hstack([Z, I]))
    C1d = None  # the paper's (9): C1d = C1
    if effort_reference == "holding":
        C1d = plant.C1 + np.block([[Z, Z], [Z, Z], [np.diag(wu) @ Km, Z]])
    mechanics = {
        "model": "joints",
        "inertia": M, "damping": Bm, "stiffness": Km,
        "desired_inertia": Md, "desired_damping": Bmd, "desired_stiffness": Kmd,
        "noise": noise_v, "effort_reference": effort_reference,
    }
    return AdmittanceProblem(plant=plant, desired=desired, gamma=gamma, description=description,
                             metadata={"mechanics": mechanics}, C1d=C1d)


def joint_problem(
    inertia: float,
    damping: float,
    stiffness: float,
    desired_inertia: float,
    desired_damping: float,
    desired_stiffness: float,
    noise: float = 0.01,
    position_weight: float = 1000.0,
    velocity_weight: float = 10.0,
    effort_weight: float = 1.0,
    gamma: float | str = "optimal",
    description: str = "",
    effort_reference: str = "auto",
) -> AdmittanceProblem:
    """Problem for one robot joint ``m θ'' + b θ' + k θ = u + d + τ``, ``y = θ + noise·n`` (2), (3).

    Physical parameters must be finite; ``inertia``, ``desired_inertia``,
    ``noise`` and the weights must be positive. Stiffness may be negative (an
    unstable, inverted load) for the plant; Assumption 2 checks the desired model.
    ``desired_stiffness = 0`` is a free-drive (mass-damper) model; ``effort_reference`` as in
    :func:`joints_problem`.

    Examples
    --------
    >>> p = joint_problem(1.2, 7.232, 10.0, 0.24, 1.4464, 2.0)
    >>> p.plant.A.round(4).tolist()
    [[0.0, 1.0], [-8.3333, -6.0267]]
    """
    params = {
        "inertia": _positive("inertia", inertia),
        "damping": _finite("damping", damping),
        "stiffness": _finite("stiffness", stiffness),
        "desired_inertia": _positive("desired inertia", desired_inertia),
        "desired_damping": _finite("desired damping", desired_damping),
        "desired_stiffness": _finite("desired stiffness", desired_stiffness),
    }
    return joints_problem(
        **params,
        noise=_positive("noise", noise),
        position_weight=_positive("position weight", position_weight),
        velocity_weight=_positive("velocity weight", velocity_weight),
        effort_weight=_positive("effort weight", effort_weight),
        gamma=gamma,
        description=description,
        effort_reference=effort_reference,
    )


def state_space_problem(
    A: ArrayLike,
    B1: ArrayLike,
    B2: ArrayLike,
    B3: ArrayLike,
    C1: ArrayLike,
    D13: ArrayLike,
    C3: ArrayLike,
    D31: ArrayLike,
    Cd: ArrayLike,
    Ad: ArrayLike,
    Bd: ArrayLike,
    gamma: float | str = "optimal",
    description: str = "",
    C1d: ArrayLike | None = None,
    Cdd: ArrayLike | None = None,
) -> AdmittanceProblem:
    """Problem from raw state-space matrices with the paper's names (6), (7), (9), (10).

    Parameters
    ----------
    A, B1, B2, B3, C1, D13, C3, D31, Cd
        The generalized plant (:class:`GeneralizedPlant`).
    Ad, Bd
        The desired model ``x_d' = Ad x_d + Bd w2`` (7), on ``n_d`` states.
    gamma, description
        As in :class:`AdmittanceProblem`.
    C1d : (q3, n_d) array, optional
        Weight on ``x_d`` in ``z1 = C1 x - C1d x_d + D13 u`` (9'); default ``C1``
        (needs ``n_d = n``).
    Cdd : (q2, n_d) array, optional
        Output of the desired model ``y_d = Cdd x_d`` (7'); default the plant's ``Cd``
        (needs ``n_d = n``).

    Examples
    --------
    >>> p = state_space_problem(A=[[-1.0]], B1=[[1.0, 0.0]], B2=[[1.0]], B3=[[1.0]],
    ...     C1=[[1.0], [0.0]], D13=[[0.0], [1.0]], C3=[[1.0]], D31=[[0.0, 0.1]], Cd=[[1.0]],
    ...     Ad=[[-2.0]], Bd=[[1.0]])
    >>> p.plant.n, p.plant.q1, p.plant.q3
    (1, 2, 2)
    """
    plant = GeneralizedPlant(A=A, B1=B1, B2=B2, B3=B3, C1=C1, D13=D13, C3=C3, D31=D31, Cd=Cd)
    Ad_m = as_matrix("Ad", Ad, (None, None))
    if Cdd is None:
        if Ad_m.shape[0] != plant.n:
            raise InvalidInputError(
                f"the desired model has {Ad_m.shape[0]} states and the plant {plant.n}: give its output "
                f"matrix Cdd ({plant.q2}, {Ad_m.shape[0]}) (y_d = Cdd x_d) and the tracking weight C1d")
        Cdd = plant.Cd
    desired = DesiredAdmittance(Ad=Ad_m, Bd=Bd, Cd=Cdd)
    return AdmittanceProblem(plant=plant, desired=desired, gamma=gamma, description=description, C1d=C1d)


def _indices(sys: Any, labels: Any, kind: str, group: str) -> list[int]:
    """Positions of the named signals (or integer indices) of a python-control system."""
    names = list(getattr(sys, f"{kind}_labels", []) or [])
    count = sys.ninputs if kind == "input" else sys.noutputs
    if isinstance(labels, (str, int)):
        labels = [labels]
    labels = list(labels)
    if not labels:
        raise InvalidInputError(f"the {group} group is empty: name at least one {kind}")
    out = []
    for lab in labels:
        if isinstance(lab, (int, np.integer)):
            if not 0 <= lab < count:
                raise InvalidInputError(f"{group}: {kind} index {lab} out of range (the system has {count} {kind}s)")
            out.append(int(lab))
        elif lab in names:
            out.append(names.index(lab))
        else:
            close = difflib.get_close_matches(str(lab), names, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f"; the {kind}s are {names}"
            raise InvalidInputError(f"{group}: no {kind} named {lab!r}{hint}")
    return out


def problem_from_statespace(
    plant: Any,
    desired: Any,
    *,
    disturbance: Any,
    interaction: Any,
    control: Any,
    performance: Any,
    measurement: Any,
    passivity: Any,
    unused: Any = (),
    gamma: float | str = "optimal",
    description: str = "",
    C1d: ArrayLike | None = None,
) -> AdmittanceProblem:
    """Problem from a :class:`control.StateSpace` plant with named input and output groups.

    Parameters
    ----------
    plant
        Continuous-time plant ``x' = A x + B [w1; w2; u]``, ``[z1; y; z2] = C x + D [w1; w2; u]``
        with its signals in any order; the groups below pick them by label (or index).
    desired
        The desired admittance (7') as a system from the interaction forces to ``y_d``
        (``Ad, Bd, Cdd``, no direct term). On the plant's state dimension and with
        the plant's ``Cd`` unless ``C1d`` is given.
    disturbance, interaction, control
        Input labels of ``w1``, ``w2`` and ``u``.
    performance, measurement, passivity
        Output labels of ``z1`` (rows ``C1``, ``D13``), ``y`` (``C3``, ``D31``) and ``z2`` (``Cd``).
    unused
        Labels of inputs or outputs to leave out on purpose. Every other signal
        must belong to a group: a forgotten signal is an error, not a silent drop.
    gamma, description
        As in :class:`AdmittanceProblem`.
    C1d : (q3, n_d) array, optional
        Weight on the desired state in ``z1 = C1 x - C1d x_d + D13 u`` (9'). When
        given, the desired model may have its own coordinates (any ``n_d``, its own
        output matrix); by default ``C1d = C1`` and the desired model must share
        the plant's coordinates.

    Raises
    ------
    InvalidInputError
        Unknown labels, a signal in no group (and not ``unused``), a discrete-time
        system, or a direct term the method does not allow (``z1`` from ``w1`` or ``w2``, ``y`` from ``w2`` or ``u``, any on ``z2``),
        named by its block.

    Examples
    --------
    >>> import control
    >>> from admittance.examples import paper
    >>> P = paper().plant
    >>> import numpy as np
    >>> B = np.hstack([P.B1, P.B2, P.B3])
    >>> C = np.vstack([P.C1, P.C3, P.Cd])
    >>> D = np.zeros((5, 4)); D[:3, 3:] = P.D13; D[3:4, :2] = P.D31
    >>> G = control.ss(P.A, B, C, D, inputs=["d", "n", "tau", "u"],
    ...                outputs=["e_pos", "e_vel", "effort", "theta_meas", "omega"])
    >>> Y = control.ss(paper().desired.Ad, paper().desired.Bd, P.Cd, 0)
    >>> p = problem_from_statespace(G, Y, disturbance=["d", "n"], interaction="tau", control="u",
    ...     performance=["e_pos", "e_vel", "effort"], measurement="theta_meas", passivity="omega")
    >>> bool(np.allclose(p.plant.D31, P.D31))
    True
    """
    from ._lti import ss_data

    G = ss_data(plant, "plant")
    if not hasattr(plant, "ninputs"):
        raise InvalidInputError("plant must be a control.StateSpace (or LTI) system with input and output labels")
    w1 = _indices(plant, disturbance, "input", "disturbance")
    w2 = _indices(plant, interaction, "input", "interaction")
    u = _indices(plant, control, "input", "control")
    z1 = _indices(plant, performance, "output", "performance")
    y = _indices(plant, measurement, "output", "measurement")
    z2 = _indices(plant, passivity, "output", "passivity")
    for a, b, kind in ((w1, w2, "disturbance/interaction"), (w1, u, "disturbance/control"), (w2, u, "interaction/control"),
                       (z1, y, "performance/measurement"), (z1, z2, "performance/passivity"), (y, z2, "measurement/passivity")):
        if set(a) & set(b):
            raise InvalidInputError(f"the {kind} groups share a signal; each signal belongs to one group")
    skip = [unused] if isinstance(unused, (str, int)) else list(unused)
    for kind, used, count in (("input", w1 + w2 + u, plant.ninputs), ("output", z1 + y + z2, plant.noutputs)):
        names = list(getattr(plant, f"{kind}_labels", []) or [str(i) for i in range(count)])
        ignored = {i for i, nm in enumerate(names) if nm in skip or i in skip}
        left = [names[i] for i in range(count) if i not in set(used) | ignored]
        if left:
            raise InvalidInputError(
                f"the plant's {kind}s {left} belong to no group; assign them to a group or pass "
                f"unused={left!r} to leave them out")
    A, B, C, D = G
    scale = max(1.0, float(np.abs(D).max()) if D.size else 1.0)
    for rows, cols, what in ((z1, w1, "z1 from w1 (D11)"), (z1, w2, "z1 from w2"), (y, w2, "y from w2"),
                             (y, u, "y from u (D33)"), (z2, w1 + w2 + u, "z2 (Cd x has no direct term)")):
        blk = D[np.ix_(rows, cols)]
        if blk.size and np.abs(blk).max() > 1e-12 * scale:
            raise InvalidInputError(f"the plant has a direct term {what} = {blk.tolist()}; the method (6), (9), (10) requires it to be zero")
    Yd = ss_data(desired, "desired")
    if Yd.D.size and np.abs(Yd.D).max() > 0:
        raise InvalidInputError("the desired admittance must be strictly proper: y_d = Cd x_d (7)")
    Cd = C[z2]
    if C1d is None and (Yd.C.shape != Cd.shape
                        or not np.allclose(Yd.C, Cd, rtol=1e-12, atol=1e-12 * max(1.0, float(np.abs(Cd).max())))):
        raise InvalidInputError(
            "the desired admittance's output matrix differs from the plant's passivity rows Cd: with the "
            "paper's z1 = C1 (x - x_d) + D13 u (9) x_d must live in the plant's coordinates; pass C1d "
            "(z1 = C1 x - C1d x_d + D13 u) for a desired model in coordinates of its own"
        )
    return state_space_problem(
        A=A, B1=B[:, w1], B2=B[:, w2], B3=B[:, u], C1=C[z1], D13=D[np.ix_(z1, u)], C3=C[y], D31=D[np.ix_(y, w1)],
        Cd=Cd, Ad=Yd.A, Bd=Yd.B, gamma=gamma, description=description, C1d=C1d, Cdd=Yd.C,
    )
