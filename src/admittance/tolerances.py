"""Every numerical tolerance and limit of the package, each with the reason for its value.

One place for the numbers that decide "zero", "on the axis", "accurate enough"
and "too large to compute exactly". The modules that use them import them from
here (and keep their historical names, e.g. ``admittance.analysis.positive_real.AXIS_TOL``).
Where two tests of the same kind need different values, they have different
names and the comment says why. Tolerances are relative to the data's scale
unless the name says otherwise. This module imports nothing, so that any layer
can use it.
"""

from __future__ import annotations

__all__ = [
    # stability and the imaginary axis
    "STABILITY_RTOL", "HAMILTONIAN_AXIS_TOL", "MODE_AXIS_TOL", "PASSIVITY_AXIS_TOL", "CROSSING_AXIS_RTOL",
    "COLLISION_RTOL",
    # rank decisions
    "PBH_RANK_TOL", "STAIRCASE_RANK_TOL", "WHITENING_RANK_TOL", "COUPLING_TOL", "MODEL_MATCHING_TOL",
    # Riccati equations
    "RESIDUAL_TOL", "RESIDUAL_WARN", "CARE_SYMMETRY_TOL", "CARE_PSD_TOL", "HAMILTONIAN_PSD_TOL",
    "HAMILTONIAN_SYMMETRY_TOL", "BASIS_COND_MAX",
    # norms and level sets
    "GAMMA_RTOL", "HINF_RTOL", "LEVELSET_RTOL", "TRUSTED_ERROR", "RESIDUE_TOL", "ELIMINATION_LIMIT",
    "MAX_PROBED_CROSSINGS", "H2_LYAPUNOV_TOL",
    # Theorem 2
    "THEOREM2_RTOL", "ROUNDING_CAP", "EXACT_MAX_STATES",
    # feed-forward design (14)
    "SOLVER_TOL", "CERTIFICATE_TOL", "GAP_TARGET", "KYP_TRUNCATION", "NOISY_BLOCK", "BLOCK_SLACK", "OSP_LADDER",
    "AUTO_KYP_MAX_STATES", "DC_NULL_TOL", "INFEASIBLE_MARGIN_TOL", "CONSTANT_BLOCK_TOL", "VANISHING_TOL",
    "ASSEMBLY_TOL", "RESTORATION_COST_TOL", "NORM_CROSSCHECK_RTOL", "TIGHT_BOUND_RTOL", "PEAK_BAND", "VALLEY_BAND",
    "PINNED_RTOL", "DUAL_SUPPORT_RTOL", "DUAL_PURIFY_LEVELS", "ROUNDING_VERDICT_FACTOR", "CONSTANT_FAIL_TOL", "PASSIVITY_SCREEN_TOL", "CUT_MERGE_RTOL",
    "EQUALITY_RANK_RTOL",
    "FREQUENCY_MERGE_RTOL", "STALL_MARGIN", "MARGIN_SOLVER_TOL", "RESTORATION_BISECTION_RTOL",
    "IPM_INACCURATE_TOL", "MODAL_COND_MAX",
    # deployment at a rate (admittance.export.rate)
    "RATE_TIGHTENING", "AFFINITY_RTOL",
    # free-drive desired models (Remark 1)
    "FREE_AXIS_TOL", "DRIFT_LEAK_TOL", "DRIFT_RESIDUE_TOL", "SAMPLED_FACE_RATIO",
    # simulation
    "MAX_STEPS",
]

# --------------------------------------------------------------------------------------------
# Stability and the imaginary axis.
# --------------------------------------------------------------------------------------------

