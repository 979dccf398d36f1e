"""The state-space layer: realizations, frequency response, stability, interconnection, discretization.

One module owns the state-space basics every other module uses:

* :class:`StateSpaceData` (``SS`` inside the package) — a continuous-time realization as four
  arrays; :func:`ss_data` and
  :func:`to_statespace` convert from and to python-control (imported only when a
  conversion needs it, so that ``import admittance`` and the CLI's ``--help`` stay
  fast; SciPy is deferred for the same reason);
* frequency response — :meth:`SS.__call__` at one complex point,
  :func:`frequency_response` on a batch of frequencies (one batched LU),
  :func:`output_resolvent` for the row family ``C (jwI - A)^{-1}``; the evaluators
  that are set up once and then evaluate many single frequencies (Schur,
  Hessenberg, the resolvent family of the feed-forward design) are in
  :mod:`admittance._response`;
* stability — one rule, scaled to the data (:data:`STABILITY_RTOL`,
  :func:`pole_margin`, :func:`unstable_pole`, :func:`is_stable`), three-way where the
  poles' rounding is known (:func:`stability_verdict`: stable, unstable, or undecided at
  this rounding, with :func:`eigenvalue_rounding` estimating it from the data);
* interconnection — :func:`subsystem` (inputs and outputs), :func:`restrict_states`
  (dropping states that are uncontrollable or unobservable by construction),
  :func:`difference` (parallel connection);
* discretization — :func:`discretize` (Tustin, zero-order hold), :func:`hold_matrices`
  (first-order hold), :class:`Sampled` (a controller already in discrete time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from .exceptions import InvalidInputError
from .tolerances import ROUNDING_VERDICT_FACTOR, STABILITY_RTOL
from .validation import real_array

__all__ = ["butterworth", "StateSpaceData", "SS", "ss_data", "to_statespace", "frequency_response", "output_resolvent",
           "STABILITY_RTOL", "pole_margin", "unstable_pole", "is_stable", "StabilityVerdict", "stability_verdict",
           "eigenvalue_rounding", "subsystem", "restrict_states", "difference",
           "Sampled", "discretize", "hold_matrices"]

Matrix = NDArray[np.floating[Any]]
_EPS = float(np.finfo(float).eps)


class StateSpaceData(NamedTuple):
    """A continuous-time realization ``C (sI - A)^{-1} B + D`` as four arrays.

    The type of the realizations the package returns (``Design.controller``, ``Design.admittance``,
    the closed-loop maps), public as :class:`admittance.StateSpaceData`: a named tuple
    ``(A, B, C, D)`` of float arrays, so ``A, B, C, D = G`` unpacks it; ``G(s)`` evaluates the
    transfer matrix at one complex point; :func:`to_statespace` converts it to a
    :class:`control.StateSpace` and :func:`ss_data` converts back. Inside the package it is
    called :data:`SS`.

    Attributes
    ----------
    A : (n, n) array
        State matrix.
    B : (n, m) array
        Input matrix.
    C : (p, n) array
        Output matrix.
    D : (p, m) array
        Feed-through.
    """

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

    def __call__(self, s: complex) -> NDArray[np.inexact[Any]]:
        """Frequency response at the complex point ``s`` (real for a real ``s`` and a system with states)."""
        n = self.A.shape[0]
        if n == 0:
            return self.D.astype(np.complex128)
        return self.C @ np.linalg.solve(s * np.eye(n) - self.A, self.B) + self.D


#: The short name of :class:`StateSpaceData` used inside the package (math names inside numerics).
SS = StateSpaceData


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
        If ``G`` is discrete-time, has complex data, inconsistent shapes or non-finite entries.
    """
    if isinstance(G, StateSpaceData):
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
    A, B, C, D = (np.atleast_2d(real_array(f"{name}.{k}", M)) for k, M in zip("ABCD", (A, B, C, D)))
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
        if not np.isfinite(M).all():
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


