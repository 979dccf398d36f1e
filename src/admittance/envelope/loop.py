"""The exact sampled coupled loop: robot, environment, force sensor, hold, delay and the deployed controller.

The loop that runs (issue #23, item 2), built exactly:

* the robot is the generalized plant in continuous time with ``w1 = 0``:
  ``x' = A x + B2 w2 + B3 u``, port velocity ``v = z2 = Cd x``, measurement ``y = C3 x``;
* the environment on the ports is ``w2 = -(M v' + D v + K p)`` with ``p`` the port position:
  ``Cp x`` when the plant has one (:func:`port_position`), otherwise an integrator ``xi' = v``
  (an extra state). With ``v' = Cd (A x + B2 w2 + B3 u)`` the force is solved exactly,

  .. math:: w_2 = -(I + M C_d B_2)^{-1} \\left(M C_d A x + M C_d B_3 u + D C_d x + K p\\right),

  so with ``M > 0`` it depends directly on the held ``u``;
* the force sensor's low-pass (continuous, unit DC gain, before the sampler; optional);
* a zero-order hold on ``u`` and 0 or 1 sample of computational delay;
* the deployed discrete controller (inputs ``[y; w2]`` sampled at ``t_k``, output ``u``).

The continuous part (robot, environment, filter) under the held ``u`` is discretized exactly (one
matrix exponential of the generator augmented with the held input, as
:func:`admittance._lti.discretize` does for ``"zoh"``). The force sample at ``t_k`` is the value just
before the new ``u``: without a filter and with ``M > 0`` it sees the input held over the previous
sample, kept as a state. The state of the discrete loop is ``z = [chi; s; mem]`` with
``chi = [x; xi; x_f]`` (integrators and filter states where present), ``s`` the controller's and
``mem`` the held inputs the loop remembers: ``u[k-1]`` without a filter and with a mass (delay 0);
``a = u[k-1]``, the input applied now, with one sample of delay, and ``b = u[k-2]`` as well without
a filter and with a mass.

**Free drive** (Remark 1: a desired model without stiffness on some axes). The controller's ``x_d`` then
integrates the force along ``ker Ad``, and with no spring of the environment on a free axis the loop at rest
in a drifted posture is an exact eigenvector at 1 (the robot may stay anywhere along that axis).
:meth:`SampledCoupledLoop.drift` finds it (from the controller's structure, checked; a rounding residual,
not a rank decision on the loop) and :meth:`SampledCoupledLoop.radius` is the spectral radius of the rest:
below 1, every motion is bounded and the velocities decay. With a spring on the axis there is no drift, and
its slow pole (about ``1 - T k / b``) tends to 1 as the spring vanishes.

The same construction with ``M = D = K = 0``, no filter and no delay is the sweep's
``sampled_coupled_*`` column (:func:`admittance.sweep.evaluate.sampled_coupled_loop` calls it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from .._lti import SS, Sampled, butterworth
from .._threads import problem_order, with_blas_policy
from ..exceptions import InvalidInputError
from ..freedrive import LEAK_TOL, axis_modes, drift_basis, free_directions, quotient
from ..problem import AdmittanceProblem
from .box import Deployment

__all__ = ["port_position", "force_filter", "SampledCoupledLoop", "coupled_transition", "spectral_radius",
           "controller_drift"]

Matrix = NDArray[np.float64]


def port_position(problem: AdmittanceProblem) -> Matrix | None:
    """``Cp`` with ``Cp x`` the position of the interaction ports (``d/dt Cp x = z2 = Cd x``), if it exists.

    It exists when ``Cp A = Cd`` and ``Cp [B1 B2 B3] = 0`` have a solution (a mechanical plant with
    ``z2 = q'``: ``Cp = [I 0]``); the environment's spring then acts on ``Cp x``.

    Parameters
    ----------
    problem
        The problem.

    Returns
    -------
    ndarray or None
        ``Cp`` (``q2 x n``), or ``None`` if the plant has no port position.
    """
    P = problem.plant
    Bs = np.hstack([P.B1, P.B2, P.B3])
    lhs = np.hstack([P.A, Bs])
    rhs = np.hstack([P.Cd, np.zeros((P.q2, Bs.shape[1]))])
    Cp = np.linalg.lstsq(lhs.T, rhs.T, rcond=None)[0].T
    scale = max(1.0, float(np.abs(lhs).max())) * max(1.0, float(np.abs(Cp).max()))
    return Cp if np.abs(Cp @ lhs - rhs).max() <= 1e-10 * scale else None


def force_filter(cutoff: float, order: int, ports: int) -> SS:
    """The force sensor's low-pass on each port: Butterworth, unit DC gain, cut-off ``cutoff`` Hz.

    The realization is :func:`admittance._lti.butterworth`'s (the one the controller's force-filter
    state of :func:`admittance.feedforward.force_filter.with_force_filter` uses too).

    Parameters
    ----------
    cutoff
        Cut-off frequency [Hz].
    order
        Filter order.
    ports
        Number of ports (one filter each, block diagonal).

    Returns
    -------
    SS
        Strictly proper realization, ``ports`` inputs and outputs.
    """
    return butterworth(cutoff, order, ports)


def _controller(controller: SS | Sampled, deployment: Deployment, p: int, q2: int, m: int) -> SS:
    """The discrete controller's matrices at the deployment rate, shapes checked."""
    if isinstance(controller, Sampled):
        T = deployment.period
        if abs(controller.period - T) > 1e-9 * T:
            raise InvalidInputError(f"the controller is sampled at {1 / controller.period:g} Hz, the deployment runs "
                                    f"at {deployment.rate:g} Hz; export the controller at the deployment rate")
        controller = controller.system
    Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(M, dtype=float)) for M in controller)
    ns = Ak.shape[0] if Ak.size else 0
    Ak = Ak.reshape(ns, ns)
    Bk, Ck = Bk.reshape(ns, -1) if ns else np.zeros((0, p + q2)), Ck.reshape(m, ns) if ns else np.zeros((m, 0))
    if Bk.shape != (ns, p + q2) or Dk.shape != (m, p + q2):
        raise InvalidInputError(f"the controller must map [y; w2] ({p} + {q2} signals) to u ({m}); found B {Bk.shape}, "
                                f"D {Dk.shape}")
    return SS(Ak, Bk, Ck, Dk)


