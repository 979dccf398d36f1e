"""Builders of design problems: from physical parameters (joints) or from a state-space model.

:func:`joint_problem` and :func:`joints_problem` build the generalized plant (6),
(9), (10) and the desired admittance (7) of one or ``k`` robot joints
``M q'' + B q' + K q = u + d + tau`` from inertia, damping and stiffness;
:func:`state_space_problem` takes the matrices of (6), (7), (9), (10)
directly, and :func:`problem_from_statespace` a :class:`control.StateSpace`
with named signals. The problem types are in :mod:`admittance.problem`, which
re-exports these builders.
"""

from __future__ import annotations

import difflib
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .defaults import (
    DEFAULT_EFFORT_WEIGHT,
    DEFAULT_GAMMA,
    DEFAULT_NOISE,
    DEFAULT_POSITION_WEIGHT,
    DEFAULT_VELOCITY_WEIGHT,
)
from .exceptions import InvalidInputError
from .limits import check_inertia, check_parameter, check_weight_ratio
from .problem import AdmittanceProblem, DesiredAdmittance, GeneralizedPlant
from .validation import as_matrix, finite_number, positive_number

__all__ = ["joint_problem", "joints_problem", "planar_payload_terms", "state_space_problem", "problem_from_statespace"]

Matrix = NDArray[np.float64]


def _spd(name: str, value: ArrayLike, k: int | None = None) -> Matrix:
    """A symmetric positive definite matrix (a scalar is a 1x1 matrix)."""
    M = as_matrix(name, value, (k, k))
    if M.shape[0] != M.shape[1]:
        raise InvalidInputError(f"{name} must be square: found {M.shape}")
    _symmetric(name, M)
    eig = np.linalg.eigvalsh(M)
    if eig.min() > 0:  # positive: its range first (1e-300 is positive, but out of range)
        for which, e in (("smallest", eig.min()), ("largest", eig.max())):
            check_inertia(f"{name} ({which} eigenvalue)" if M.shape[0] > 1 else name, e)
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
    noise: ArrayLike = DEFAULT_NOISE,
    position_weight: ArrayLike = DEFAULT_POSITION_WEIGHT,
    velocity_weight: ArrayLike = DEFAULT_VELOCITY_WEIGHT,
    effort_weight: ArrayLike = DEFAULT_EFFORT_WEIGHT,
    gamma: float | str = DEFAULT_GAMMA,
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
        check = positive_number if positive else finite_number
        for i, v in enumerate(arr):
            label = name if k == 1 else f"{name}[{i}]"
            check(label, v)
            check_parameter(label, v)
        return arr

    noise_v = per_joint("noise", noise, True)
    wp = per_joint("position weight", position_weight, True)
    wv = per_joint("velocity weight", velocity_weight, True)
    wu = per_joint("effort weight", effort_weight, True)
    check_weight_ratio(wp, wv, wu)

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
    # C1d None: the default C1d = C1, set by AdmittanceProblem.__post_init__.
    return AdmittanceProblem(plant=plant, desired=desired, gamma=gamma, description=description,
                             metadata={"mechanics": mechanics}, C1d=C1d)  # type: ignore[arg-type]