#: A pole ``p`` counts as stable when ``Re p < -(STABILITY_RTOL |p| + 100 eps ||A||_1)``: relative to the pole
#: itself, so that slow lightly damped modes of stiff systems stay stable, plus the rounding level of the
#: eigenvalue computation. The one stability rule (:func:`admittance._lti.unstable_pole`); where the poles'
#: rounding is estimated from the data (Riccati closed loops), :func:`admittance._lti.stability_verdict`
#: compares with :data:`ROUNDING_VERDICT_FACTOR` times that estimate instead (three-way: undecided between).
STABILITY_RTOL = 1e-10
#: Hamiltonian eigenvalues with ``|Re l| <= HAMILTONIAN_AXIS_TOL max|l|`` count as imaginary (no stabilizing
#: solution of (17)): the Hamiltonian's eigenvalues come in pairs ``+-l``, so the test is against the spectrum.
HAMILTONIAN_AXIS_TOL = 1e-10
#: A mode ``l`` of ``A`` is on the axis (Assumption 3) or unstable (Assumption 1) when
#: ``|Re l| <= MODE_AXIS_TOL max(|l|, 1e-12 ||A||)``: looser than the stability rule on purpose, since an
#: assumption reported to hold must hold with room to spare.
MODE_AXIS_TOL = 1e-9
#: Default relative distance (to ``|p|``) from the imaginary axis within which a pole counts as *on* it for
#: the passivity test (a lossless mode): poles computed from a realization with gains of ``1e3`` carry
#: relative errors far above ``STABILITY_RTOL``, and calling such a mode stable would miss its residue test.
PASSIVITY_AXIS_TOL = 1e-8
#: Relative distance from the axis below which a level-set pencil eigenvalue counts as a crossing. Generous on
#: purpose: a false crossing costs one evaluation, a missed one could stop the iteration early.
CROSSING_AXIS_RTOL = 1e-6
#: Collision zone of the mirror pairs: with ``l = lambda / scale``, an eigenvalue with
#: ``|Re l| |l| <= COLLISION_RTOL^2`` (near the origin) or ``|Re l| <= COLLISION_RTOL^2 |l|^3`` (near
#: infinity) counts as a crossing at ``|lambda|``. A pair ``+/- j w`` perturbed by ``eps * scale`` gets
#: ``|Re l| |l| ~ eps``; 1e-6 leaves a factor of several thousand over that.
COLLISION_RTOL = 1e-6

# --------------------------------------------------------------------------------------------
# Rank decisions.
# --------------------------------------------------------------------------------------------

#: Smallest relative singular value of a PBH matrix that counts as full rank (Assumptions 1 and 3): the data
#: come from a user's model, with entries correct to perhaps 1e-12, so below 1e-9 the rank is not known.
PBH_RANK_TOL = 1e-9
#: Relative rank tolerance of the observability staircase of the lifted realization (14): the lifted matrices
#: are built exactly from the problem data (entries 0, 1 and the plant's), so a tighter cut is safe, and a
#: looser one would drop weakly observable directions that the KYP program needs.
STAIRCASE_RANK_TOL = 1e-10
#: Directions of the feed-forward gains whose whitened sensitivity is below this (relative to the largest)
#: change neither map (gains on uncontrollable modes of ``(Ad, Bd)``) and are dropped.
WHITENING_RANK_TOL = 1e-10
#: Entries of the transformed matrices below this, relative to the matrix's largest entry, count as zero when
#: a problem is split into decoupled blocks (the dropped coupling is reported).
COUPLING_TOL = 1e-9
#: The model-matching equations ``B3 X = [Ad - A, Bd - B2]`` have an exact solution when the residual is below
#: this, relative to the size of their terms: a rounding-level residual, not an approximation.
MODEL_MATCHING_TOL = 1e-10

# --------------------------------------------------------------------------------------------
# Riccati equations (13) and (17).
# --------------------------------------------------------------------------------------------

