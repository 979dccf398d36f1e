r"""Problem (14) over a set of plants: one positive-real KYP constraint per vertex plant (issue #23, item 3).

With the nominal gains ``(F, L)`` and the robustification ``Q`` fixed, the controller (11)
(:func:`admittance.controller.assemble_controller`) computes

.. math:: u = F \hat x + \tilde Q(f) + r, \qquad r = F_d x_d + F_{w_2} w_2 = V(s)\, w_2,

and ``x_d`` is driven by ``w2`` alone (``x_d' = A_d x_d + B_d w_2``). So for *any* plant ``P_i``
(the observer and ``Q`` keep the nominal model), the loop from ``(w2, r)`` to ``z2`` does not depend on
``(F_d, F_w2)``, and

.. math:: T^{(i)}_{z_2 w_2}(s) = G_i(s) + H_i(s)\, V(s), \qquad V(s) = F_d (sI - A_d)^{-1} B_d + F_{w_2},

affine in ``theta = (F_d, F_w2)`` (this is where the code shows it: ``assemble_controller``'s output
row ``Cu = [F + Dq C3, Fd, Cq]``, ``Du = [-Dq, Fw2]``, and its ``x_d`` rows, which read ``w2`` only).
:func:`loop_channel` realizes it as :func:`~admittance.feedforward.channels.lift` realizes (15) for the
nominal plant: the gains in the input and feed-through matrices only, so that each vertex's
dual positive-real LMI is linear in ``(Q2_i, theta)`` and the program stays convex, one
Lyapunov variable per plant. For the nominal plant the observer error is decoupled from ``w2``
and ``loop_channel`` has the transfer matrix of (15)'s ``T_z2w2`` (checked in the tests).

:func:`vertex_program` solves

.. math::

    \min_{\theta} \|T_{z_1 w_2}\|_\infty \ \text{(nominal plant)} \quad\text{s.t.}\quad
    T^{(i)} + T^{(i)H} \succeq 2\rho\, T^{(i)} T^{(i)H} \ \forall \omega, \ \forall i, \qquad
    \|F_{w_2}\|_2 \le c,

with ``rho >= 0`` the declared output-strict passivity index (for a one-port admittance
``T = 1/Z`` it is ``min_omega Re Z(j omega)``: the least damping the port renders, in the
port's damping units) and ``c`` an optional bound on the direct force feed-through (an LMI
``[[c I, F_w2], [F_w2^T, c I]] >= 0``). The index is imposed in the dual form
(``A Q + Q A^T + 2 rho B B^T <= 0``, :func:`~admittance.feedforward.kyp.positive_real_cones`), which is
the output index of the *transposed* map; :func:`transposed_output_index` is what verifies it.
The solution is a candidate: the caller verifies it on each closed loop actually built.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np
from numpy.typing import NDArray

from .._conic import OK, conic_solve, make_cone, symmetric_basis
from .._lti import SS
from ..exceptions import VerificationError
from ..freedrive import LEAK_TOL, axis_modes, drift_basis, free_directions, quotient, steady_state
from ..problem import AdmittanceProblem
from .channels import Channel, kyp_channel, observable_channel
from .kyp import bounded_real_cone, positive_real_cones

__all__ = ["loop_channel", "closed_admittance", "VertexSolution", "vertex_program", "sampled_vertex_program", "kyp_entries",
           "KYP_MAX_ENTRIES", "feedthrough_lmi", "transposed_output_index", "transposed_passivity"]

if TYPE_CHECKING:  # pragma: no cover
    from ..analysis.positive_real import PassivityResult

Matrix = NDArray[np.float64]


def _loop(problem: AdmittanceProblem, plant: AdmittanceProblem, F: Matrix, L: Matrix, Q: SS | None
          ) -> tuple[Matrix, Matrix, Matrix, Matrix]:
    """``(Acl, Bw, Br, Cz)`` of plant ``plant`` with the controller (11) of ``problem``, ``r`` an input."""
    P, Pi = problem.plant, plant.plant
    n, m, p = P.n, P.m, P.p
    if (Pi.n, Pi.m, Pi.p, Pi.q2) != (n, m, p, P.q2):
        raise ValueError("the plants of an uncertainty set must have the nominal plant's dimensions")
    if Q is None:
        Aq, Bq, Cq, Dq = np.zeros((0, 0)), np.zeros((0, p)), np.zeros((m, 0)), np.zeros((m, p))
    else:
        Aq, Bq, Cq, Dq = (np.atleast_2d(np.asarray(X, dtype=float)) for X in Q)
    nq = Aq.shape[0]
    Bq, Cq = Bq.reshape(nq, p), Cq.reshape(m, nq)
    N = 2 * n + nq
    fX = np.hstack([-Pi.C3, P.C3, np.zeros((p, nq))])            # f = C3 x_hat - y (w1 = 0)
    uX = np.hstack([np.zeros((m, n)), F, Cq]) + Dq @ fX          # u = F x_hat + Q(f) + r
    A = np.zeros((N, N))
    A[:n, :n] = Pi.A
    A[n:2 * n, n:2 * n] = P.A
    A[2 * n:, 2 * n:] = Aq
    Br = np.vstack([Pi.B3, P.B3, np.zeros((nq, m))])
    A += Br @ uX
    A[n:2 * n] += L @ fX
    A[2 * n:] += Bq @ fX
    Bw = np.vstack([Pi.B2, P.B2, np.zeros((nq, P.q2))])
    Cz = np.hstack([Pi.Cd, np.zeros((P.q2, n + nq))])
    return A, Bw, Br, Cz


def loop_channel(problem: AdmittanceProblem, plant: AdmittanceProblem, F: Matrix, L: Matrix, Q: SS | None) -> Channel:
    """``T_z2w2`` of ``plant`` under the controller (11) of ``problem``, the gains ``theta`` in ``(B, D)`` only.

    States ``[x; x_hat; x_q; zeta_1; ...; zeta_q2]``, variables ``theta = [vec(Fd); vec(Fw2)]`` as in
    :func:`~admittance.feedforward.channels.lift` (module docstring); reduced to its observable part. For a
    free-drive desired model (Remark 1) the channel is that of the problem with the drift removed
    (:func:`admittance.freedrive.reduced_problem`, whose ``lift`` is the nominal channel): the drift's gain is
    fixed at ``F_d W = U - F X``, the variables are ``[vec(F_ds); vec(Fw2)]`` and
    :func:`admittance.freedrive.expand_gains` gives ``F_d``.

    Parameters
    ----------
    problem
        The nominal problem (the controller's model, ``A_d``, ``B_d``).
    plant
        The plant the controller runs on (same dimensions).
    F, L
        The nominal gains (13).
    Q
        The robustification (18), or ``None``.
    """
    P, Dm = problem.plant, problem.desired
    m, q2 = P.m, P.q2
    Acl, Bw, Br, Cz = _loop(problem, plant, F, L, Q)
    Ad, Bd = Dm.Ad, Dm.Bd
    if free_directions(Ad):
        # Remark 1 (free drive): the drift's gain is forced, F_d W = U - F X (admittance.freedrive); with the loop at
        # rest in the posture X_l eta it holds (Acl X_l + Br F_d W = 0), x~ = x - X_l eta takes w2 through
        # Bw - X_l L Bd, and eta leaves z2 (Cz X_l = 0: the velocity of a loop at rest). The variables are those of
        # the reduced problem, theta = [vec(F_ds); vec(Fw2)], V = F_ds (sI - As)^-1 Ls Bd + Fw2.
        modes = axis_modes(Dm)
        steady = steady_state(problem, modes)
        Xl = -np.linalg.solve(Acl, Br @ (steady.U - F @ steady.X))
        leak = float(np.linalg.norm(Cz @ Xl, 2)) / max(float(np.linalg.norm(Cz, 2) * np.linalg.norm(Xl, 2)),
                                                         np.finfo(float).tiny)
        if leak > LEAK_TOL:
            raise VerificationError(
                f"free drive: the drift of the desired model reaches the port velocity of a plant of the set "
                f"(relative {leak:.2g}): its loop is not at rest in the drifted posture")
        Bw = Bw - Xl @ (modes.L @ Bd)
        Ad, Bd = modes.As, modes.Ls @ Bd
    nd = Ad.shape[0]
    Nc = Acl.shape[0]
    nz = nd * m
    N = Nc + q2 * nz
    A = np.zeros((N, N))
    A[:Nc, :Nc] = Acl
    C = np.zeros((q2, N))
    C[:, :Nc] = Cz
    AdTm = np.kron(Ad.T, np.eye(m))
    for j in range(q2):
        K = np.kron(Bd[:, j][None, :], np.eye(m))
        zj = slice(Nc + j * nz, Nc + (j + 1) * nz)
        A[:Nc, zj] = Br @ K
        A[zj, zj] = AdTm
    B0 = np.zeros((N, q2))
    B0[:Nc] = Bw
    pv = nz + m * q2
    Bt = np.zeros((pv, N, q2))
    for i in range(nz):
        for j in range(q2):
            Bt[i, Nc + j * nz + i, j] = 1.0
    for r in range(m):
        for j in range(q2):
            Bt[nz + r + m * j, :Nc, j] = Br[:, r]
    return observable_channel(A, C, B0, Bt, np.zeros((q2, q2)), np.zeros((pv, q2, q2)))


def loop_matrix(plant: AdmittanceProblem, controller: SS) -> Matrix:
    """The state matrix of ``plant`` under the feedback ``y -> u`` of a controller ``[y; w2] -> u``, states ``[x; x_k]``.

    Parameters
    ----------
    plant
        The plant the controller runs on.
    controller
        The controller, e.g. :func:`~admittance.controller.assemble_controller`'s.
    """
    Pi = plant.plant
    Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(X, dtype=float)) for X in controller)
    Bky, Dky = Bk[:, :Pi.p], Dk[:, :Pi.p]
    return np.block([[Pi.A + Pi.B3 @ Dky @ Pi.C3, Pi.B3 @ Ck], [Bky @ Pi.C3, Ak]])


def closed_admittance(problem: AdmittanceProblem, plant: AdmittanceProblem, controller: SS) -> SS:
    """``T_z2w2`` of ``plant`` in feedback with a controller ``[y; w2] -> u`` (the loop actually built, ``w1 = 0``).

    For a free-drive desired model (Remark 1) the loop's drift (the controller's ``x_d`` along ``ker Ad``, the
    plant at rest in the posture it holds: an exact mode at 0, unobserved by the velocity) is removed by
    :func:`admittance.freedrive.quotient`, after checking it is one (:func:`admittance.freedrive.drift_basis`).

    Parameters
    ----------
    problem
        The nominal problem (dimensions).
    plant
        The plant the controller runs on.
    controller
        The controller, e.g. :func:`~admittance.controller.assemble_controller`'s.
    """
    Pi = plant.plant
    Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(X, dtype=float)) for X in controller)
    p = Pi.p
    Bkw, Dkw = Bk[:, p:], Dk[:, p:]
    A = loop_matrix(plant, controller)
    B = np.vstack([Pi.B2 + Pi.B3 @ Dkw, Bkw])
    C = np.hstack([Pi.Cd, np.zeros((Pi.q2, Ak.shape[0]))])
    D = np.zeros((Pi.q2, Pi.q2))
    if not free_directions(problem.desired.Ad):
        return SS(A, B, C, D)
    # Remark 1 (free drive): the controller's x_d (states [x_hat; x_d; x_q]) drifts; the loop at rest in the drifted
    # posture is an exact mode at 0 that the velocity does not see. Removed (the quotient by it, the same transfer).
    n, nd = Pi.n, problem.nd
    idd = np.arange(2 * n, 2 * n + nd)
    drift = drift_basis(A, idd, axis_modes(problem.desired).W, 0.0) if A.shape[0] >= 2 * n + nd else None
    leak = (math.inf if drift is None else
            max(drift.residual, float(np.linalg.norm(C @ drift.V, 2)) / max(float(np.linalg.norm(C, 2)
                                                                              * np.linalg.norm(drift.V, 2)), 1e-300)))
    if drift is None or leak > LEAK_TOL:
        raise VerificationError(
            "free drive: the loop is not at rest in the drifted posture of the desired model (relative coupling "
            f"{leak:.2g}): the controller must be (11) with the drift's gain F_d W = U - F X (admittance.freedrive)")
    Aq, Y, E = quotient(A, drift.V)
    return SS(Aq, Y @ B, C @ E, D)


def transposed_output_index(T: SS) -> tuple[bool, float, float, str]:
    """Exact passivity of ``T`` and the output index ``rho`` of ``T^T`` (``T + T^H >= 2 rho T T^H``).

    For one port the transpose is the map itself. Returns ``(passive, rho, tolerance, verdict)``
    from :func:`admittance.analysis.passivity` (``tolerance`` that of the margin).

    Parameters
    ----------
    T
        A square stable system.
    """
    res = transposed_passivity(T)
    return bool(res.passive), float(res.output_index), float(res.tolerance), res.verdict


def transposed_passivity(T: SS) -> "PassivityResult":
    """:func:`admittance.analysis.passivity` of ``T^T`` (its output index is the one the dual LMIs impose).

    Parameters
    ----------
    T
        A square stable system.
    """
    from ..analysis import passivity

    A, B, C, D = T
    return passivity(SS(A.T, C.T, B.T, D.T))


@dataclass(frozen=True)
class VertexSolution:
    """:func:`vertex_program`: the solver's status, the whitened gains ``phi`` and its value of ``gamma``."""

    status: str
    phi: NDArray[np.float64] | None
    gamma: float