def frequency_response(G: SS, w: ArrayLike) -> NDArray[np.complex128]:
    """``G(jw)`` at the frequencies ``w`` [rad/s], an array ``(len(w), outputs, inputs)``.

    One batched LU of ``jwI - A``; ``w = inf`` gives ``D``. For many single
    evaluations of one system with a rounding estimate use :class:`FrequencyResponse`.

    Parameters
    ----------
    G : SS
        The realization.
    w : array_like
        Frequencies [rad/s] (``inf`` allowed).

    Returns
    -------
    ndarray
        Complex array of shape ``(len(w), outputs, inputs)``.

    Examples
    --------
    >>> import numpy as np
    >>> G = SS(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[0.0]]))
    >>> frequency_response(G, [0.0, 1.0, np.inf])[:, 0, 0]
    array([1. +0.j , 0.5-0.5j, 0. +0.j ])
    """
    A, B, C, D = G
    ws = np.asarray(w, dtype=float).ravel()
    n = A.shape[0]
    if n == 0:
        return np.broadcast_to(D.astype(np.complex128), (ws.size,) + D.shape).copy()
    fin = np.isfinite(ws)
    if fin.all():
        Mw = 1j * ws[:, None, None] * np.eye(n) - A
        X = np.linalg.solve(Mw, np.broadcast_to(B.astype(complex), (ws.size,) + B.shape))
        return np.asarray(C @ X + D, dtype=np.complex128)
    out = np.empty((ws.size,) + D.shape, dtype=complex)
    out[~fin] = D
    if fin.any():
        out[fin] = frequency_response(G, ws[fin])
    return out


def output_resolvent(A: Matrix, C: Matrix, w: float) -> NDArray[np.complex128]:
    """``C (jwI - A)^{-1}`` at one finite frequency ``w`` (a left solve: for a family of input matrices).

    Parameters
    ----------
    A : (n, n) array
        State matrix.
    C : (p, n) array
        Output matrix.
    w : float
        Frequency [rad/s].

    Returns
    -------
    ndarray
        Complex ``(p, n)`` array.
    """
    n = A.shape[0]
    return np.asarray(np.linalg.solve((1j * w * np.eye(n) - A).T, C.T).T, dtype=np.complex128)


def pole_margin(poles: NDArray[np.inexact[Any]], A: Matrix, rtol: float = STABILITY_RTOL) -> NDArray[np.float64]:
    """Per-pole threshold ``rtol |p| + 100 eps ||A||_1`` for "on the imaginary axis".

    Parameters
    ----------
    poles : array
        Eigenvalues of ``A``.
    A : (n, n) array
        The state matrix (its norm sets the rounding level of the eigenvalues).
    rtol : float
        Relative part of the threshold.

    Returns
    -------
    ndarray
        One threshold per pole.
    """
    return rtol * np.abs(poles) + 100 * _EPS * (float(np.abs(A).sum(axis=0).max()) if A.size else 0.0)


class StabilityVerdict(NamedTuple):
    """Outcome of :func:`stability_verdict`.

    Attributes
    ----------
    verdict
        ``"stable"``, ``"unstable"`` or ``"undecided"`` (some pole within its rounding level of the axis).
    pole
        The deciding pole (the unstable or undecided one with the largest real part); ``None`` if stable.
    threshold
        The distance from the axis below which that pole counts as undecided (``nan`` if stable).
    """

    verdict: str
    pole: complex | None
    threshold: float

    @property
    def stable(self) -> bool:
        """Whether every pole is safely in the open left half-plane."""
        return self.verdict == "stable"