def joint_problem(
    inertia: float,
    damping: float,
    stiffness: float,
    desired_inertia: float,
    desired_damping: float,
    desired_stiffness: float,
    noise: float = DEFAULT_NOISE,
    position_weight: float = DEFAULT_POSITION_WEIGHT,
    velocity_weight: float = DEFAULT_VELOCITY_WEIGHT,
    effort_weight: float = DEFAULT_EFFORT_WEIGHT,
    gamma: float | str = DEFAULT_GAMMA,
    description: str = "",
    effort_reference: str = "auto",
) -> AdmittanceProblem:
    """Problem for one robot joint ``m θ'' + b θ' + k θ = u + d + τ``, ``y = θ + noise·n`` (2), (3).

    Physical parameters must be finite; ``inertia``, ``desired_inertia``,
    ``noise`` and the weights must be positive. Stiffness may be negative (an
    unstable, inverted load) for the plant; Assumption 2 checks the desired model.
    ``desired_stiffness = 0`` is a free-drive (mass-damper) model; ``effort_reference`` as in
    :func:`joints_problem`.

    Parameters
    ----------
    inertia, damping, stiffness : float
        ``m``, ``b`` and ``k`` of the joint [SI units].
    desired_inertia, desired_damping, desired_stiffness : float
        ``(m_d, b_d, k_d)`` of the desired model ``m_d θ_d'' + b_d θ_d' + k_d θ_d = τ`` (7).
    noise : float
        Standard deviation scale of the angle sensor noise.
    position_weight, velocity_weight, effort_weight : float
        Weights of ``z1`` (9).
    gamma : float or str
        H-infinity bound of the robustification, or ``"optimal"``.
    description : str
        Free text for reports.
    effort_reference : str
        What the effort row of ``z1`` penalises (see :func:`joints_problem`).

    Returns
    -------
    AdmittanceProblem

    Examples
    --------
    >>> p = joint_problem(1.2, 7.232, 10.0, 0.24, 1.4464, 2.0)
    >>> p.plant.A.round(4).tolist()
    [[0.0, 1.0], [-8.3333, -6.0267]]
    """
    params = {
        "inertia": positive_number("inertia", inertia),
        "damping": finite_number("damping", damping),
        "stiffness": finite_number("stiffness", stiffness),
        "desired_inertia": positive_number("desired inertia", desired_inertia),
        "desired_damping": finite_number("desired damping", desired_damping),
        "desired_stiffness": finite_number("desired stiffness", desired_stiffness),
    }
    return joints_problem(
        **params,
        noise=positive_number("noise", noise),
        position_weight=positive_number("position weight", position_weight),
        velocity_weight=positive_number("velocity weight", velocity_weight),
        effort_weight=positive_number("effort weight", effort_weight),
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
    gamma: float | str = DEFAULT_GAMMA,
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
    # The dataclasses check and convert their array-like fields in __post_init__ (validation.as_matrix).
    plant = GeneralizedPlant(A=A, B1=B1, B2=B2, B3=B3, C1=C1, D13=D13, C3=C3, D31=D31, Cd=Cd)  # type: ignore[arg-type]
    Ad_m = as_matrix("Ad", Ad, (None, None))
    if Cdd is None:
        if Ad_m.shape[0] != plant.n:
            raise InvalidInputError(
                f"the desired model has {Ad_m.shape[0]} states and the plant {plant.n}: give its output "
                f"matrix Cdd ({plant.q2}, {Ad_m.shape[0]}) (y_d = Cdd x_d) and the tracking weight C1d")
        Cdd = plant.Cd
    desired = DesiredAdmittance(Ad=Ad_m, Bd=Bd, Cd=Cdd)  # type: ignore[arg-type]
    return AdmittanceProblem(plant=plant, desired=desired, gamma=gamma, description=description,
                             C1d=C1d)  # type: ignore[arg-type]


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
    gamma: float | str = DEFAULT_GAMMA,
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


def planar_payload_terms(lever: NDArray[np.float64], pose: NDArray[np.float64], gravity: float
                         ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Inertia ``J' J`` and gravity stiffness ``K_g`` per kilogram of a point mass at the tool of a planar arm.

    The tool is at ``p(q) = sum_i l_i [sin phi_i, -cos phi_i]`` with ``phi_i = q_1 + ... + q_i``
    (angles from hanging down), so the potential of a unit mass is ``V = -g sum_i l_i cos phi_i`` and
    ``K_g = d^2 V / dq^2 = g sum_i l_i cos(phi_i) a_i a_i'`` with ``a_i[j] = 1`` for ``j <= i``. For one
    joint: ``l^2`` and ``g l cos(pose)``.

    Parameters
    ----------
    lever
        Link lengths [m], one per joint.
    pose
        Joint angles [rad], one per joint.
    gravity
        Gravitational acceleration [m/s^2].

    Examples
    --------
    >>> J, K = planar_payload_terms(np.array([0.3]), np.array([0.0]), 9.81)
    >>> round(float(J[0, 0]), 6), round(float(K[0, 0]), 6)
    (0.09, 2.943)
    """
    import math

    k = lever.size
    phi = np.cumsum(pose)
    J = np.zeros((2, k))
    Kg = np.zeros((k, k))
    for i in range(k):
        a = (np.arange(k) <= i).astype(float)
        J += lever[i] * np.outer([math.cos(phi[i]), math.sin(phi[i])], a)
        Kg += gravity * lever[i] * math.cos(phi[i]) * np.outer(a, a)
    return J.T @ J, Kg
