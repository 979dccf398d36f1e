"""Passivity of the physical port of the sampled robot, intersample behaviour included (issue #23, item 2).

What implies stability with *every* passive person is passivity of the map from the continuous
port force ``w2(t)`` to the continuous port velocity ``v(t) = z2(t)`` of the robot as it runs: the
plant in continuous time, the force sensor's filter, the sampler, the deployed controller, the
delay and the zero-order hold on ``u``. That map is periodic, not time-invariant; it is analysed by
**fast-sampled lifting**:

* one controller period ``T`` is split into ``N`` sub-intervals of ``h = T / N``; the continuous part
  (plant and filter) is discretized exactly at ``h`` with the force held over each sub-interval and
  ``u`` held over the whole period, and its output is the sub-interval average of the velocity
  ``v_j = (1/h) ∫ v dt`` (as in :mod:`admittance.sampled`);
* the controller runs at ``T``: it samples ``y(t_k)`` and the force at ``t_k`` (the filter's output,
  or without a filter the force of the first sub-interval, the value at ``t_k^+``);
* stacking the ``N`` sub-intervals gives a time-invariant discrete system over one period with
  ``N q2`` inputs ``W_k = [w_0; ...; w_{N-1}]`` and ``N q2`` outputs ``V_k``, and
  ``h Σ_j w_j' v_j = ∫_{kT}^{(k+1)T} w2' v dt`` exactly.

So the lifted system is positive real (decided exactly: the bilinear map and the continuous test
of :func:`admittance.analysis.passivity`, via :func:`admittance.sampled.sampled_loop_passivity`) if
and only if the sampled robot's port is passive **for every force piecewise constant over T/N**.
This gives the two halves of the verdict different strengths:

* **not passive** at any ``N`` is a proof: the violating frequency and direction are a
  piecewise-constant force (a legitimate continuous force) from which the port returns more energy
  than it received;
* **passive** at ``N`` is a statement about forces held over ``T/N``. Forces of finite bandwidth
  are the limit ``N -> ∞``; the margin is computed for ``N`` doubling (``Ns``) and called
  converged when its change between the two finest is within
  :data:`~admittance.tolerances.LIFTING_CONVERGENCE_RTOL` of its size (a convergence check, not an
  error bound). Without a force filter the force is point-sampled, which is not bounded on L2: the
  margin of a controller that feeds the sampled force forward then falls without bound as ``N``
  grows, and the verdict is "not passive".

The margin is ``min over the unit circle of λ_min(G_N + G_N^H)`` of the lifted system: with
``∫ w2' v dt >= (margin / 2) ∫ |w2|^2 dt`` it is twice an input-passivity index, comparable across
``N``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.linalg as sla

from .._lti import SS, Sampled
from .._threads import problem_order, with_blas_policy
from ..exceptions import InvalidInputError
from ..freedrive import LEAK_TOL, drift_basis, quotient
from ..problem import AdmittanceProblem
from ..tolerances import LIFTING_CONVERGENCE_RTOL
from .box import Deployment
from .loop import _controller, controller_drift, force_filter

__all__ = ["lifted_port", "PortPassivity", "port_passivity", "DEFAULT_SUBSAMPLES"]

#: Sub-samples per controller period of :func:`port_passivity` (doubling, for the convergence check).
DEFAULT_SUBSAMPLES = (4, 8, 16, 32)


def lifted_port(problem: AdmittanceProblem, controller: SS | Sampled, deployment: Deployment, subsamples: int) -> SS:
    """The lifted port map over one controller period: ``N q2`` held forces in, ``N q2`` averaged velocities out.

    Parameters
    ----------
    problem
        The problem (its plant is the robot, ``w1 = 0``).
    controller
        The deployed discrete controller at the deployment rate (inputs ``[y; w2]``, output ``u``).
    deployment
        Rate, delay, force filter and hold.
    subsamples
        ``N``, sub-intervals per period.

    Returns
    -------
    SS
        The discrete system ``X[k+1] = A X + B W``, ``V = C X + D W`` with state ``[x; x_f; s]``
        (and the delayed input with one sample of delay); for a free-drive design, on the quotient by the
        loop's drift (:func:`~admittance.freedrive.quotient`: the robot at rest in a drifted posture, an exact
        mode at 1 that the velocities do not see).
    """
    if not isinstance(subsamples, (int, np.integer)) or isinstance(subsamples, bool) or subsamples < 1:
        raise InvalidInputError(f"subsamples must be a positive integer; found {subsamples!r}")
    N = int(subsamples)
    P = problem.plant
    n, m, p, q2 = P.n, P.m, P.p, P.q2
    Ak, Bk, Ck, Dk = _controller(controller, deployment, p, q2, m)
    ns = Ak.shape[0]
    filt = (force_filter(deployment.filter_cutoff, deployment.filter_order, q2)
            if deployment.filter_cutoff is not None else None)
    nf = 0 if filt is None else filt.A.shape[0]
    nc = n + nf
    Ac = np.zeros((nc, nc))
    Ac[:n, :n] = P.A
    Bw = np.zeros((nc, q2))
    Bw[:n] = P.B2
    Bu = np.zeros((nc, m))
    Bu[:n] = P.B3
    if filt is not None:
        Ac[n:, n:] = filt.A
        Bw[n:] = filt.B
    Cv = np.hstack([P.Cd, np.zeros((q2, nf))])
    h = deployment.period / N
    # [chi; xi] with xi' = v, inputs [w, u] held over h: one exponential.
    ni = q2 + m
    Mx = np.zeros((nc + q2 + ni, nc + q2 + ni))
    Mx[:nc, :nc], Mx[:nc, nc + q2:nc + q2 + q2], Mx[:nc, nc + 2 * q2:] = Ac, Bw, Bu
    Mx[nc:nc + q2, :nc] = Cv
    E = sla.expm(Mx * h)
    Phi, Gw, Gu = E[:nc, :nc], E[:nc, nc + q2:nc + 2 * q2], E[:nc, nc + 2 * q2:]
    Hx, Hw, Hu = (E[nc:nc + q2, :nc] / h, E[nc:nc + q2, nc + q2:nc + 2 * q2] / h, E[nc:nc + q2, nc + 2 * q2:] / h)
    delay = deployment.delay_samples
    nX = nc + ns + (m if delay else 0)
    nW = N * q2
    IX = np.eye(nX)
    Schi, Ss = IX[:nc], IX[nc:nc + ns]
    # Measurement at t_k as maps of (X, W).
    My = np.vstack([P.C3 @ Schi[:n], np.zeros((q2, nX))])
    Mw = np.zeros((p + q2, nW))
    if filt is not None:
        My[p:] = filt.C @ Schi[n:]
    else:
        Mw[p:, :q2] = np.eye(q2)  # the force over the first sub-interval
    Ux = Ck @ Ss + Dk @ My
    Uw = Dk @ Mw
    if delay == 0:
        Ax_u, Aw_u = Ux, Uw
    else:
        Ax_u, Aw_u = IX[nc + ns:], np.zeros((m, nW))
    chiX, chiW = Schi.copy(), np.zeros((nc, nW))
    C = np.zeros((nW, nX))
    D = np.zeros((nW, nW))
    for j in range(N):
        rows = slice(j * q2, (j + 1) * q2)
        C[rows] = Hx @ chiX + Hu @ Ax_u
        D[rows] = Hx @ chiW + Hu @ Aw_u
        D[rows, rows] += Hw
        chiX, chiW = Phi @ chiX + Gu @ Ax_u, Phi @ chiW + Gu @ Aw_u
        chiW[:, rows] += Gw
    A = np.zeros((nX, nX))
    B = np.zeros((nX, nW))
    A[:nc], B[:nc] = chiX, chiW
    A[nc:nc + ns] = Ak @ Ss + Bk @ My
    B[nc:nc + ns] = Bk @ Mw
    if delay:
        A[nc + ns:], B[nc + ns:] = Ux, Uw
    dr = controller_drift(problem, SS(Ak, Bk, Ck, Dk), deployment.period)
    if dr is not None:
        # Free drive: the loop at rest in a drifted posture is an exact mode at 1 that the averaged velocities do
        # not see (the force is the input here); the quotient by it has the same transfer matrix.
        d = drift_basis(A, nc + dr[0], dr[1], 1.0)
        if d is not None:
            leak = float(np.linalg.norm(C @ d.V, 2)) / max(float(np.linalg.norm(C, 2) * np.linalg.norm(d.V, 2)), 1e-300)
            if max(d.residual, leak) <= LEAK_TOL:
                Aq, Y, Eq = quotient(A, d.V)
                return SS(Aq, Y @ B, C @ Eq, D)
    return SS(A, B, C, D)


@dataclass(frozen=True)
class PortPassivity:
    """Passivity of the sampled robot's port (module docstring).

    Attributes
    ----------
    verdict
        ``"passive"`` (at every ``N`` and converged: the two finest margins agree to
        :data:`~admittance.tolerances.LIFTING_CONVERGENCE_RTOL`, or are both zero within the rounding
        tolerance, as for any port with a spring to ground, whose admittance vanishes at DC),
        ``"not passive"`` (a proof at some ``N``), or ``"undecided"`` (passive at every ``N`` tried,
        not converged).
    deployment
        What was analysed.
    subsamples
        The ``N`` tried.
    margins
        The lifted margin at each ``N`` (``-inf`` where the loop is unstable).
    frequencies
        Where each margin is attained [rad/s].
    tolerances
        The rounding tolerance of each exact test.
    stable
        The loop with no environment is stable.
    spectral_radius
        Its spectral radius (of the lifted loop, the same as the sampled loop's).
    """

    verdict: str
    deployment: Deployment
    subsamples: tuple[int, ...]
    margins: tuple[float, ...]
    frequencies: tuple[float, ...]
    tolerances: tuple[float, ...]
    stable: bool
    spectral_radius: float

    @property
    def passive(self) -> bool:
        """The verdict is ``"passive"``."""
        return self.verdict == "passive"

    @property
    def margin(self) -> float:
        """The margin at the finest ``N``."""
        return self.margins[-1]

    def describe(self) -> str:
        """One sentence: the verdict and what it assumes."""
        N = self.subsamples[-1]
        where = f"at {self.deployment.describe()}"
        if not self.stable:
            return f"port not passive: the sampled loop is unstable on its own (spectral radius {self.spectral_radius:.6g}) {where}"
        if self.verdict == "not passive":
            i = next(i for i, mg in enumerate(self.margins) if mg < -self.tolerances[i])
            return (f"port not passive for continuous forces {where}: a force held over T/{self.subsamples[i]} extracts "
                    f"energy (lifted margin {self.margins[i]:.3g} at {self.frequencies[i]:.4g} rad/s)")
        if self.verdict == "passive":
            tol = max(self.tolerances[-2:])
            zero = f", zero within the rounding tolerance {tol:.2g}" if abs(self.margin) <= tol else ""
            return (f"port passive for continuous forces {where} (lifted margin {self.margin:.3g}{zero} at N = {N}, "
                    f"converged over N = {list(self.subsamples)})")
        return (f"port passivity undecided {where}: passive for forces held over T/{N} (margins "
                f"{[float(f'{x:.3g}') for x in self.margins]} over N = {list(self.subsamples)}, not converged "
                "or within rounding)")


@with_blas_policy(problem_order)
def port_passivity(problem: AdmittanceProblem, controller: SS | Sampled, deployment: Deployment,
                   subsamples: Sequence[int] = DEFAULT_SUBSAMPLES) -> PortPassivity:
    """Passivity of the physical port of the sampled robot, by fast-sampled lifting (module docstring).

    Parameters
    ----------
    problem
        The problem (its plant is the robot).
    controller
        The deployed discrete controller at the deployment rate.
    deployment
        Rate, delay, force filter and hold.
    subsamples
        The ``N`` to try, increasing (the last two decide convergence).

    Returns
    -------
    PortPassivity

    Examples
    --------
    With ``u = 0`` the port is the robot's own mass-damper-spring, passive at every ``N``:

    >>> import numpy as np
    >>> from admittance._lti import SS
    >>> from admittance.examples import paper
    >>> K0 = SS(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), np.zeros((1, 2)))
    >>> port_passivity(paper(), K0, Deployment(1000.0), subsamples=(2, 4)).verdict != "not passive"
    True
    """
    from ..sampled import sampled_loop_passivity

    Ns = tuple(int(v) for v in subsamples)
    if not Ns or any(b <= a for a, b in zip(Ns, Ns[1:])):
        raise InvalidInputError(f"subsamples must be increasing positive integers; found {list(subsamples)!r}")
    margins, freqs, tols = [], [], []
    rho = math.nan
    stable = True
    for N in Ns:
        G = lifted_port(problem, controller, deployment, N)
        res = sampled_loop_passivity(G, deployment.rate)
        rho = res.spectral_radius
        if not res.stable:
            stable = False
            margins.append(-math.inf)
            freqs.append(math.nan)
            tols.append(0.0)
            break
        margins.append(float(res.margin))
        freqs.append(float(res.frequency))
        tols.append(float(res.tolerance) if math.isfinite(res.tolerance) else 0.0)
        if res.margin < -tols[-1]:
            break  # a proof of non-passivity: finer N cannot undo it
    if not stable or any(mg < -tl for mg, tl in zip(margins, tols)):
        verdict = "not passive"
    else:
        a, b = (margins[-2], margins[-1]) if len(margins) > 1 else (math.nan, margins[-1])
        within = len(margins) > 1 and max(abs(a), abs(b)) <= max(tols[-2], tols[-1])  # zero margin, to rounding
        converged = len(margins) > 1 and (within or abs(b - a) <= LIFTING_CONVERGENCE_RTOL * max(abs(b), abs(a)))
        verdict = "passive" if converged else "undecided"
    return PortPassivity(verdict, deployment, Ns[:len(margins)], tuple(margins), tuple(freqs), tuple(tols), stable, rho)