def controller_drift(problem: AdmittanceProblem, controller: SS, period: float
                     ) -> tuple[NDArray[np.intp], Matrix] | None:
    """Indices of a deployed free-drive controller's ``x_d`` among its states, and the free directions ``W``.

    The deployed controllers of :func:`~admittance.controller.sampled_controller` have the states
    ``[x_hat; x_d; x_q]`` with ``x_d[k+1] = expm(Ad T) x_d[k] + Gamma w2[k]`` (it reads the force only); checked
    here, since removing the drift relies on it.

    Parameters
    ----------
    problem
        The problem (its desired model).
    controller
        The discrete controller ``[y; w2] -> u``.
    period
        Its sampling period ``T``.

    Returns
    -------
    tuple or None
        ``(idd, W)``; ``None`` without free directions or without that structure.
    """
    Dm = problem.desired
    if not free_directions(Dm.Ad):
        return None
    n, nd, p = problem.plant.n, problem.nd, problem.plant.p
    Ak, Bk = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (controller.A, controller.B))
    if Ak.shape[0] < n + nd:
        return None
    idd = np.arange(n, n + nd)
    Ed = sla.expm(Dm.Ad * period)
    rows = np.delete(Ak[idd], idd, axis=1)
    if (np.abs(rows).max(initial=0.0) != 0.0 or np.abs(Bk[idd, :p]).max(initial=0.0) != 0.0
            or np.abs(Ak[np.ix_(idd, idd)] - Ed).max() > 1e-12 * max(1.0, float(np.abs(Ed).max()))):
        return None
    return idd, axis_modes(Dm).W


