"""Cartesian (task-space) admittance at a frame of a multi-joint robot (issue 13).

The robot, linearized about a pose ``q0`` (:mod:`admittance.robots.linearize`),
is ``M dq'' + D dq' + K dq = u + d + J_s' w2`` with ``J_s`` the rows of the
frame's Jacobian ``J(q0)`` on the selected axes (any subset of
``x, y, z, rx, ry, rz``; world axes at the frame origin). The interaction
``w2`` is the wrench on those axes, measured by the force sensor; it enters
through ``J_s'``. The passivity output is the frame's twist on the same axes,
``z2 = J_s dq'`` (10), power-conjugate to ``w2``.

The desired model is a mass-damper-spring per axis (or coupled matrices),
``M_d p_d'' + B_d p_d' + K_d p_d = w2``, with its own state
``x_d = [p_d; p_d']`` (``2 n_a`` states, ``y_d = Cdd x_d = p_d'``), so (9) is
used in its generalized form ``z1 = C1 x - C1d x_d + D13 u``:

    z1 = [ Wp (J_s dq  - p_d ) ]
         [ Wv (J_s dq' - p_d') ]
         [ Wnp N' dq           ]
         [ Wnv N' dq'          ]
         [ Wu u                ]

**Null space.** When the arm has more joints than selected axes (a 7-joint arm
and a translational admittance, a planar 3-link arm and the ``x, z`` axes), the
columns of ``N`` (an orthonormal basis of the null space of ``J_s``) are joint
motions that do not move the frame on the selected axes: the human's wrench
cannot drive them and the desired model says nothing about them. The design
treats them as a joint-space spring-damper towards the design pose: the rows
``Wnp N' dq`` and ``Wnv N' dq'`` penalize null-space displacement and
velocity, so the H2 controller (13) holds the redundant joints at the pose
(otherwise a null-space mode without gravity stiffness is an unobservable pole
at ``s = 0`` and Assumption 3 (i) fails). The null space is evaluated at
``q0``; away from the pose the nonlinear simulation
(:mod:`admittance.robots.simulate`) shows how much it drifts. The guarantees
(stability, passivity of the Cartesian admittance ``w2 -> J_s dq'``) are
checked on the closed loop built, as for every design.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .defaults import DEFAULT_EFFORT_WEIGHT, DEFAULT_GAMMA, DEFAULT_POSITION_WEIGHT, DEFAULT_VELOCITY_WEIGHT
from .exceptions import InvalidInputError
from .limits import check_entries, check_parameter
from .problem import AdmittanceProblem, DesiredAdmittance, GeneralizedPlant
from .validation import as_matrix

__all__ = ["AXES", "axis_selection", "null_space_basis", "cartesian_problem", "mechanical_matrix"]

Matrix = NDArray[np.float64]

#: The six Cartesian axes, in the order of the rows of a LOCAL_WORLD_ALIGNED Jacobian ``[v; omega]``.
AXES = ("x", "y", "z", "rx", "ry", "rz")
#: Relative singular value of ``J_s`` below which the pose counts as singular for the selected axes.
SINGULAR_TOL = 1e-6


def axis_selection(axes: list[str] | tuple[str, ...]) -> Matrix:
    """Selection matrix ``S`` (``n_a x 6``) of the named axes, in the order given.

    Parameters
    ----------
    axes
        Names from :data:`AXES`, each at most once.

    Returns
    -------
    (n_a, 6) array

    Examples
    --------
    >>> axis_selection(["x", "z"]).tolist()
    [[1.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]]
    """
    axes = list(axes)
    if not axes:
        raise InvalidInputError(f"plant.axes is empty: select at least one of {', '.join(AXES)}")
    bad = [a for a in axes if a not in AXES]
    if bad:
        raise InvalidInputError(f"plant.axes: unknown axis {bad[0]!r}; the axes are {', '.join(AXES)}")
    if len(set(axes)) != len(axes):
        raise InvalidInputError(f"plant.axes lists an axis twice: {axes}")
    return np.eye(6)[[AXES.index(a) for a in axes]]


def null_space_basis(Js: Matrix) -> Matrix:
    """Orthonormal basis ``N`` (``k x (k - n_a)``) of the null space of the selected Jacobian ``J_s``.

    Parameters
    ----------
    Js
        ``(n_a, k)`` Jacobian rows of the selected axes.

    Returns
    -------
    (k, k - n_a) array

    Raises
    ------
    InvalidInputError
        ``J_s`` has more rows than columns or is singular at the pose (the frame
        cannot move along some selected axis).
    """
    na, k = Js.shape
    if na > k:
        raise InvalidInputError(
            f"{na} axes are selected but the robot has {k} joints: the frame cannot move independently along all "
            "of them; select at most as many axes as joints")
    _, s, Vt = np.linalg.svd(Js)
    scale = max(float(s.max()), np.finfo(float).tiny)
    if s.min() <= SINGULAR_TOL * scale:
        raise InvalidInputError(
            f"the frame's Jacobian on the selected axes is singular at the pose (relative singular value "
            f"{s.min() / scale:.2g}): the frame cannot move along some selected axis; choose another pose or fewer axes")
    return Vt[na:].T


def mechanical_matrix(name: str, value: ArrayLike, k: int, *, positive: bool) -> Matrix:
    """A ``k x k`` mechanical matrix from a number, a list of ``k`` numbers (diagonal) or a matrix.

    Parameters
    ----------
    name
        For messages (``"desired.inertia"``).
    value
        The data.
    k
        Size.
    positive
        Require symmetric positive definite (else symmetric positive semidefinite).

    Returns
    -------
    (k, k) array
    """
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(k, float(arr))
    if arr.ndim == 1:
        if arr.size != k:
            raise InvalidInputError(f"{name} must be a number, a list of {k} numbers or a {k} x {k} matrix; found {arr.size} numbers")
        arr = np.diag(arr)
    M = as_matrix(name, arr, (k, k))
    if not np.allclose(M, M.T, rtol=0.0, atol=1e-12 * max(1.0, float(np.abs(M).max()))):
        raise InvalidInputError(f"{name} must be symmetric")
    check_entries(name, M)
    eig = np.linalg.eigvalsh((M + M.T) / 2)
    tol = 1e-12 * max(1.0, float(np.abs(eig).max()))
    if positive and eig.min() <= tol:
        raise InvalidInputError(f"{name} must be positive definite; its smallest eigenvalue is {eig.min():.6g}")
    if not positive and eig.min() < -tol:
        raise InvalidInputError(f"{name} must be positive semidefinite; its smallest eigenvalue is {eig.min():.6g}")
    for v in eig:  # the shared range of physical parameters (admittance.limits)
        check_parameter(name, v, small_ok=not positive)
    return (M + M.T) / 2


def _weights(name: str, value: ArrayLike, k: int) -> Matrix:
    arr = np.broadcast_to(np.atleast_1d(np.asarray(value, dtype=float)), (k,)) if np.size(value) in (1, k) else None
    if arr is None:
        raise InvalidInputError(f"{name} must be a number or a list of {k} numbers; found {np.size(value)}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise InvalidInputError(f"{name} must be positive and finite; found {np.asarray(value).tolist()}")
    for v in arr:
        check_parameter(name, v)
    return np.diag(arr.astype(float))


def cartesian_problem(
    inertia: ArrayLike,
    damping: ArrayLike,
    stiffness: ArrayLike,
    jacobian: ArrayLike,
    axes: list[str] | tuple[str, ...],
    desired_inertia: ArrayLike,
    desired_damping: ArrayLike,
    desired_stiffness: ArrayLike,
    *,
    noise: ArrayLike = 0.001,
    position_weight: ArrayLike = DEFAULT_POSITION_WEIGHT,
    velocity_weight: ArrayLike = DEFAULT_VELOCITY_WEIGHT,
    effort_weight: ArrayLike = DEFAULT_EFFORT_WEIGHT,
    null_position_weight: ArrayLike = 100.0,
    null_velocity_weight: ArrayLike = 10.0,
    effort_reference: str = "auto",
    gamma: float | str = DEFAULT_GAMMA,
    description: str = "",
) -> AdmittanceProblem:
    """The design problem of a Cartesian admittance at a frame (module docstring).

    Parameters
    ----------
    inertia, damping, stiffness
        The robot's ``M(q0)``, joint damping ``D`` and gravity stiffness
        ``K = dg/dq(q0)`` (``k x k``).
    jacobian
        The frame's Jacobian ``J(q0)`` (``6 x k``, rows ``x, y, z, rx, ry, rz``).
    axes
        Selected axes (:data:`AXES`), the order of ``w2``, ``z2`` and ``p_d``.
    desired_inertia, desired_damping, desired_stiffness
        ``M_d`` (positive definite), ``B_d``, ``K_d`` (positive semidefinite;
        zero stiffness is a free-drive axis) per axis: a number, a list, or an
        ``n_a x n_a`` matrix [kg, N·s/m, N/m; kg·m², N·m·s/rad, N·m/rad on rotations].
    noise
        Joint-encoder noise scale per joint [rad], ``D31``.
    position_weight, velocity_weight
        Weights of the frame's displacement [1/m] and twist [s/m] errors, per axis.
    effort_weight
        Weight of the joint torques [1/(N·m)], per joint.
    null_position_weight, null_velocity_weight
        Weights of the null-space displacement [1/rad] and velocity [s/rad]
        (one per null-space direction, or a number); unused without redundancy.
    effort_reference
        ``"absolute"``: the effort row is ``Wu u``. ``"holding"``: ``Wu (u - K J_s^+ p_d)``,
        the effort beyond the static torque that holds the frame at the desired
        displacement in the posture ``J_s^+ p_d`` (no null-space motion), which
        keeps ``||T_z1w2||`` finite for free-drive axes (zero desired stiffness,
        :mod:`admittance.freedrive`; the steady-state condition holds with
        ``X = [J_s^+ W_p; 0]``, ``U = K J_s^+ W_p``). ``"auto"`` (default):
        ``"holding"`` when the desired model has a free axis, else ``"absolute"``.
    gamma
        H-infinity bound of the robustification, or ``"optimal"``.
    description
        Free text for reports.

    Returns
    -------
    AdmittanceProblem
        With ``metadata["cartesian"]`` holding ``jacobian`` (``J_s``), ``axes``
        and ``null_basis`` (``N``).
    """
    M = mechanical_matrix("plant inertia", inertia, np.shape(inertia)[0], positive=True)
    k = M.shape[0]
    Dm = as_matrix("plant damping", damping, (k, k))
    Km = as_matrix("plant stiffness", stiffness, (k, k))
    J = as_matrix("jacobian", jacobian, (6, k))
    S = axis_selection(axes)
    Js = S @ J
    na = Js.shape[0]
    N = null_space_basis(Js)
    nn = N.shape[1]
    Md = mechanical_matrix("desired.inertia", desired_inertia, na, positive=True)
    Bd = mechanical_matrix("desired.damping", desired_damping, na, positive=False)
    Kd = mechanical_matrix("desired.stiffness", desired_stiffness, na, positive=False)
    Wp = _weights("weights.position", position_weight, na)
    Wv = _weights("weights.velocity", velocity_weight, na)
    Wu = _weights("weights.effort", effort_weight, k)
    noise_m = _weights("plant.noise", noise, k)
    Wnp = _weights("weights.null_position", null_position_weight, nn) if nn else np.zeros((0, 0))
    Wnv = _weights("weights.null_velocity", null_velocity_weight, nn) if nn else np.zeros((0, 0))

    Minv = np.linalg.inv(M)
    Z, I = np.zeros((k, k)), np.eye(k)
    A = np.block([[Z, I], [-Minv @ Km, -Minv @ Dm]])
    Bf = np.vstack([Z, Minv])
    Zak, Zn = np.zeros((na, k)), np.zeros((nn, k))
    C1 = np.block([
        [Wp @ Js, Zak],
        [Zak, Wv @ Js],
        [Wnp @ N.T, Zn],
        [Zn, Wnv @ N.T],
        [Z, Z],
    ])
    D13 = np.vstack([np.zeros((2 * na + 2 * nn, k)), Wu])
    plant = GeneralizedPlant(
        A=A, B1=np.hstack([Bf, np.zeros((2 * k, k))]), B2=Bf @ Js.T, B3=Bf, C1=C1, D13=D13,
        C3=np.hstack([I, Z]), D31=np.hstack([Z, noise_m]), Cd=np.hstack([Zak, Js]),
    )
    Mdinv = np.linalg.inv(Md)
    Za, Ia = np.zeros((na, na)), np.eye(na)
    desired = DesiredAdmittance(
        Ad=np.block([[Za, Ia], [-Mdinv @ Kd, -Mdinv @ Bd]]), Bd=np.vstack([Za, Mdinv]), Cd=np.hstack([Za, Ia]))
    if effort_reference not in ("auto", "absolute", "holding"):
        raise InvalidInputError(f'effort_reference must be "auto", "absolute" or "holding"; found {effort_reference!r}')
    if effort_reference == "auto":
        free = np.linalg.matrix_rank(Kd, tol=1e-12 * max(1.0, float(np.abs(Kd).max()))) < na
        effort_reference = "holding" if free else "absolute"
    holding = Wu @ Km @ np.linalg.pinv(Js) if effort_reference == "holding" else np.zeros((k, na))
    C1d = np.block([
        [Wp, Za],
        [Za, Wv],
        [np.zeros((2 * nn, 2 * na))],
        [holding, np.zeros((k, na))],
    ])
    cartesian = {"jacobian": Js, "axes": tuple(axes), "null_basis": N, "desired_inertia": Md,
                 "desired_damping": Bd, "desired_stiffness": Kd, "effort_reference": effort_reference}
    return AdmittanceProblem(plant=plant, desired=desired, gamma=gamma, description=description,
                             metadata={"cartesian": cartesian}, C1d=C1d)