def feedthrough_lmi(M: Matrix, bound: float, m: int, q2: int) -> tuple[Matrix, NDArray[np.float64]]:
    """``||F_w2||_2 <= bound`` as ``S0 + sum_i phi_i Sp[i] = [[c I, F_w2], [F_w2^T, c I]] >= 0`` (``vec(F_w2) = Mw phi``).

    Parameters
    ----------
    M
        The whitening, ``theta = M phi`` (``vec(F_w2)`` its last ``m q2`` rows, column-major).
    bound
        The bound ``c``.
    m, q2
        Shape of ``F_w2``.
    """
    Mw = M[M.shape[0] - m * q2:]
    p = M.shape[1]
    S0 = np.eye(m + q2) * float(bound)
    Sp = np.zeros((p, m + q2, m + q2))
    for i in range(p):
        G = Mw[:, i].reshape((m, q2), order="F")
        Sp[i, :m, m:], Sp[i, m:, :m] = G, G.T
    return S0, Sp


def vertex_program(ch1: Channel, vertices: Sequence[Channel], M: Matrix, *, index: float = 0.0,
                   feedthrough: float | None = None, m: int = 1, q2: int = 1) -> VertexSolution:
    """min ``||T_z1w2||`` s.t. one output-strict positive-real LMI per vertex and ``||F_w2|| <= feedthrough``.

    Parameters
    ----------
    ch1
        The exact ``z1`` channel of the nominal plant in the whitened variables ``phi``.
    vertices
        The ``z2`` channels (:func:`loop_channel`) of the vertex plants, in the variables ``phi``.
    M
        The whitening, ``theta = M phi``.
    index
        Output-strict passivity index ``rho`` imposed at every vertex (0: plain passivity).
    feedthrough
        Bound on the spectral norm of ``F_w2``, or ``None``.
    m, q2
        Shape of ``F_w2``.

    Returns
    -------
    VertexSolution
    """
    k1 = kyp_channel(ch1)
    ks = [kyp_channel(v) for v in vertices]
    p = ch1.Bt.shape[0]
    E1 = symmetric_basis(k1.order)
    Es = [symmetric_basis(k.order) for k in ks]
    pcols = np.arange(1, 1 + p)
    start = 1 + p
    c1 = np.arange(start, start + E1.shape[0])
    start += E1.shape[0]
    cols = []
    for E in Es:
        cols.append(np.arange(start, start + E.shape[0]))
        start += E.shape[0]
    nvar = start
    cones = [bounded_real_cone(k1, 0, pcols, c1, nvar, E1)]
    for k, E, c in zip(ks, Es, cols):
        cones += positive_real_cones(k, pcols, c, nvar, E, 2.0 * index)
    if feedthrough is not None:
        cones.append(make_cone("psd", *feedthrough_lmi(M, feedthrough, m, q2), pcols, nvar))
    c = np.zeros(nvar)
    c[0] = 1.0
    status, x, _ = conic_solve(c, cones)
    if x is None or status not in OK:
        return VertexSolution(status, None, np.nan)
    return VertexSolution(status, x[1:1 + p], float(x[0]))