def _matrix(name: str, value: ArrayLike, q2: int) -> Matrix:
    """An environment parameter as a ``(q2, q2)`` matrix (a scalar or vector is a diagonal)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = arr * np.eye(q2)
    elif arr.ndim == 1:
        if arr.shape != (q2,):
            raise InvalidInputError(f"{name} must have one value per port ({q2}); found {arr.shape[0]}")
        arr = np.diag(arr)
    if arr.shape != (q2, q2) or not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be a finite ({q2}, {q2}) matrix; found shape {arr.shape}")
    return arr


@dataclass(frozen=True)
class _Pieces:
    """The parameter-independent matrices of the loop (see :class:`SampledCoupledLoop`)."""

    Z0: Matrix      # generator [[A_chi, Bu], [0, 0]] without the environment, (nc + m) square
    Bw: Matrix      # how w2 enters the generator, (nc + m, q2)
    Va: Matrix      # Cd (A x + B3 u): acceleration without w2, over [chi; u]
    Vv: Matrix      # Cd x, over [chi; u]
    Vp: Matrix      # port position, over [chi; u]
    G: Matrix       # Cd B2
    Rw: Matrix      # [chi; u held over the last sample] from z, (nc + m, nz)
    Cfix: Matrix    # measurement [y; w2] from z without the environment's force (nm, nz)


class SampledCoupledLoop:
    """The sampled coupled loop of one robot, controller and deployment, for any environment.

    Parameters
    ----------
    problem
        The problem whose plant is the robot (``w1 = 0``).
    controller
        The deployed discrete controller at ``deployment.rate`` (:class:`~admittance._lti.SS` of
        ``s[k+1] = A s + B [y; w2]``, ``u = C s + D [y; w2]``, or :class:`~admittance._lti.Sampled`).
    deployment
        Rate, delay, force filter and hold.
    stiffness
        Whether springs may act: without a port position (:func:`port_position`) this adds an
        integrator per port, whose eigenvalue 1 remains when the spring is zero.
    mass
        Whether a mass may act: without a force filter this adds the memory of the input held over
        the previous sample (the force sample sees it); without a mass that state is not needed.

    Notes
    -----
    The structure (hence the state dimension) depends on these two flags, not on the values: every
    point of an environment box has a transition matrix of the same size (what
    :mod:`admittance.envelope.coverage` needs).
    """

    def __init__(self, problem: AdmittanceProblem, controller: SS | Sampled, deployment: Deployment,
                 *, stiffness: bool = True, mass: bool = True) -> None:
        P = problem.plant
        n, m, p, q2 = P.n, P.m, P.p, P.q2
        self.problem, self.deployment = problem, deployment
        K = _controller(controller, deployment, p, q2, m)
        self.controller = K
        Cp = port_position(problem)
        nxi = q2 if (Cp is None and stiffness) else 0
        filt = (force_filter(deployment.filter_cutoff, deployment.filter_order, q2)
                if deployment.filter_cutoff is not None else None)
        nf = 0 if filt is None else filt.A.shape[0]
        nc = n + nxi + nf
        self.ports, self.nc, self.m = q2, nc, m
        Sx = np.eye(nc)[:n]
        Sxi = np.eye(nc)[n:n + nxi]
        Sf = np.eye(nc)[n + nxi:]
        Achi = np.zeros((nc, nc))
        Achi[:n, :n] = P.A
        if nxi:
            Achi[n:n + nxi, :n] = P.Cd
        Bw = np.zeros((nc + m, q2))
        Bw[:n] = P.B2
        if filt is not None:
            Achi[n + nxi:, n + nxi:] = filt.A
            Bw[n + nxi:nc] = filt.B
        Z0 = np.zeros((nc + m, nc + m))
        Z0[:nc, :nc] = Achi
        Z0[:n, nc:] = P.B3
        zu = np.zeros((q2, m))
        Va = np.hstack([P.Cd @ P.A @ Sx, P.Cd @ P.B3])
        Vv = np.hstack([P.Cd @ Sx, zu])
        Cpos = Cp @ Sx if Cp is not None else (Sxi if nxi else np.zeros((q2, nc)))
        Vp = np.hstack([Cpos, zu])
        self.spring = Cp is not None or nxi > 0
        # Discrete state z = [chi; s; mem].
        ns = K.A.shape[0]
        direct = filt is None  # the force sample is the environment's force itself
        memory = direct and mass  # ... and sees the input held over the previous sample
        self.direct, self.memory, self.massive = direct, memory, mass
        delay = deployment.delay_samples
        nmem = (m if memory else 0) if delay == 0 else (2 * m if memory else m)
        nz = nc + ns + nmem
        self.nz, self.ns = nz, ns
        I = np.eye(nz)
        self._Schi, self._Ss = I[:nc], I[nc:nc + ns]
        mem = I[nc + ns:]
        if delay == 0:
            self._Sup = mem[:m] if memory else None     # u[k-1]
            self._Sa = None
        else:
            self._Sa = mem[:m]                           # u[k-1], applied now
            self._Sup = mem[m:2 * m] if memory else None  # u[k-2], applied over the last sample
        dr = controller_drift(problem, K, deployment.period)
        self._drift = None if dr is None else (nc + dr[0], dr[1])
        Rw = np.vstack([self._Schi, self._Sup if memory else np.zeros((m, nz))])
        Cfix = np.zeros((p + q2, nz))
        Cfix[:p] = P.C3 @ Sx @ self._Schi
        if filt is not None:
            Cfix[p:] = filt.C @ Sf @ self._Schi
        self.pieces = _Pieces(Z0, Bw, Va, Vv, Vp, P.Cd @ P.B2, Rw, Cfix)

    # -- free drive: the drift of the controller's desired model ----------------------------
    @property
    def free_drive(self) -> bool:
        """Whether the controller is a free-drive one whose drift this loop recognises (:func:`controller_drift`)."""
        return self._drift is not None

    def port_displacement(self, V: Matrix) -> Matrix:
        """The ports' displacement ``Cp x`` of the loop states ``V`` (columns), ``q2 x r``.

        Parameters
        ----------
        V
            Loop states, e.g. the drift's basis (:meth:`drift`).
        """
        return self.pieces.Vp @ self.pieces.Rw @ V

    def drift(self, A: Matrix, stiffness: ArrayLike = 0.0) -> Matrix | None:
        """The loop's exact drift at this environment: a basis of the drifted postures at rest, or ``None``.

        For a free-drive design (Remark 1) the loop at rest in a drifted posture is an eigenvector of the
        transition matrix at 1 when no spring of the environment acts on it (the force then vanishes): the
        robot is free to stay anywhere along a free axis, a bounded motion, not an instability. Which directions
        are exact is decided by the structure, not by a tolerance on ``A``: those whose port displacement
        vanishes on every port with a spring (``stiffness`` exactly nonzero); their residual is then checked.

        Parameters
        ----------
        A
            A transition matrix of this loop (:meth:`transition`).
        stiffness
            The environment's springs of ``A`` (as :meth:`transition` takes them).

        Returns
        -------
        ndarray or None
            ``V`` (``nz x r'``) with ``A V = V`` to rounding, or ``None`` if no drift direction is exact here.
        """
        if self._drift is None:
            return None
        idd, W = self._drift
        d = drift_basis(A, idd, W, 1.0)
        if d is None:
            return None
        V = d.V
        K = _matrix("stiffness", stiffness, self.ports)
        sprung = np.flatnonzero(np.abs(K).max(axis=1) > 0)
        if sprung.size:
            P = self.port_displacement(V)
            Ps = P[sprung]
            _, sv, vt = np.linalg.svd(Ps, full_matrices=True)
            sv = np.concatenate([sv, np.zeros(vt.shape[0] - sv.size)])
            keep = sv <= LEAK_TOL * max(float(np.abs(P).max()), np.finfo(float).tiny)  # structural: ~1 or ~eps
            if not keep.any():
                return None
            V = V @ vt[keep].T
        res = float(np.linalg.norm(A @ V - V, 2))
        scale = (float(np.linalg.norm(A, 2)) + 1.0) * max(float(np.linalg.norm(V, 2)), 1.0)
        return V if res <= LEAK_TOL * scale else None

    def radius(self, A: Matrix, stiffness: ArrayLike = 0.0) -> float:
        """Spectral radius of a transition matrix of this loop, without its exact drift (:meth:`drift`).

        Parameters
        ----------
        A
            A transition matrix of this loop.
        stiffness
            The environment's springs of ``A``.
        """
        if not A.size:
            return 0.0
        V = self.drift(A, stiffness)
        if V is not None:
            A = quotient(A, V)[0]
        return float(np.abs(np.linalg.eigvals(A)).max()) if A.size else 0.0

    # -- the environment's force -------------------------------------------------------------
    def force_map(self, mass: ArrayLike, damping: ArrayLike, stiffness: ArrayLike) -> Matrix:
        """``W`` with ``w2 = W [chi; u]`` for the environment ``(M, D, K)`` (scalars, per-port vectors or matrices).

        Parameters
        ----------
        mass, damping, stiffness
            The environment; a scalar applies to every port, a vector is per port.

        Raises
        ------
        InvalidInputError
            If ``I + M Cd B2`` is singular (the interaction loop is ill-posed) or a spring acts
            on a plant built without springs.
        """
        q2 = self.ports
        M, D, K = (_matrix(nm, v, q2) for nm, v in (("mass", mass), ("damping", damping), ("stiffness", stiffness)))
        pc = self.pieces
        if K.any() and not self.spring:
            raise InvalidInputError("a spring acts on a loop built without springs (stiffness=False)")
        if M.any() and not self.massive:
            raise InvalidInputError("a mass acts on a loop built without masses (mass=False)")
        E = np.eye(q2) + M @ pc.G
        if np.linalg.cond(E) > 1e12:
            raise InvalidInputError("the environment's mass makes the interaction loop ill-posed "
                                    "(I + M Cd B2 is singular); check the port's sign convention")
        return -np.linalg.solve(E, M @ pc.Va + D @ pc.Vv + K @ pc.Vp)

    def generator(self, W: Matrix) -> Matrix:
        """The continuous generator ``[[A_chi + Bw W_chi, B3 + Bw W_u], [0, 0]]`` for the force map ``W``.

        Parameters
        ----------
        W
            :meth:`force_map`.
        """
        return self.pieces.Z0 + self.pieces.Bw @ W

    def closed(self, E: Matrix, W: Matrix) -> Matrix:
        """The loop's transition matrix from ``E = expm(generator(W) T)`` and ``W``.

        Parameters
        ----------
        E
            The exponential of the generator over one period.
        W
            The force map.
        """
        nc, pc, K = self.nc, self.pieces, self.controller
        Ak, Bk, Ck, Dk = K
        Cmeas = pc.Cfix + (np.vstack([np.zeros((pc.Cfix.shape[0] - self.ports, self.nz)), W @ pc.Rw])
                           if self.direct else 0.0)
        Uz = Ck @ self._Ss + Dk @ Cmeas
        Uapp = Uz if self._Sa is None else self._Sa
        rows = [E[:nc] @ np.vstack([self._Schi, Uapp]), Ak @ self._Ss + Bk @ Cmeas]
        if self.deployment.delay_samples == 0:
            if self.memory:
                rows.append(Uz)
        else:
            rows.append(Uz)
            if self.memory:
                rows.append(self._Sa)
        return np.vstack(rows)

    def transition(self, mass: ArrayLike = 0.0, damping: ArrayLike = 0.0, stiffness: ArrayLike = 0.0) -> Matrix:
        """The transition matrix of the loop with the environment ``(M, D, K)``.

        Parameters
        ----------
        mass, damping, stiffness
            The environment; a scalar applies to every port, a vector is per port.

        Returns
        -------
        ndarray
            ``(nz, nz)``, state ``[chi; s; mem]`` (module docstring).
        """
        W = self.force_map(mass, damping, stiffness)
        E = sla.expm(self.generator(W) * self.deployment.period)
        return self.closed(E, W)


def coupled_transition(problem: AdmittanceProblem, controller: SS | Sampled, deployment: Deployment,
                       mass: ArrayLike = 0.0, damping: ArrayLike = 0.0, stiffness: ArrayLike = 0.0) -> Matrix:
    """The transition matrix of the sampled loop with one environment (:class:`SampledCoupledLoop`).

    Parameters
    ----------
    problem
        The problem (its plant is the robot).
    controller
        The deployed discrete controller at the deployment rate.
    deployment
        Rate, delay, filter, hold.
    mass, damping, stiffness
        The environment (scalar: every port; vector: per port; or ``(q2, q2)`` matrices).

    Returns
    -------
    ndarray
        The transition matrix.
    """
    spring = bool(np.any(np.asarray(stiffness, dtype=float)))
    heavy = bool(np.any(np.asarray(mass, dtype=float)))
    return SampledCoupledLoop(problem, controller, deployment, stiffness=spring, mass=heavy).transition(
        mass, damping, stiffness)


@with_blas_policy(problem_order)
def spectral_radius(problem: AdmittanceProblem, controller: SS | Sampled, deployment: Deployment,
                    mass: ArrayLike = 0.0, damping: ArrayLike = 0.0, stiffness: ArrayLike = 0.0) -> float:
    """Spectral radius of the sampled coupled loop (below 1: stable), without a free-drive design's exact drift.

    For a free-drive design (Remark 1) the loop at rest in a drifted posture along a free axis that no spring
    holds is an eigenvector at 1 (:meth:`SampledCoupledLoop.drift`): a bounded motion. The radius is that of
    the rest (:meth:`SampledCoupledLoop.radius`); below 1 the loop is stable and the drift's eigenvalue 1
    semisimple (the quotient has none).

    Parameters
    ----------
    problem
        The problem (its plant is the robot).
    controller
        The deployed discrete controller at the deployment rate.
    deployment
        Rate, delay, filter, hold.
    mass, damping, stiffness
        The environment (scalar: every port; vector: per port; or matrices).

    Examples
    --------
    >>> import numpy as np
    >>> from admittance._lti import SS
    >>> from admittance.examples import paper
    >>> K0 = SS(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), np.zeros((1, 2)))  # u = 0
    >>> rho = spectral_radius(paper(), K0, Deployment(1000.0), mass=0.5)
    >>> bool(rho < 1)
    True
    """
    spring = bool(np.any(np.asarray(stiffness, dtype=float)))
    heavy = bool(np.any(np.asarray(mass, dtype=float)))
    loop = SampledCoupledLoop(problem, controller, deployment, stiffness=spring, mass=heavy)
    return loop.radius(loop.transition(mass, damping, stiffness), stiffness)