#: Largest accepted relative residual of a Riccati solution (beyond it the solve fails).
RESIDUAL_TOL = 1e-6
#: Relative residual above which the CLI warns that the solution is inaccurate.
RESIDUAL_WARN = 1e-8
#: Largest relative asymmetry ``||X - X'|| / ||X||`` of a solution of (13) returned by SciPy's solver, which
#: works on a symmetric problem: anything above rounding means it failed.
CARE_SYMMETRY_TOL = 1e-8
#: ``X`` of (13) with ``min eig(X) < -CARE_PSD_TOL max(1, ||X||)`` is not positive semidefinite.
CARE_PSD_TOL = 1e-9
#: ``P`` of (17) with ``min eig(P) < -HAMILTONIAN_PSD_TOL ||P||`` is not positive semidefinite: looser than
#: :data:`CARE_PSD_TOL` because ``P = U2 U1^{-1}`` from an ordered Schur form degrades near ``gamma_opt``.
HAMILTONIAN_PSD_TOL = 1e-8
#: Largest relative asymmetry of a Hamiltonian solution ``P = U2 U1^{-1}`` of (17) (not symmetric by
#: construction; its asymmetry grows with the condition of ``U1``, bounded by :data:`BASIS_COND_MAX`).
HAMILTONIAN_SYMMETRY_TOL = 1e-6
#: Largest condition number of the stable-subspace basis ``U1`` (``P = U2 U1^{-1}``).
BASIS_COND_MAX = 1e12

# --------------------------------------------------------------------------------------------
# Norms, passivity, level sets.
# --------------------------------------------------------------------------------------------

#: Default relative tolerance of the bisection for ``gamma_opt``.
GAMMA_RTOL = 1e-6
#: Relative accuracy of the closed-loop H-infinity norms of the robust design: near ``gamma_opt`` the central
#: loop's norm approaches ``gamma`` quadratically (``gamma - ||T|| ~ 1e-8 gamma`` at
#: ``gamma = (1 + 1e-4) gamma_opt`` on the paper's example), so the check ``||T|| < gamma`` needs it tight.
HINF_RTOL = 1e-12
#: Relative accuracy of the passivity margin and output-index level sets.
LEVELSET_RTOL = 1e-10
#: A value of ``rho(w)`` is used only if its estimated error is below this (relative). The estimate is an
#: upper bound; 1e-10 discarded every value around a minimum near a zero of ``G``, and the iteration then
#: returned a larger index without warning.
TRUSTED_ERROR = 1e-8
#: Relative tolerance (to ``||C_k|| ||B_k||``) of the residue tests of the passivity test: simple, Hermitian,
#: PSD, zero.
RESIDUE_TOL = 1e-8
#: Largest accepted amplification ``|Mzu| |R'^{-1}| |Muz| / |Mzz|`` for the Schur-complement route of the
#: level-set pencil; above it the reciprocal system is tried, then QZ.
ELIMINATION_LIMIT = 1e4
#: At the informative level of :func:`~admittance.analysis.hinf_upper_bound`, more reported crossings than
#: this are not probed (rounding floods a near-flat gain with spurious crossings).
MAX_PROBED_CROSSINGS = 40
#: Largest relative residual of the controllability Lyapunov equation of :func:`~admittance.analysis.h2_norm`.
H2_LYAPUNOV_TOL = 1e-8

# --------------------------------------------------------------------------------------------
# Theorem 2.
# --------------------------------------------------------------------------------------------

#: Largest accepted ``||T_a - T_b||_inf / ||T_b||_inf`` of Theorem 2. The residuals are rounding
#: errors: about ``1e-11`` on the paper's example at ``gamma = 11`` (gains of order ``1e3``), median ``1e-14``
#: and worst ``5e-9`` over 300 random plants (``n <= 6``) designed at ``gamma = 1.01 gamma_opt``, where the
#: near-optimal central controller has gains of order ``1e4``. ``1e-7`` keeps a margin above that while any
#: structural error (a wrong sign in (18)) gives relative residuals of order one. Where the realizations
#: compared are so ill-conditioned that their first-order rounding level
#: (:func:`~admittance.analysis.norms.rounding_floor`) exceeds it, that level is the tolerance, up to
#: :data:`ROUNDING_CAP`: nothing below it can be told apart from rounding.
THEOREM2_RTOL = 1e-7
#: The rounding level never loosens a Theorem 2 check beyond this: where the realizations are so
#: ill-conditioned that their rounding level exceeds it, the check is held to it.
ROUNDING_CAP = 1e-4
#: Largest difference realization (states) whose Theorem 2 residual is computed as an exact norm; above it,
#: a certified upper bound (one or two pencil solves instead of the several of the norm).
EXACT_MAX_STATES = 300