#: Largest number of Lyapunov-variable entries (``sum N_i (N_i + 1) / 2`` over the channels) for which
#: :func:`vertex_program` is posed with the KYP LMIs; above it :func:`sampled_vertex_program` (frequency cuts)
#: is used: the KYP program's interior-point KKT system grows as the square of that count (the 7-joint arm's
#: 15 channels of order about 60, 28,000 entries, exhausted 24 GiB), the sampled one's with the gains only.
KYP_MAX_ENTRIES = 6000


def kyp_entries(ch1: Channel, vertices: Sequence[Channel]) -> int:
    """The Lyapunov-variable entries :func:`vertex_program` would carry (its size; :data:`KYP_MAX_ENTRIES`).

    Parameters
    ----------
    ch1
        The ``z1`` channel.
    vertices
        The ``z2`` channels of the plants.
    """
    return sum(k * (k + 1) // 2 for k in (ch1.order, *(v.order for v in vertices)))


def sampled_vertex_program(ch1: Channel, vertices: Sequence[Channel], M: Matrix, *, index: float = 0.0,
                           feedthrough: float | None = None, m: int = 1, q2: int = 1, max_iter: int = 40,
                           tol: float = 1e-4) -> VertexSolution:
    """:func:`vertex_program` by frequency cuts: an exchange method over sampled constraints of every plant.

    Each iterate solves ``min t`` subject to ``||T_z1w2(j w)|| <= t`` at the norm cuts (nominal plant),
    ``T_i + T_i^H >= 2 rho T_i T_i^H`` at each plant's passivity cuts, the exact necessary conditions
    of passivity at ``omega -> 0`` and ``omega -> inf`` of every plant
    (:func:`~admittance.feedforward.blocks.asymptotic_blocks`, :func:`~admittance.feedforward.blocks.dc_blocks`)
    and the feed-through bound; a fine grid then supplies the next cuts (norm peaks above ``t``, passivity
    dips of any plant), until it finds none. The result is a candidate like :func:`vertex_program`'s (a
    relaxation between the cuts): the caller certifies every plant by the exact test on the loop it builds
    and moves the gains towards ``theta = 0`` where one is not certified.

    Parameters
    ----------
    ch1
        The exact ``z1`` channel of the nominal plant in the whitened variables ``phi``.
    vertices
        The ``z2`` channels (:func:`loop_channel`) of the plants, in the variables ``phi``.
    M
        The whitening, ``theta = M phi``.
    index
        Output-strict passivity index ``rho`` at every plant (0: plain passivity).
    feedthrough
        Bound on the spectral norm of ``F_w2``, or ``None``.
    m, q2
        Shape of ``F_w2``.
    max_iter
        Largest number of programs.
    tol
        Relative level above ``t`` at which a norm peak becomes a cut.

    Returns
    -------
    VertexSolution
        Status ``"infeasible"`` when a constraint that does not depend on the gains fails, ``"max_iter"`` (with
        the last iterate) when the cuts did not settle.
    """
    from ..tolerances import CONSTANT_FAIL_TOL, CUT_MERGE_RTOL, PASSIVITY_SCREEN_TOL
    from .blocks import (
        Block,
        asymptotic_blocks,
        dc_blocks,
        independent_equalities,
        norm_block,
        passivity_block,
        passivity_violations,
        prepare_passivity,
        solve_sampled,
    )
    from .channels import SplitChannel, distinct, frequency_grid, gain_curve, local_extrema, passivity_channel
    from .restoration import admittance_scale

    pphi = ch1.Bt.shape[0]
    osp = 2.0 * float(index)
    pchs = [passivity_channel(v) for v in vertices]
    grids = [frequency_grid(ch1, v, 16) for v in vertices]
    fines = [frequency_grid(ch1, v, 240) for v in vertices]
    fine1 = frequency_grid(ch1, ch1, 240)
    norm_freqs = distinct([0.0, np.inf, *frequency_grid(ch1, ch1, 16)[1::2]])
    pass_freqs = [distinct([0.0, *g]) for g in grids]
    fixed: list[Block] = []
    for v in vertices:
        fixed += asymptotic_blocks(v, osp) + [b for b in dc_blocks(v) if osp == 0.0 or b.kind == "eq"]
    extra: list[Block] = []
    if feedthrough is not None:
        S0, Sp = feedthrough_lmi(M, feedthrough, m, q2)
        extra.append(Block(S0, np.zeros_like(S0), Sp, "psd", "feedthrough"))
    previous = None
    scales: list[float] | None = None
    pcache: dict[tuple[int, float], Block] = {}  # each cut's block is built once (a resolvent per plant and frequency)
    ncache: dict[float, Block] = {}

    def pblock(i: int, w: float) -> Block:
        if (i, w) not in pcache:
            pcache[i, w] = passivity_block(pchs[i], w, osp)
        return pcache[i, w]

    def nblock(w: float) -> Block:
        if w not in ncache:
            ncache[w] = norm_block(ch1, w)
        return ncache[w]

    for _ in range(max_iter):
        pblocks = [pblock(i, w) for i, (pch, fr) in enumerate(zip(pchs, pass_freqs)) for w in fr
                   if w > 0 or not isinstance(pch, SplitChannel) or osp > 0] + fixed
        prep = prepare_passivity(pblocks)
        if prep.worst < -CONSTANT_FAIL_TOL * prep.ref:
            return VertexSolution("infeasible", None, np.nan)
        kept, residual = independent_equalities(prep.kept)  # the plants' equalities repeat one another
        if residual > CONSTANT_FAIL_TOL:
            return VertexSolution("infeasible", None, np.nan)
        blocks = [nblock(w) for w in norm_freqs] + kept + extra
        sol = solve_sampled(blocks, pphi, start=previous)
        if sol.status not in OK or sol.phi is None:
            return VertexSolution(sol.status, None, np.nan)
        previous = sol
        if scales is None:
            scales = [admittance_scale(pch, sol.phi) for pch in pchs]
        gain = gain_curve(ch1, sol.phi)
        peaks = local_extrema(gain, fine1, True, lambda v: v > sol.t * (1 + tol))
        grew = False
        for i, (pch, fine) in enumerate(zip(pchs, fines)):
            dips = passivity_violations(pch, sol.phi, fine, PASSIVITY_SCREEN_TOL * scales[i])
            before = len(pass_freqs[i])
            pass_freqs[i] = distinct([*pass_freqs[i], *dips], rtol=CUT_MERGE_RTOL)
            grew = grew or len(pass_freqs[i]) > before
        before = len(norm_freqs)
        norm_freqs = distinct([*norm_freqs, *peaks])
        if not grew and len(norm_freqs) == before:
            return VertexSolution(sol.status, sol.phi, float(sol.t))
    # The cuts did not settle within max_iter programs: the last iterate, marked (the caller's exact tests judge it).
    return VertexSolution("max_iter", None if previous is None else previous.phi,
                          np.nan if previous is None else float(previous.t))