def stability_verdict(A: Matrix, poles: NDArray[np.inexact[Any]] | None = None,
                      rounding: ArrayLike | None = None) -> StabilityVerdict:
    """The stability rule, three-way: stable, unstable, or undecided at this rounding.

    Each pole ``p`` gets a threshold ``t_p``: ``p`` is stable when ``Re p < -t_p``,
    unstable when ``Re p > t_p``, and undecided otherwise; ``A`` is stable when every pole
    is, unstable when one is. Without ``rounding`` the threshold is the package's margin
    :func:`pole_margin` (``STABILITY_RTOL |p| + 100 eps ||A||_1``), which makes poles
    that close to the axis not stable. With ``rounding`` (per pole, an estimate of the
    absolute error of ``Re p`` from the data, e.g. :func:`eigenvalue_rounding`) it is
    ``ROUNDING_VERDICT_FACTOR`` times that estimate, at least ``100 eps ||A||_1``: the
    rule the passivity verdicts use (a sign within a few rounding levels is not known).

    Parameters
    ----------
    A : (n, n) array
        The state matrix.
    poles : array, optional
        Its eigenvalues, if already computed.
    rounding : array_like, optional
        Per-pole rounding estimates (same order as ``poles``), or one number for all.

    Returns
    -------
    StabilityVerdict

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[-1e-11, 1.0], [-1.0, -1e-11]])
    >>> stability_verdict(A).verdict, stability_verdict(A, rounding=1e-15).verdict
    ('undecided', 'stable')
    >>> stability_verdict(A, rounding=1e-6).verdict
    'undecided'
    """
    A = np.asarray(A, dtype=float)
    if poles is None:
        poles = np.linalg.eigvals(A) if A.size else np.zeros(0, dtype=complex)
    poles = np.asarray(poles, dtype=complex)
    if poles.size == 0:
        return StabilityVerdict("stable", None, math.nan)
    if rounding is None:
        t = pole_margin(poles, A, STABILITY_RTOL)
    else:
        floor = 100 * _EPS * (float(np.abs(A).sum(axis=0).max()) if A.size else 0.0)
        r = np.broadcast_to(np.asarray(rounding, dtype=float), poles.shape)
        t = np.maximum(ROUNDING_VERDICT_FACTOR * np.where(np.isnan(r), np.inf, r), floor)
    unstable = poles.real > t
    undecided = ~unstable & (poles.real >= -t)
    for verdict, bad in (("unstable", unstable), ("undecided", undecided)):
        if np.any(bad):
            k = int(np.argmax(np.where(bad, poles.real, -np.inf)))
            return StabilityVerdict(verdict, complex(poles[k]), float(t[k]))
    return StabilityVerdict("stable", None, math.nan)