# --------------------------------------------------------------------------------------------
# Feed-forward design (14).
# --------------------------------------------------------------------------------------------

#: Interior-point tolerance (Clarabel gap and feasibility) of the main solves: the certificate needs the
#: multipliers accurate, and Clarabel reaches 1e-10 on these programs (it is loosened if the solver stalls).
SOLVER_TOL = 1e-10
#: Relative tolerance of the certificate check ``lower_bound <= hinf_z1w2`` (the exact norm's own accuracy
#: is 1e-10; the bound is computed from a different realization).
CERTIFICATE_TOL = 1e-8
#: The certified relative gap ``method="auto"`` promises (issue 12): above it, auto tries the other method
#: and says so in the result's note when it cannot reach it.
GAP_TARGET = 1e-6
#: Relative Hankel singular value below which a state is dropped from the KYP program: such directions make
#: the KYP variables unbounded; dropping them changes the maps by at most ``2 sum(dropped)`` (relative).
KYP_TRUNCATION = 1e-12
#: A sampled constraint whose computed value at the returned (exactly feasible) gains is outside its cone by
#: more than this, relative to the size of its terms, is rounding noise (e.g. ``T + T^H`` near DC, where it
#: vanishes to second order and the terms cancel) and is left out of the relaxation.
NOISY_BLOCK = 1e-6
#: Every constraint kept in the certificate's relaxation is loosened by at least this, relative to its terms.
BLOCK_SLACK = 1e-10
#: Output-strict-passivity indices (relative to ``||T_z2w2||``) tried when passivity must be restored: from
#: barely tightened (cost ~1e-6 in the norm) to clearly inside the passive set.
OSP_LADDER = (1e-6, 1e-4, 1e-2)
#: Largest reduced order (sum over both channels) that ``method="auto"`` gives to the KYP program (its
#: ``O(N^2)`` variables make it slower and less accurate than the cutting-plane method beyond that).
AUTO_KYP_MAX_STATES = 40
#: ``T_z2w2(0) + T_z2w2(0)^T`` vanishes on a direction (for every gain) when its singular value is below this,
#: relative to the Hermitian part elsewhere on the axis and to the rounding of ``-C A^{-1} B``.
DC_NULL_TOL = 1e-9
#: A best achievable passivity margin below ``-INFEASIBLE_MARGIN_TOL ||T_z2w2||`` proves (14) infeasible; above
#: it the failure is numerical (solver tolerance), not a proof.
INFEASIBLE_MARGIN_TOL = 1e-7
#: A sampled passivity block whose variable part is below this, relative to the largest block, does not depend
#: on the gains (``T_z2w2(0) = 0`` for every gain): it is checked once, not imposed.
CONSTANT_BLOCK_TOL = 1e-12
#: ``T_z2w2`` is numerically zero when its input matrix is below this next to its parts (the feed-forward
#: cancels ``w2`` in ``z2``; a zero admittance cannot be certified passive).
VANISHING_TOL = 1e-5
#: The assembled norm of a decoupled problem must equal the largest block norm to this (relative): the blocks
#: are exact in orthogonal coordinates, so only rounding separates them.
ASSEMBLY_TOL = 1e-7
#: A restoration towards the anchor is accepted when it costs at most this (relative) in ``||T_z1w2||``;
#: otherwise the other restorations are tried.
RESTORATION_COST_TOL = 1e-6
#: No sampled gain of ``T_z1w2`` may exceed the exact norm by more than this (relative): the norm is accurate
#: to 1e-10, so a larger excess means the level set missed a peak and the design is not certified.
NORM_CROSSCHECK_RTOL = 1e-7
#: A model-matching bound within this (relative) of the achieved norm is tight to rounding: the sampled
#: relaxation cannot improve it and is not solved.
TIGHT_BOUND_RTOL = 1e-10
#: Local maxima of the sampled gain within this (relative) of the norm are the active frequencies of the
#: certificate's relaxation (with neighbours at 0.1 % and 1 %, since flat maxima move with the gains).
PEAK_BAND = 1e-2
#: Local minima of ``lambda_min(T_z2w2 + T_z2w2^H)`` below this fraction of its size are the active passivity
#: frequencies of the relaxation.
VALLEY_BAND = 1e-3
#: The sampled norm constraints pin down the gains only if the smallest singular value of their map exceeds
#: this (relative to the largest); otherwise the dual bound has no finite radius and is not used.
PINNED_RTOL = 1e-12
#: A multiplier's eigen-direction (or entry) above this, relative to the largest multiplier, may be corrected
#: when the dual equations are refined; smaller ones are left at zero (they would leave the cone).
DUAL_SUPPORT_RTOL = 1e-9
#: Levels (relative to the largest multiplier) below which the solver's multipliers are zeroed before the dual
#: equations are repaired; each gives a valid bound and the best is kept. An interior-point method stopped at
#: barrier parameter mu pads every inactive direction with about mu / slack, which costs N mu in the bound;
#: 1e-4 is well below the active multipliers of the sampled relaxations seen (1e-3 .. 1 of the largest).
DUAL_PURIFY_LEVELS = (0.0, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4)
#: An exact passivity test that fails by less than this many times its own rounding-level estimate is decided by
#: rounding (the estimate is an order of magnitude: 8 (n + 1) eps times the size of the terms that cancel). The
#: same factor makes a pole within this many times its rounding estimate of the axis "undecided"
#: (:func:`admittance._lti.stability_verdict`; the estimate, eps ||H|| kappa, is first order too).
ROUNDING_VERDICT_FACTOR = 10.0
#: A passivity constraint that does not depend on the gains and fails by more than this (relative to the
#: largest block) proves (14) infeasible; below it the failure is rounding.
CONSTANT_FAIL_TOL = 1e-9
#: The fine-grid screen of a cutting-plane iterate reports passivity violations deeper than this, relative to
#: ``||T_z2w2||``, as cuts (shallower ones are left to the exact test).
PASSIVITY_SCREEN_TOL = 1e-9
#: Passivity cuts closer than this (relative) are merged: the exact test's worst frequency is refined to about
#: 1e-8, so closer cuts repeat one constraint and upset the solver.
CUT_MERGE_RTOL = 1e-7
#: Directions of the stacked exact equalities of several plants (``G1``, ``CB`` symmetric) with singular value below
#: this, relative to the largest, are rounding of repeated rows, not constraints (7-joint cell: 9e-4, then 7e-12).
EQUALITY_RANK_RTOL = 1e-8
#: Default relative distance below which two candidate frequencies are one.
FREQUENCY_MERGE_RTOL = 1e-9
#: Exact passivity violations smaller than this (relative to ``||T_z2w2||``) that persist for three iterates
#: trigger output-strict tightening (the iterates creep along the boundary otherwise).
STALL_MARGIN = 1e-6
#: Interior-point tolerance of the best-margin program (an infeasibility proof needs only the sign, and the
#: program has no interior at the optimum of (14)).
MARGIN_SOLVER_TOL = 1e-9
#: Relative accuracy an iterate of the dense interior-point method (:mod:`admittance._ipm`) must have reached for
#: ``"optimal_inaccurate"`` when it stalls before the requested tolerance: rounding in the normal equations stalls
#: the dual residual at 1e-7..1e-6 on badly scaled programs (the actuated Panda's, t ~ 8000) while the primal
#: point is feasible to 1e-14 and the gap is closed. Two decades tighter than Clarabel's own "almost solved"
#: (1e-4 / 5e-5); the design judges iterates by exact tests and certifies its bound separately.
IPM_INACCURATE_TOL = 1e-6
#: Largest condition number of the eigenvector matrix for which :class:`admittance._response.ResolventFamily`
#: evaluates modally: errors about ``cond(V) eps`` relative, far below what its users (fine-grid screens whose
#: findings the exact tests confirm) resolve.
MODAL_COND_MAX = 1e8
#: Relative width to which the restoration fraction towards the anchor is bisected.
RESTORATION_BISECTION_RTOL = 1e-2

