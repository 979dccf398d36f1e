"""Feed-forward gains ``(F_d, F_w2)`` of problem (14), solved to the global optimum with a certificate.

With the nominal gains ``(F, L)`` fixed, the paper chooses the feed-forward gains by

.. math::

    \\min_{F_d, F_{w_2}} \\|T_{z_1 w_2}\\|_\\infty \\quad\\text{s.t.}\\quad
    T_{z_2 w_2}(j\\omega) + T_{z_2 w_2}(j\\omega)^H \\succeq 0 \\;\\; \\forall \\omega   \\qquad (14)

with ``T_z1w2`` and ``T_z2w2`` the maps (15). The paper solves (14) with MATLAB
``systune`` (a local, nonsmooth method). This module solves it globally.

**Convexity.** Write ``A_f = A + B3 F``, ``C_f = C1 + D13 F``. Equation (15) is
the series connection of the feed-forward ``V(s) = F_d (sI - A_d)^{-1} B_d + F_w2``
and the fixed loop, so

.. math::

    T_{z_1 w_2} = \\underbrace{C_f (sI-A_f)^{-1} B_2 - C_1 (sI-A_d)^{-1} B_d}_{G_1}
                  + \\underbrace{(C_f (sI-A_f)^{-1} B_3 + D_{13})}_{H_1} V, \\qquad
    T_{z_2 w_2} = C_d (sI-A_f)^{-1} B_2 + C_d (sI-A_f)^{-1} B_3 V,

affine in ``theta = (F_d, F_w2)``. In the realization (15) the gain ``F_d`` sits
in the state matrix (``B3 F_d``), where a KYP inequality would be bilinear in it
and in the Lyapunov variable.

**A realization with the gains in B and D only.** Column ``j`` of ``V`` is
``F_d psi_j + F_w2 e_j`` with ``psi_j = (sI - A_d)^{-1} b_{d,j}``, and
``F_d psi_j = (psi_j^T kron I_m) vec(F_d)``. The row ``psi_j^T kron I_m`` has the
realization ``(A_d^T kron I_m, I, b_{d,j}^T kron I_m, 0)``, so with the states
``[x; x_g; zeta_1; ...; zeta_q2]`` (``x_g`` the desired model inside ``G1``)

.. math::

    \\dot x = A_f x + B_3 \\textstyle\\sum_j (b_{d,j}^T \\otimes I_m) \\zeta_j + (B_2 + B_3 F_{w_2}) w_2,
    \\quad \\dot x_g = A_d x_g + B_d w_2,
    \\quad \\dot\\zeta_j = (A_d^T \\otimes I_m) \\zeta_j + \\mathrm{vec}(F_d)\\, w_{2,j},

and ``z1 = C_f x - C1 x_g + D13 sum_j (b_{d,j}^T kron I_m) zeta_j + D13 F_w2 w2``,
``z2 = Cd x``. The state and output matrices are fixed; ``theta`` enters the
input and feed-through matrices only, affinely. (Checked against
:func:`admittance.closedloop.nominal_maps` in the tests.)

**The dual KYP lemma is exact here.** With ``(C, A)`` fixed, the dual bounded-real
and positive-real inequalities (those of the transposed systems, Lyapunov
variables ``Q1``, ``Q2``)

.. math::

    \\begin{bmatrix} AQ_1 + Q_1A^T & B(\\theta) & Q_1C^T \\\\ B(\\theta)^T & -\\gamma I & D(\\theta)^T \\\\
    CQ_1 & D(\\theta) & -\\gamma I\\end{bmatrix} \\preceq 0, \\qquad
    AQ_2 + Q_2A^T \\preceq 0,\\;\\; Q_2 C^T = B(\\theta)

are jointly linear in ``(Q1, Q2, theta, gamma)``. By the non-strict KYP lemma
(Rantzer 1996, Theorem 1, applied to the transposed systems) each is
*equivalent* to its frequency-domain inequality whenever ``(C, A)`` is
observable, for every ``theta`` (``A`` is Hurwitz, so ``Q1, Q2 >= 0`` follow).
Each channel is therefore reduced to its observable part (an orthogonal block
Krylov staircase, which keeps ``B(theta)`` affine), and the semidefinite program
has the optimal value of (14): its optimum is the global optimum, not a
conservative bound. Three numerical points, each a departure from the textbook
LMI with its reason:

* ``T_z2w2`` is strictly proper, so the positive-real LMI has a zero ``(2,2)``
  block and its off-diagonal block must vanish: it is imposed as the equality
  ``Q2 C^T = B(theta)`` (the textbook form has no interior). For that pair
  ``T + T^H = C X (-(AQ_2+Q_2A^T)) X^H C^T`` with ``X = (j omega I - A)^{-1}``.
* The velocity admittance of a joint vanishes at DC for every gain
  (``T_z2w2(0) = 0``); by the identity above ``(AQ_2 + Q_2A^T) X(0)^T C^T = 0``
  at every feasible point, so that face is imposed as an equality and the
  inequality on its complement (facial reduction); without it the solver
  returns gains that violate passivity near DC.
* The program is posed in coordinates balanced for the whole input family
  ``[B0, Bt_1, ..., Bt_p]`` (``B(phi) = B0 + sum phi_i Bt_i``), and states with
  Hankel singular value below ``KYP_TRUNCATION`` times the largest are dropped
  (an H-infinity change of at most ``2 sum(dropped) sqrt(1 + |phi|^2)``): weakly
  observable directions otherwise make the KYP variables unbounded and the
  solver fail. The gains are scaled (whitened) by their effect on the maps.

The program is handed to Clarabel directly (no modelling layer: it costs more
than the solve on problems this size).

**Certificate.** The returned ``hinf_z1w2`` is the exact norm
(:func:`admittance.analysis.hinf_norm`) of the closed loop (15) built with the
returned gains, and passivity is the exact positive-real test
(:func:`admittance.analysis.passivity`), never the solver's claim; the norm is
also checked against the sampled gain on a frequency grid. The lower bound is
the larger of two bounds, each the value of a *relaxation* of (14), valid for
any gains:

* the unstructured model-matching bound ``max_omega ||(I - P(omega)) G1(j omega)||``,
  ``P`` the orthogonal projector onto the range of ``H1(j omega)``: it drops
  passivity and lets ``V(j omega)`` be any complex matrix, and is solved exactly
  (an SVD) on a frequency grid. For the paper's example it is attained at DC and
  equals the optimum, ``4 / sqrt(1 + 1e-4)``;
* the frequency-sampled relaxation: norm and positive-real constraints at the
  frequencies where the returned gains are active (and their neighbours), on a
  coarse grid, and the exact necessary conditions of passivity in the limits
  ``omega -> inf`` (``C B`` symmetric, ``-(C A B + (C A B)^T) >= 0``) and, when
  ``T_z2w2(0) = 0``, ``omega -> 0``. It is bounded through weak duality: the
  solver's multipliers are projected onto their cones, purified of the padding
  an interior-point method stopped early leaves on inactive directions (which
  costs ``N mu`` in the bound), repaired to solve the dual equations to rounding
  by a correction scaled by each multiplier (so it stays in the cone's face),
  and the remaining residual is charged against a proven bound on the distance
  from the returned gains to any optimum, so the bound is valid whatever the
  solver's accuracy (``tests/test_certificate.py`` checks it against CVXOPT's
  value of the same program). The sampled constraints themselves carry rounding errors, which
  near DC (where ``T_z2w2 + T_z2w2^H`` vanishes to second order while its terms
  do not) can be as large as the constraint: every constraint is evaluated at
  the returned, exactly feasible gains, those that fail there by more than
  ``NOISY_BLOCK`` of their size are dropped and the others loosened by twice
  their measured error (:func:`~admittance.feedforward.certificate.rounding_safe`). Below a crossover frequency the
  passivity constraints are imposed on ``T_z2w2 / omega^2``, computed without
  that cancellation (:class:`~admittance.feedforward.channels.SplitChannel`).
  The cutting-plane method's last program before any output-strict tightening is
  such a relaxation too: its multipliers are tried first, through the same
  rounding safeguards and weak-duality bound, and the certificate solves a
  relaxation of its own only when they fall short of the gap asked for
  (:func:`~admittance.feedforward.certificate.certify`).

**Passivity restoration.** When the actuators can impose the desired dynamics
exactly (``B3 (F + F_d) = A_d - A``, ``B3 F_w2 = B_d - B_2``: every mechanical
plant with a desired model of its own order), those model-matching gains are
exactly passive (``T_z2w2`` is then the desired admittance) and serve as an
anchor: gains that fail the exact test are moved the smallest fraction of the
way towards it that passes (:func:`~admittance.feedforward.restoration.restore`; the passive set is convex, so
this succeeds, and the norm grows by at most that fraction of the difference).
Otherwise, if the solver's gains fail the exact test (the
equality ``Q2 C^T = B`` holds only to solver tolerance, which leaves a small
non-symmetric ``C B``: a high-frequency violation for several inputs), the pair
``(Q2, theta)`` is projected onto the equality exactly; if that is not enough,
the constraint is tightened to output-strict passivity ``T + T^H >= eps T T^H``
(a Schur-complement LMI, compatible with ``T_z2w2(0) = 0``) and the problem
re-solved. The result records it (``tightened``, ``note``). When the only
passive choice is ``T_z2w2 = 0`` (the feed-forward cancels ``w2`` in ``z2``:
``Cd`` not colocated with ``B2``) a numerically zero admittance cannot be
certified and :class:`~admittance.exceptions.VerificationError` says so.

**Remark 2 (H2 objective).** ``||T_z1w2||_2`` is finite only if ``T_z1w2`` is
strictly proper, that is ``D13 F_w2 = 0``; with ``D13`` of full column rank
(``R1 > 0``) this forces ``F_w2 = 0`` and removes the direct force feed-forward
that (14) is meant to tune (in the paper's example the optimum is decided at
DC, where perfect tracking needs ``u = 4 tau``). No H2 variant is offered.

**Scale.** A problem that decouples in some orthogonal coordinates (a chain of
joints) is solved block by block (:mod:`admittance.decomposition`, ``split``):
each block is certified, and the assembly is verified on the whole loop.
Otherwise the lifted realization has ``2n + q2 n m`` states before reduction;
the KYP program has ``O(N^2)`` variables, which is slow and less accurate beyond
a few tens of states. ``method="cutting-plane"`` solves a growing
frequency-sampled program instead (only ``theta`` and ``t`` as variables): each
iterate is screened on a fine grid, then checked with the exact norm and
passivity test, whose worst frequencies become cuts. ``method="auto"`` picks by
size (``AUTO_KYP_MAX_STATES``) and promises the certified gap ``GAP_TARGET``
(1e-6): a KYP answer certified only to a larger gap (the interior-point solution
of a badly conditioned LMI sits up to 1e-4 from the optimum) is polished by the
cutting-plane method seeded with it; a KYP solver failure falls back to the
cutting-plane method; a gap still above the target is polished with the
minimizer of the certificate's own relaxation (restored towards the
model-matching gains if needed); each is recorded in ``note``, as is a gap that
stays above the target. When the last method finds no gains that pass the exact
passivity test, and even the exact model-matching gains (whose admittance is the
desired one) fail it within its rounding level, the error says that the test is
decided by rounding in the given state coordinates. The cutting-plane programs impose the norm as an LMI only at
the frequencies the iterates made active (elsewhere through the implied
Frobenius-norm cone, which the solver handles far more cheaply), start from the
exactly passive model-matching gains and any seed, and stop as soon as the best
candidate is within ``tol`` of the model-matching lower bound.

**Modules**, in the order of the method:

* :mod:`~admittance.feedforward.channels` — the lifted realization (``lift``), its
  observable reduction, whitening of the gains, the KYP channel (balanced,
  truncated), the DC structure (``dc_null``, ``SplitChannel``) and frequency helpers;
* :mod:`admittance._conic` — the Clarabel interface (cones, ``svec``, statuses, multipliers);
* :mod:`~admittance.feedforward.kyp` — the KYP LMI with the DC facial reduction;
* :mod:`~admittance.feedforward.blocks` — the frequency-sampled constraints and their program;
* :mod:`~admittance.feedforward.restoration` — exact evaluation, the model-matching anchor, restoration;
* :mod:`~admittance.feedforward.certificate` — the certified lower bound (model matching, dual bound);
* :mod:`~admittance.feedforward.drivers` — the KYP and cutting-plane methods, each returning a ``DriverResult``;
* :mod:`~admittance.feedforward.free_drive` — the free-drive strategy (Remark 1): (14) on the problem with the
  desired model's drift removed (:mod:`admittance.freedrive`), mapped back and verified;
* :mod:`~admittance.feedforward.design` — :func:`feedforward_design` and :class:`FeedforwardDesign`.
"""

from __future__ import annotations

from .certificate import GAP_TARGET
from .design import AUTO_KYP_MAX_STATES, METHODS, FeedforwardDesign, feedforward_design

__all__ = ["FeedforwardDesign", "feedforward_design", "METHODS", "AUTO_KYP_MAX_STATES", "GAP_TARGET"]