def eigenvalue_rounding(M: Matrix) -> tuple[NDArray[np.complex128], NDArray[np.float64]]:
    """Eigenvalues of ``M`` and an estimate of their absolute rounding errors, ``eps ||M_b||_F kappa_i``.

    ``M_b = D^{-1} M D`` is ``M`` balanced by a diagonal similarity (exact in binary
    arithmetic; an entrywise rounding of the data is invariant under it) and
    ``kappa_i = ||x_i|| ||y_i|| / |y_i^H x_i|`` the condition number of eigenvalue ``i``
    of ``M_b`` (right and left eigenvectors ``x_i``, ``y_i``): a perturbation of the data
    at the level of its own rounding moves eigenvalue ``i`` by about that much to first
    order. Near a multiple eigenvalue the computed ones split and their condition numbers
    grow like the inverse of the split, so the estimate stays of the size of the actual
    error (``sqrt(eps)`` for a 2x2 Jordan block), never below it by a large factor.

    Parameters
    ----------
    M : (n, n) array
        The matrix.

    Returns
    -------
    eigenvalues : ndarray
        Complex, length ``n``.
    rounding : ndarray
        One nonnegative estimate per eigenvalue (``inf`` where an eigenvalue is defective to
        working precision).

    Examples
    --------
    >>> import numpy as np
    >>> lam, err = eigenvalue_rounding(np.diag([-1.0, -2.0]))
    >>> bool(err.max() < 1e-15)
    True
    >>> lam, err = eigenvalue_rounding(np.array([[-1.0, 1.0], [1e-10, -1.0]]))  # -1 +- 1e-5, nearly defective
    >>> bool(1e-12 < err.max() < 1e-10)
    True
    """
    import scipy.linalg as sla  # deferred: keeps `import admittance` light

    M = np.asarray(M, dtype=float)
    if M.size == 0:
        return np.zeros(0, dtype=complex), np.zeros(0)
    Mb = sla.matrix_balance(M, permute=False)[0]
    lam, vl, vr = sla.eig(Mb, left=True, right=True, check_finite=False)
    dots = np.abs(np.einsum("ij,ij->j", vl.conj(), vr))
    norms = np.linalg.norm(vl, axis=0) * np.linalg.norm(vr, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = np.where(dots > 0, norms / dots, np.inf)
    return lam, _EPS * float(np.linalg.norm(Mb)) * kappa


def unstable_pole(A: Matrix, poles: NDArray[np.inexact[Any]] | None = None) -> complex | None:
    """The pole with the largest real part among those not safely in the open left half-plane, or ``None``.

    The one stability rule of the package (:func:`stability_verdict` without a rounding
    estimate): ``p`` is stable when ``Re p < -(STABILITY_RTOL |p| + 100 eps ||A||_1)``
    (:func:`pole_margin`).

    Parameters
    ----------
    A : (n, n) array
        The state matrix.
    poles : array, optional
        Its eigenvalues, if already computed (for example from a Schur form).

    Returns
    -------
    complex or None
        The offending pole, or ``None`` if ``A`` is Hurwitz.
    """
    return stability_verdict(A, poles).pole


def is_stable(A: Matrix) -> bool:
    """Whether ``A`` is Hurwitz by the rule of :func:`unstable_pole`.

    Parameters
    ----------
    A : (n, n) array
        The state matrix.

    Returns
    -------
    bool
        ``True`` if every eigenvalue is safely in the open left half-plane.

    Examples
    --------
    >>> import numpy as np
    >>> is_stable(np.array([[-1.0, 0.0], [0.0, -1e-3]])), is_stable(np.array([[0.0, 1.0], [-1.0, 0.0]]))
    (True, False)
    """
    return unstable_pole(A) is None


def subsystem(G: SS, outputs: slice | list[int], inputs: slice | list[int]) -> SS:
    """The map from the selected inputs to the selected outputs of ``G`` (same states).

    Parameters
    ----------
    G : SS
        The realization.
    outputs, inputs : slice or list of int
        The outputs and inputs kept.

    Returns
    -------
    SS
        The subsystem, on the states of ``G``.
    """
    return SS(G.A, G.B[:, inputs], G.C[outputs, :], G.D[outputs, :][:, inputs])


def restrict_states(G: SS, keep: ArrayLike) -> SS:
    """``G`` on the states ``keep`` only: the same map when the others are uncontrollable or unobservable.

    Dropping a block of states is exact when the kept states do not depend on the
    dropped ones (``A[keep, drop] = 0``) and the dropped ones reach no output, or
    when the dropped ones are not driven by the kept ones nor by the inputs
    (``A[drop, keep] = 0``, ``B[drop] = 0``); the caller knows which holds.

    Parameters
    ----------
    G : SS
        The realization.
    keep : array_like of int
        Indices of the states kept, in order.

    Returns
    -------
    SS
        The realization on the kept states.
    """
    k = np.asarray(keep, dtype=np.intp)
    return SS(G.A[np.ix_(k, k)], G.B[k], G.C[:, k], G.D)


def difference(Ga: SS, Gb: SS) -> SS:
    """``Ga - Gb`` by parallel connection: states ``[x_a; x_b]``.

    Parameters
    ----------
    Ga, Gb : SS
        Realizations with the same numbers of inputs and outputs.

    Returns
    -------
    SS
        The difference, of order ``n_a + n_b``.

    Raises
    ------
    InvalidInputError
        If the two systems have different shapes.

    Examples
    --------
    >>> import numpy as np
    >>> G = SS(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[0.0]]))
    >>> D = difference(G, G)
    >>> D.A.shape, float(abs(D(1j)).max())
    ((2, 2), 0.0)
    """
    if Ga.D.shape != Gb.D.shape:
        raise InvalidInputError(f"difference of systems of different shapes: {Ga.D.shape} and {Gb.D.shape}")
    na, nb = Ga.A.shape[0], Gb.A.shape[0]
    A = np.zeros((na + nb, na + nb))
    A[:na, :na], A[na:, na:] = Ga.A, Gb.A
    return SS(A, np.vstack([Ga.B, Gb.B]), np.hstack([Ga.C, -Gb.C]), Ga.D - Gb.D)


@dataclass(frozen=True)
class Sampled:
    """A controller already in discrete time, for :func:`simulate`.

    Attributes
    ----------
    system
        ``x[k+1] = A x[k] + B v[k]``, ``u[k] = C x[k] + D v[k]``, ``v = [y; τ]``.
    period
        Its sampling period [s]; must match the scenario's rate.
    """

    system: SS
    period: float


def discretize(K: SS, Ts: float, method: str = "tustin") -> SS:
    """Discrete-time equivalent of a continuous controller at sampling period ``Ts``.

    Parameters
    ----------
    K
        Continuous-time realization.
    Ts
        Sampling period [s].
    method
        ``"tustin"`` (bilinear; maps the left half-plane onto the unit disc and
        preserves positive realness) or ``"zoh"`` (exact for piecewise-constant inputs).

    Returns
    -------
    SS
        ``x[k+1] = A x[k] + B v[k]``, ``u[k] = C x[k] + D v[k]``.

    Examples
    --------
    >>> import numpy as np
    >>> Kd = discretize(SS(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[0.0]])), 0.1)
    >>> round(float(Kd.A[0, 0]), 6)  # (1 - 0.05) / (1 + 0.05)
    0.904762
    """
    A, B, C, D = K
    n = A.shape[0]
    if n == 0:
        return K
    if method == "tustin":
        I = np.eye(n)
        M = I - (Ts / 2) * A
        Bd = np.linalg.solve(M, Ts * B)
        Cd = np.linalg.solve(M.T, C.T).T
        return SS(np.linalg.solve(M, I + (Ts / 2) * A), Bd, Cd, D + C @ Bd / 2)
    if method == "zoh":
        m = B.shape[1]
        import scipy.linalg as sla  # deferred: keeps `import admittance` light

        E = sla.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * Ts)
        return SS(E[:n, :n], E[:n, n:], C, D)
    raise InvalidInputError(f'method must be "tustin" or "zoh"; found {method!r}')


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