# --------------------------------------------------------------------------------------------
# Deployment at a sampling rate (admittance.export.rate).
# --------------------------------------------------------------------------------------------

#: Tightening of the sampled-passivity constraints of the rate-aware feed-forward, relative to each block's
#: size, tried in order (from none to clearly inside the passive set).
RATE_TIGHTENING = (0.0, 1e-6, 1e-4, 1e-3, 1e-2)
#: Relative tolerance of the affinity check of the sampled admittance in the gains.
AFFINITY_RTOL = 1e-8

# --------------------------------------------------------------------------------------------
# Free-drive desired models (Remark 1): admittance.freedrive.
# --------------------------------------------------------------------------------------------

#: An eigenvalue of ``Ad`` within ``FREE_AXIS_TOL ||Ad||`` of 0 is a free axis (zero desired stiffness). It
#: decides on the user's data, never on a computed loop: ``k_d = 0`` gives an eigenvalue exactly 0, and a
#: stiffness of ``1e-9 ||Ad||`` is far below any physical spring.
FREE_AXIS_TOL = 1e-9
#: Largest relative residual of the steady-state condition ``A X + B3 U = 0``, ``C1 X + D13 U = C1d W``, and of
#: the couplings of the removed drift modes, that counts as rounding: a formulation that cannot be finite has
#: residuals of order one (the paper's (9) on its joint: 1.3e-3, the holding effort against the position
#: weight), the rounding of a correct one is ~1e-15.
DRIFT_LEAK_TOL = 1e-8
#: The desired model's residue at ``s = 0`` (``Cdd W L Bd``) is zero below this, relative to
#: ``||Cdd|| ||W L|| ||Bd||``: a velocity output does not see the drift, and rounding leaves ~1e-17 there,
#: which a test relative to the residue itself would call non-symmetric.
DRIFT_RESIDUE_TOL = 1e-12
#: A sampled-passivity block of the rate-aware design whose directions differ in size by more than this (the
#: smallest eigenvalue of ``sum H H^H`` over the largest) is scaled by a congruence: a mixed free-drive
#: admittance vanishes at DC on its spring axes (``~w^2``) but not on its free ones, and the unscaled block
#: has no interior (Clarabel failed on the mixed two-link arm; 1e-6 did not trigger at its 0.13 rad/s
#: ratio of 1e-5; the two-link arm with springs is not scaled and its result is bit-identical).
SAMPLED_FACE_RATIO = 1e-3


# --------------------------------------------------------------------------------------------
# Simulation.
# --------------------------------------------------------------------------------------------

#: Largest number of integration steps a scenario may ask for (memory grows linearly with it).
MAX_STEPS = 2e7


# --------------------------------------------------------------------------------------------
# The deployed loop (admittance.envelope).
# --------------------------------------------------------------------------------------------

#: Rounding allowance of the envelope's stability decisions, relative (to 1 for a spectral radius, to
#: ``1 + ||A||`` for a singular value of ``zI - A``): the transition matrices are ~10 x 10 products of a
#: matrix exponential (relative accuracy ~1e-15), and 1e-12 leaves a factor ~100 above that while staying far
#: below any margin that matters physically (a spectral radius of 1 - 1e-12 at 1 kHz is a pole at -1e-9 /s).
ENVELOPE_ROUNDING = 1e-12
#: Relative change of the lifted port-passivity margin between the two finest liftings below which the margin is
#: called converged in the number of sub-samples N (the lifting's error is O(1/N): a change of 5 % between N and
#: 2N puts the N -> infinity limit within ~5 % of the finest value).
LIFTING_CONVERGENCE_RTOL = 0.05

__all__ += ["ENVELOPE_ROUNDING", "LIFTING_CONVERGENCE_RTOL"]