def butterworth(cutoff: float, order: int, ports: int) -> SS:
    """A Butterworth low-pass per channel: unit DC gain, cut-off ``cutoff`` Hz, strictly proper, balanced.

    Parameters
    ----------
    cutoff
        Cut-off frequency [Hz].
    order
        Filter order.
    ports
        Number of channels (one filter each, block diagonal).

    Returns
    -------
    SS
        The realization, ``ports`` inputs and outputs (``D = 0``).

    Examples
    --------
    >>> import numpy as np
    >>> f = butterworth(10.0, 1, 1)
    >>> round(float(f.A[0, 0]), 4), round(float((-f.C @ np.linalg.solve(f.A, f.B))[0, 0]), 12)  # pole, DC gain
    (-62.8319, 1.0)
    """
    from scipy import signal

    b, a = signal.butter(order, 2 * math.pi * cutoff, analog=True)
    A, B, C, D = signal.tf2ss(b, a)
    # Scale the realization (a controllable canonical form has entries ~ wc^order).
    A, B, C = np.asarray(A, float), np.asarray(B, float), np.asarray(C, float)
    _, (sc, _) = sla.matrix_balance(A, permute=False, separate=True)
    A, B, C = A * (1 / sc)[:, None] * sc[None, :], B / sc[:, None], C * sc[None, :]
    eye = np.eye(ports)
    return SS(np.kron(eye, A), np.kron(eye, B), np.kron(eye, C), np.kron(eye, np.asarray(D, float)))