#: Relative shortfall of a member's exact output-strict passivity index below the declared one that the envelope
#: design calls "undecided" rather than "fails": the index comes from the level-set test (relative accuracy ~1e-9),
#: and 1e-6 keeps the verdict off the rounding while far below any damping that matters physically.
ENVELOPE_INDEX_RTOL = 1e-6

#: Fraction below a measured stability crossing (limb inertia, contact stiffness) where the certified range of the
#: deployed-loop certificate ends: at the crossing the spectral radius is 1 and no cell around it can be certified;
#: 1 % leaves the small-gain test a margin while naming a limit within 1 % of the measured one.
ENVELOPE_LIMIT_BACKOFF = 0.01

#: A member whose passivity margin is negative only at rounding level (``T_z2w2(0) = 0`` for every gain on a
#: model with stiffness: the margin at DC is the rounding of a vanishing response, -7e-11 on the 7-joint arm) is
#: still certified when that margin is at DC and its output index ``rho`` (computed with the Laurent expansion at DC,
#: so unaffected by that rounding) is positive beyond rounding, ``rho * ||T|| >= ENVELOPE_INDEX_FLOOR`` (``||T||`` the
#: largest gain on a frequency grid): ``T + T^H >= 2 rho T T^H >= 0``.
#: 1e-8 is ten times the level-set test's relative accuracy.
ENVELOPE_INDEX_FLOOR = 1e-8
#: "At DC" for that rule: a worst frequency below this fraction of the slowest pole's magnitude, where
#: ``T = jw G1 + O(w^2)`` to this order; the minimiser of a margin that is rounding there lands anywhere in it
#: (measured on a 7-joint cell: 3e-12 to 7e-8 rad/s against a slowest pole of 0.38 rad/s).
DC_REGIME_RTOL = 1e-4

#: Relative tolerance of the exact passivity verdict (:func:`admittance.analysis.passivity`'s default ``tol``):
#: the margin may be ``-PASSIVITY_RTOL * ||G||`` (rounding of a response evaluated as ``C (jwI - A)^-1 B``).
PASSIVITY_RTOL = 1e-9

#: A plant's admittance at DC that no feed-forward reaches (the loop's velocity vanishes at rest, so ``T(0)`` is
#: fixed by ``F, L, Q``) is proved not passive when its Hermitian part has an eigenvalue below ``-`` this fraction
#: of its norm: the DC values are solves of a Hurwitz loop, ~1e-12 relative (measured on the planar arm: the
#: feed-forward's own part at DC 1e-12, the fixed part's eigenvalues 6e-6 to 1.5e-4 below 0 against 0.13).
DC_FIXED_RTOL = 1e-7

__all__ += ["ENVELOPE_INDEX_RTOL", "ENVELOPE_LIMIT_BACKOFF", "ENVELOPE_INDEX_FLOOR", "DC_REGIME_RTOL", "PASSIVITY_RTOL",
            "DC_FIXED_RTOL"]

#: The loop built with an aligned ``Q`` (:func:`admittance.envelope.alignment.align_static_stiffness`) must have
#: the static stiffness ``c K_d`` to this relative error: the correction is computed by solves with the
#: controller's static map (condition ~1e8 on a 7-joint arm), the loop's stiffness by an independent solve.
ALIGNMENT_RTOL = 1e-6

__all__ += ["ALIGNMENT_RTOL"]
