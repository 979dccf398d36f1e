r"""Design to the envelope: (14) carrying the uncertainty set and the environment box (issue #23, item 3).

:func:`design_for_envelope` keeps the paper's method (nominal gains ``(F, L)`` (13), robustification
``Q`` (Theorem 1), both from :func:`admittance.synthesis.design`) and changes only the feed-forward
program (14), which stays convex (:mod:`admittance.feedforward.vertices` shows why ``T_z2w2`` of every
plant is affine in ``(F_d, F_w2)`` for fixed ``F, L, Q``):

* **uncertainty**: one dual positive-real KYP constraint per vertex plant (and the nominal one), with
  a declared output-strict passivity index ``index`` (for a one-port admittance: the least damping
  the port renders, ``min_omega Re Z``); afterwards every member (the vertices and a grid over the
  ranges, ``certify_points`` per parameter) is certified by the exact test on the closed loop built
  with :func:`~admittance.controller.assemble_controller` (:func:`~admittance.feedforward.vertices.closed_admittance`),
  three-way: ``"certified"``, ``"undecided"`` (within :data:`~admittance.tolerances.ENVELOPE_INDEX_RTOL`
  or passive only within the test's tolerance, unless the output index is positive beyond rounding,
  :data:`~admittance.tolerances.ENVELOPE_INDEX_FLOOR`), ``"fails"``. The optimum sits on the passivity boundary of
  some plant; when a member is not certified the gains are moved the smallest fraction
  (:data:`RESTORE_FRACTIONS`) towards ``theta = 0``, the robot under ``F`` alone, strictly passive for every
  plant of the paper's joint and inside any feed-through bound (the passive sets are convex). On a coupled
  robot ``theta = 0`` need not be passive on the other plants (the 7-joint arm's neighbours: it is not); when
  no fraction certifies them the program is solved again tightened to an output index
  (:data:`TIGHTEN_FRACTIONS` of the nominal design's own), whose optimum lies strictly inside every plant's
  passive set. Large models (more Lyapunov entries than
  :data:`~admittance.feedforward.vertices.KYP_MAX_ENTRIES`) pose the program by frequency cuts
  (:func:`~admittance.feedforward.vertices.sampled_vertex_program`), as does a KYP solve that fails without
  proving infeasibility, except when it carried a declared index (that one is retried as plain passivity in
  KYP, the index bought by the move, as below);
* **environment box at the rate**: the analysis of item 2 shows what works. A limb of inertia
  ``m_h`` on a port whose sampled force is fed forward by ``F_w2`` closes a sample-late loop of gain
  about ``F_w2 m_h / (m + m_h)``, unstable above ``m_h = m / (F_w2 - 1)`` at every rate (issue #23);
  so (14) gets the bound ``||F_w2||_2 <= c``. ``c`` is the largest value (bisection, ``bisection_steps``)
  for which the sampled coupled loop (:class:`~admittance.envelope.loop.SampledCoupledLoop`) of every
  program plant has spectral radius below 1 on a screening grid of the box (corners, edge midpoints,
  centre): a screen that only chooses ``c``. The result is then **verified** with
  :func:`~admittance.envelope.coverage.box_stability` (every environment of the box, three-way) on the
  nominal plant and, with ``box_members="all"``, on every vertex plant, and with
  :func:`~admittance.envelope.port.port_passivity` when the deployment has a force filter (without one
  the sampled force is point-sampled and any feed-forward of it makes the port non-passive: not
  evaluated, said so);
* **the price**: ``||T_z1w2||_inf`` of the nominal design against the envelope design, and the
  margins bought (the worst output index over the members, the worst screened spectral radius).

**The declared index.** The output-strict LMIs fail in Clarabel on the paper's vertex channels
(measured: index 0.01 and 0.05, ``solver_error`` on each of the four vertices; plain passivity gives
``optimal_inaccurate`` there), so when the program with the index fails (and does not prove
infeasibility) it carries plain passivity and the index is bought by the move towards ``theta = 0``:
the smallest fraction of :data:`RESTORE_FRACTIONS` at which every member's *exact* index reaches it.
The move is made before the screen judges a bound ``c`` too (on the program plants), so the bisection
chooses ``c`` for the gains that are deployed.

**Measured** (the paper joint at 1 kHz, no delay, payload +-2 kg at 0.3 m, friction x 0.5-1.5, four
vertex plants): a limb box ``[0, 0.6]`` kg m^2 is certified with ``||F_w2|| <= 2.64`` at a price of
``||T_z1w2||_inf`` 4.00 -> 140.2. The issue's full box (limb ``[0, 1]``, damping ``[0, 5]``, contact
``[0, 1e3]``) with plain passivity is refused: the vertex with payload +2 kg and friction x 0.5, whose
rendered damping the program drives to zero, keeps a coupled pole within 1e-4 of the unit circle with a
heavy, undamped limb (the screen 1.00002 at ``c = 1.5``; the box undecided after 20,000 cells). With a
declared index of 1 N m s/rad it is certified: the bisection ends at ``c = 3.78`` (the gains then moved
to every member's index >= 1, worst 1.77), ``||T_z1w2||_inf`` 4.00 -> 263.0, and every one of the five
program plants' boxes is certified stable (11,891 / 16,176 / 8,536 / 41,675 / 10,186 cells; 578 s of
the 582 s call, the design steps 4.4 s).

**A force-filter state** (:mod:`admittance.feedforward.force_filter`, ``[feedforward] force_filter``)
gives the gains a low-pass of the force to act on. Measured on the same program (20 Hz, first order): it
lowers the price by 1 % to 7 % at a given bound (``c = 0``: 401.0 -> 396.4; ``c = 1``: 302.0 -> 292.9;
``c = 2``: 203.0 -> 189.3) and no more, because a low-passed force feedback that lowers the inertia is
not passive: on a mass ``m``, ``u = K w_c / (s + w_c) f`` renders ``Re Z(j omega) = -m K w_c omega^2 /
(omega^2 + (1 + K)^2 w_c^2)``, down to ``-m K w_c`` (600 N m s/rad for ``K = 4`` at 20 Hz on the paper
joint), far beyond the plant's own damping. The direct feed-through stays the only passive way to render
less inertia, and the limb bound is on it.

If the verification does not certify the box (``"unstable"`` or ``"undecided"``) or a member fails,
:class:`~admittance.exceptions.EnvelopeError` names the largest limb mass and contact stiffness that
:func:`~admittance.envelope.coverage.box_stability` certifies (bisection on the screen, then shrinking
until the verified analysis certifies it) and what would buy the rest.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Literal, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from .._conic import INFEASIBLE
from .._lti import SS
from .._threads import problem_order, with_blas_policy
from ..controller import assemble_controller, sampled_controller
from ..exceptions import EnvelopeError, InfeasibleError, InvalidInputError, VerificationError
from ..freedrive import axis_modes, expand_gains, free_directions, reduced_problem, steady_state
from ..problem import AdmittanceProblem
from ..synthesis import Design, design
from ..tolerances import DC_FIXED_RTOL, DC_REGIME_RTOL, ENVELOPE_INDEX_FLOOR, ENVELOPE_INDEX_RTOL
from .alignment import StiffnessAlignment, align_static_stiffness, joint_port
from .box import Deployment, EnvironmentBox
from .coverage import DEFAULT_MAX_CELLS, BoxStability, box_stability, limit_cells
from .declared import Uncertainty
from .loop import SampledCoupledLoop
from .port import PortPassivity, port_passivity
from .uncertainty import ParameterBox

__all__ = ["MemberCertificate", "EnvelopeDesign", "design_for_envelope", "certify_member", "screen_radius"]

Matrix = NDArray[np.float64]

#: Fractions of the way from the program's gains towards ``theta = 0`` tried, in order, when a member's exact
#: verdict is not "certified" (the optimum on a passivity boundary).
RESTORE_FRACTIONS = (1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 0.03, 0.05, 0.1, 0.2, 0.3, 0.5)
#: Output indices the program is tightened to, as fractions of the nominal design's own output index, when no
#: move towards ``theta = 0`` certifies the members (the 7-joint arm: ``theta = 0`` is not passive on its
#: neighbours; the tightened optimum is, measured at 1 % of 0.8).
TIGHTEN_FRACTIONS = (1e-3, 1e-2, 1e-1)


@dataclass(frozen=True)
class MemberCertificate:
    """The exact passivity certificate of one plant of the uncertainty set under the envelope controller.

    Attributes
    ----------
    label
        ``"nominal"``, the parameters (``"payload=2, damping_scale=0.5"``) or ``"plant i"``.
    verdict
        ``"certified"`` (passive and output index at least the declared one), ``"undecided"``
        (within the rounding of either), ``"fails"``.
    passive
        The exact passivity verdict of ``T_z2w2`` (:func:`admittance.analysis.passivity`).
    output_index
        Its output-strict index (of the transposed map; the rendered damping for one port).
    in_program
        Whether this plant carried a KYP constraint of the program.
    """

    label: str
    verdict: str
    passive: bool
    output_index: float
    in_program: bool


@dataclass(frozen=True)
class EnvelopeDesign:
    """Result of :func:`design_for_envelope`.

    Attributes
    ----------
    design
        The envelope design, a :class:`~admittance.synthesis.Design` (``F, L, Q`` of the nominal design,
        the envelope's ``F_d, F_w2``): export and simulation take it as any design.
    nominal
        The nominal design (the price's reference).
    environment, deployment
        The declared box and how the controller runs.
    uncertainty
        The declared ranges (``None`` for a list of plants or none).
    index
        The declared output-strict passivity index.
    feedthrough
        The bound on ``||F_w2||_2`` used (``None``: none needed).
    members
        The exact certificate of every member.
    box
        :func:`~admittance.envelope.coverage.box_stability` per verified plant (label -> result).
    port
        :func:`~admittance.envelope.port.port_passivity` of the nominal plant, or ``None`` (no force filter).
    screen_radius
        Largest spectral radius on the screening grid over the program plants.
    nominal_screen_radius
        The same for the nominal design.
    timings
        Seconds per step.
    alignment
        With ``align_stiffness``: the aligned ``Q`` and the robustness it cost
        (:class:`~admittance.envelope.alignment.StiffnessAlignment`); ``nominal`` is then the design with that ``Q``.
    """

    design: Design
    nominal: Design
    environment: EnvironmentBox
    deployment: Deployment
    uncertainty: ParameterBox | None
    index: float
    feedthrough: float | None
    members: tuple[MemberCertificate, ...]
    box: dict[str, BoxStability]
    port: PortPassivity | None
    screen_radius: float
    nominal_screen_radius: float
    timings: dict[str, float] = field(default_factory=dict)
    alignment: StiffnessAlignment | None = None

    @property
    def hinf_nominal(self) -> float:
        """``||T_z1w2||_inf`` of the nominal design."""
        return float(self.nominal.feedforward.hinf_z1w2)

    @property
    def hinf_envelope(self) -> float:
        """``||T_z1w2||_inf`` of the envelope design."""
        return float(self.design.feedforward.hinf_z1w2)

    @property
    def price(self) -> float:
        """``hinf_envelope / hinf_nominal``."""
        return self.hinf_envelope / self.hinf_nominal

    @property
    def certified(self) -> bool:
        """Every member certified and every verified box stable."""
        return all(m.verdict == "certified" for m in self.members) and all(b.stable for b in self.box.values())

    def worst_index(self) -> float:
        """Smallest output index over the members."""
        return min(m.output_index for m in self.members)

    @property
    def force_filter(self) -> dict[str, Any] | None:
        """The controller's force-filter state the feed-forward acts on (:mod:`admittance.feedforward.force_filter`)."""
        from ..feedforward.force_filter import force_filter_of

        return force_filter_of(self.design.problem)

    def describe(self) -> str:
        """A few lines: the price, the margins and the verdicts."""
        boxes = "; ".join(f"{k}: {b.describe()}" for k, b in self.box.items())
        ok = sum(m.verdict == "certified" for m in self.members)
        ff = self.force_filter
        state = "" if ff is None else (f"; the feed-forward acts on a {ff['cutoff']:g} Hz low-pass of the force "
                                       f"(order {ff['order']}, a state of the controller)")
        return (f"envelope design at {self.deployment.describe()}{state}: ||T_z1w2||_inf {self.hinf_nominal:.6g} (nominal) -> "
                f"{self.hinf_envelope:.6g} (x{self.price:.3g}); ||F_w2|| = "
                f"{float(np.linalg.norm(self.design.feedforward.Fw2, 2)):.6g} (bound "
                f"{'none' if self.feedthrough is None else f'{self.feedthrough:.6g}'}); {ok}/{len(self.members)} "
                f"plants certified passive with output index >= {self.index:g} (worst {self.worst_index():.4g}); "
                f"screened spectral radius {self.nominal_screen_radius:.6g} (nominal design) -> {self.screen_radius:.6g}; "
                f"box {boxes}" + ("" if self.port is None else f"; {self.port.describe()}")
                + f"; environment box {self.environment.describe()}; the loop linear, exactly as modelled"
                + ("" if self.alignment is None else
                   f"; Q aligned so that the loop's static stiffness is {self.alignment.scale:.4g} K_d: "
                   f"||T_z1w1||_inf {self.alignment.hinf_z1w1_theorem1:.6g} (Theorem 1's Q) -> "
                   f"{self.alignment.hinf_z1w1:.6g}, gamma {self.alignment.gamma:.6g} "
                   f"({'met' if self.alignment.robust else 'not met'})"))

    def to_dict(self) -> dict[str, Any]:
        """The JSON ``envelope`` object: rate, delay, filter, environment, uncertainty, verdicts, price."""
        d = self.deployment
        env = self.environment

        def box_dict(b: BoxStability) -> dict[str, Any]:
            return {"verdict": b.verdict, "certified_cells": b.certified, "evaluated_cells": b.evaluated,
                    "worst_radius": b.worst_radius, "unstable_point": None if b.unstable_point is None else
                    [list(x) for x in b.unstable_point], "unstable_radius": b.unstable_radius,
                    "drift_modes": b.drift_modes,
                    "describe": b.describe()}

        return {
            "rate": d.rate, "delay_samples": d.delay_samples, "hold": d.hold,
            "filter": None if d.filter_cutoff is None else {"cutoff": d.filter_cutoff, "order": d.filter_order},
            "feedforward_filter": None if self.force_filter is None else {
                "cutoff": self.force_filter["cutoff"], "order": self.force_filter["order"]},
            "environment": [{"mass": list(env.mass[i]), "damping": list(env.damping[i]),
                             "stiffness": list(env.stiffness[i])} for i in range(env.ports)],
            "uncertainty": None if self.uncertainty is None else self.uncertainty.to_dict(),
            "index": self.index,
            "feedthrough_bound": self.feedthrough,
            "Fd": self.design.feedforward.Fd.tolist(), "Fw2": self.design.feedforward.Fw2.tolist(),
            "members": [{"label": m.label, "verdict": m.verdict, "passive": m.passive, "output_index": m.output_index,
                         "in_program": m.in_program} for m in self.members],
            "box_stability": {k: box_dict(b) for k, b in self.box.items()},
            "port_passivity": None if self.port is None else {"verdict": self.port.verdict, "margin": self.port.margin,
                                                              "describe": self.port.describe()},
            "price": {"hinf_z1w2_nominal": self.hinf_nominal, "hinf_z1w2_envelope": self.hinf_envelope,
                      "ratio": self.price},
            "stiffness_alignment": None if self.alignment is None else self.alignment.as_dict(),
            "margins": {"worst_output_index": self.worst_index(),
                        "screen_radius_nominal_design": self.nominal_screen_radius,
                        "screen_radius_envelope_design": self.screen_radius},
            "certified": self.certified,
            "timings": dict(self.timings),
        }


def _screen_points(box: EnvironmentBox) -> list[tuple[Matrix, Matrix, Matrix]]:
    """Corners, edge midpoints and centre of the box in mass and stiffness, both damping ends (every port alike).

    A parameter whose range is a point contributes one value.
    """
    lo, hi = (np.array(b) for b in box.bounds())
    q = box.ports

    def values(j: int, fractions: tuple[float, ...]) -> tuple[float, ...]:
        return fractions if np.any(hi[j * q:(j + 1) * q] > lo[j * q:(j + 1) * q]) else (0.0,)

    pts = []
    for a in values(0, (0.0, 0.5, 1.0)):
        for b in values(1, (0.0, 1.0)):
            for c in values(2, (0.0, 0.5, 1.0)):
                v = lo + np.r_[np.full(q, a), np.full(q, b), np.full(q, c)] * (hi - lo)
                pts.append((v[:q], v[q:2 * q], v[2 * q:]))
    return pts


def screen_radius(problem: AdmittanceProblem, controller: SS, deployment: Deployment, box: EnvironmentBox) -> float:
    """Largest spectral radius of the sampled coupled loop on the screening grid of ``box`` (a screen, not a proof).

    Parameters
    ----------
    problem
        The plant.
    controller
        The deployed discrete controller.
    deployment
        Rate, delay, filter, hold.
    box
        The environment box.
    """
    spring = any(hi > 0 for _, hi in box.stiffness)
    heavy = any(hi > 0 for _, hi in box.mass)
    loop = SampledCoupledLoop(problem, controller, deployment, stiffness=spring, mass=heavy)
    worst = 0.0
    for m, d, k in _screen_points(box):
        worst = max(worst, loop.radius(loop.transition(m, d, k), k))  # without a free-drive design's exact drift
    return worst


def _members(problem: AdmittanceProblem,
             uncertainty: ParameterBox | Sequence[AdmittanceProblem] | Mapping[str, AdmittanceProblem] | None,
             certify_points: int) -> tuple[list[tuple[str, AdmittanceProblem]], list[tuple[str, AdmittanceProblem]]]:
    """``(program plants, certified plants)``: the nominal and the vertices; those and the grid."""
    if uncertainty is None:
        return [("nominal", problem)], [("nominal", problem)]
    if isinstance(uncertainty, ParameterBox):
        def label(c: dict[str, float]) -> str:
            return ", ".join(f"{k}={v:g}" for k, v in c.items())
        verts = [(label(c), p) for c, p in uncertainty.plants(problem, 2)]
        grid = [(label(c), p) for c, p in uncertainty.plants(problem, max(certify_points, 2))]
        prog = [("nominal", problem), *verts]
        seen = {lb for lb, _ in prog}
        return prog, prog + [(lb, p) for lb, p in grid if lb not in seen]
    named = (list(uncertainty.items()) if isinstance(uncertainty, Mapping) else
             [(f"plant {i + 1}", p) for i, p in enumerate(uncertainty)])
    labels = [str(lb) for lb, _ in named]
    if "nominal" in labels or len(set(labels)) != len(labels):
        raise InvalidInputError("the labels of the uncertainty's plants must be distinct and not 'nominal' (the "
                                f"nominal problem's); found {labels!r}")
    if not all(isinstance(p, AdmittanceProblem) for _, p in named):
        raise InvalidInputError("uncertainty must be an Uncertainty or a ParameterBox (parameter ranges), a list of "
                                "AdmittanceProblem or a mapping label -> AdmittanceProblem")
    prog = [("nominal", problem), *((str(lb), p) for lb, p in named)]
    return prog, prog


def certify_member(problem: AdmittanceProblem, plant: AdmittanceProblem, K: SS, index: float, label: str,
                   in_program: bool = False) -> MemberCertificate:
    """The exact three-way certificate of one plant under the continuous controller ``K`` (:class:`MemberCertificate`).

    Parameters
    ----------
    problem
        The nominal problem (dimensions).
    plant
        The plant of the uncertainty set.
    K
        The controller (11), ``[y; w2] -> u``.
    index
        The declared output-strict index.
    label
        The member's name.
    in_program
        Whether it carried a constraint of the program.
    """
    from ..feedforward.vertices import closed_admittance, transposed_passivity

    try:
        T = closed_admittance(problem, plant, K)
    except VerificationError:  # free drive: this plant's loop is not at rest in the drifted posture (unstable there)
        return MemberCertificate(label, "fails", False, -math.inf, in_program)
    if np.abs(np.linalg.eigvals(T.A)).size and np.linalg.eigvals(T.A).real.max() >= 0:
        return MemberCertificate(label, "fails", False, -math.inf, in_program)
    res = transposed_passivity(T)
    passive, rho, verdict = bool(res.passive), float(res.output_index), res.verdict
    # Passive within the test's tolerance only at DC, where T_z2w2 vanishes for every gain on a model with
    # stiffness (the margin there is the rounding of a vanishing response; its minimiser lands anywhere below
    # DC_REGIME_RTOL of the slowest pole), but with an output index clearly positive against the size of T:
    # T + T^H >= 2 rho T T^H >= 0 decides it.
    strict = verdict == "passive"
    at_dc = res.frequency <= DC_REGIME_RTOL * float(np.abs(np.linalg.eigvals(T.A)).min(initial=np.inf))
    if not strict and passive and at_dc and math.isfinite(rho) and rho > 0:
        strict = rho * _size(T) >= ENVELOPE_INDEX_FLOOR
    if not passive:
        v = "fails"
    elif not strict or rho < index:
        v = "undecided" if (not strict or rho >= index * (1 - ENVELOPE_INDEX_RTOL)) else "fails"
    else:
        v = "certified"
    return MemberCertificate(label, v, passive, rho, in_program)


def _size(T: SS) -> float:
    """``max sigma(T(j w))`` on a log grid over the poles' range (an estimate of ``||T||_inf``, for a relative floor)."""
    from .._lti import frequency_response

    mag = np.abs(np.linalg.eigvals(T.A))
    mag = mag[mag > 0]
    lo, hi = (float(mag.min()), float(mag.max())) if mag.size else (1.0, 1.0)
    ws = np.logspace(np.log10(lo) - 2, np.log10(hi) + 2, 120)
    return float(max(np.linalg.svd(G, compute_uv=False)[0] for G in frequency_response(T, ws)))


@with_blas_policy(problem_order)
def design_for_envelope(
    problem: AdmittanceProblem,
    environment: EnvironmentBox,
    deployment: Deployment,
    uncertainty: Uncertainty | ParameterBox | Sequence[AdmittanceProblem] | Mapping[str, AdmittanceProblem] | None = None,
    *,
    gamma: float | str | None = None,
    index: float = 0.0,
    feedthrough: float | None = None,
    certify_points: int = 3,
    box_members: Literal["all", "nominal"] = "all",
    max_cells: int = DEFAULT_MAX_CELLS,
    bisection_steps: int = 7,
    nominal: Design | None = None,
    align_stiffness: bool = False,
    members: Mapping[str, AdmittanceProblem] | None = None,
    progress: Callable[[str], None] | None = None,
) -> EnvelopeDesign:
    """Design the controller (11) for the declared envelope and certify it (module docstring).

    Parameters
    ----------
    problem
        The nominal problem.
    environment
        The environment box on the ports.
    deployment
        Rate, delay, force filter and hold.
    uncertainty
        Parameter ranges (the declared :class:`~admittance.envelope.declared.Uncertainty` or a
        :class:`~admittance.envelope.uncertainty.ParameterBox`, turned into vertex plants), a list of
        plants, a mapping label -> plant (the labels name them in the verdicts), or ``None``.
    gamma
        As :func:`admittance.synthesis.design` (the robustification ``Q``).
    index
        Declared output-strict passivity index of every member, ``>= 0`` (rendered damping).
    feedthrough
        Bound on ``||F_w2||_2``; ``None`` to find the largest that passes the screen.
    certify_points
        Grid points per uncertain parameter for the members' exact certificates (vertices included).
    box_members
        ``"all"``: verify the box on the nominal and every vertex plant; ``"nominal"``: on the nominal one.
    max_cells
        Cell budget of each :func:`~admittance.envelope.coverage.box_stability` (the refusal's largest
        certified envelope uses :func:`~admittance.envelope.coverage.limit_cells` of it per bisection step).
    bisection_steps
        Steps of the bisection on the feed-through bound.
    nominal
        The nominal design, if already computed (``design(problem, gamma=gamma)``).
    align_stiffness
        Replace Theorem 1's ``Q`` by one whose static gain makes the nominal loop's static stiffness a multiple
        of the desired one (:func:`~admittance.envelope.alignment.align_static_stiffness`): a cell of plants of a
        coupled robot then shares the feedback at little price in ``||T_z1w2||``, and ``||T_z1w1||`` pays
        (measured, reported; a joint-space port only; not done when the uncertainty has no plant but the nominal).
    members
        Further plants certified exactly but not carried by the program (label -> plant), e.g. the corners of a
        pose box (:func:`admittance.sweep.schedule.declared_plants`).
    progress
        Called with one line as each plant's box is verified (the verification is the long part).

    Returns
    -------
    EnvelopeDesign

    Raises
    ------
    EnvelopeError
        If the box or a member is not certified; names the largest certified limb mass and stiffness.
    InfeasibleError
        If no feed-forward gains make every program plant passive with the declared index.
    InvalidInputError
        If the box's ports are not the problem's, or ``index`` is negative.
    """
    from ..feedforward.channels import lift, theta_to_gains, whitening
    from ..feedforward.vertices import (
        KYP_MAX_ENTRIES,
        kyp_entries,
        loop_channel,
        sampled_vertex_program,
        vertex_program,
    )

    if environment.ports != problem.plant.q2:
        raise InvalidInputError(f"the environment box has {environment.ports} ports; the problem has {problem.plant.q2}")
    if not (isinstance(index, (int, float)) and math.isfinite(index) and index >= 0):
        raise InvalidInputError(f"index must be a finite number >= 0; found {index!r}")
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    nom = nominal if nominal is not None else design(problem, gamma=gamma)
    if isinstance(uncertainty, Uncertainty):  # the declared [uncertainty] table
        uncertainty = ParameterBox.from_declared(uncertainty)
    prog, certs = _members(problem, uncertainty, certify_points)
    if members:
        taken = {lb for lb, _ in certs}
        clash = sorted(str(lb) for lb in members if lb in taken)
        if clash or not all(isinstance(p, AdmittanceProblem) for p in members.values()):
            raise InvalidInputError("members must map new labels to AdmittanceProblem"
                                    + (f"; already used: {clash}" if clash else ""))
        certs = certs + [(str(lb), p) for lb, p in members.items()]
    alignment = None
    if align_stiffness and len(prog) > 1:  # Q aligns the loop's static stiffness with the desired one (alignment.py)
        alignment = align_static_stiffness(problem, nom)  # (one plant alone: nothing to share, nothing to pay)
        nom = alignment.design
    t1 = time.perf_counter()
    timings["nominal_design"] = t1 - t0
    P = problem.plant
    F, L, Q = nom.nominal.F, nom.nominal.L, nom.robust.Q
    # Remark 1 (free drive): (14) on the problem with the desired model's drift removed, as the nominal design does
    # (admittance.feedforward.free_drive); the program's variables are then (F_ds, Fw2), the drift's gain forced.
    drift = None
    if free_directions(problem.desired.Ad):
        modes = axis_modes(problem.desired)
        steady = steady_state(problem, modes)
        drift = (modes, steady)
    red = problem if drift is None else reduced_problem(problem, *drift)

    def full(fd_s: Matrix) -> Matrix:  # F_d on the whole x_d from the program's gain on its (stable) part
        return fd_s if drift is None else expand_gains(drift[0], drift[1], F, fd_s)

    def shrink(fd: Matrix, fw2: Matrix, lam: float) -> tuple[Matrix, Matrix]:  # theta -> (1 - lam) theta
        if drift is None:
            return (1 - lam) * fd, (1 - lam) * fw2
        return full((1 - lam) * (fd @ drift[0].Ws)), (1 - lam) * fw2

    ch1, ch2 = lift(red, F)
    M = whitening(ch1, ch2)
    ch1w = ch1.reparametrize(M)
    vch = [loop_channel(problem, pl, F, L, Q).reparametrize(M) for _, pl in prog]
    if drift is not None:  # with springs on every axis T_i(0) = 0: nothing fixed to check
        _fixed_dc_check(prog, vch, P.B2.shape == P.B3.shape and bool(np.array_equal(P.B2, P.B3)))
    T = deployment.period

    status: list[str] = []
    program_index = [float(index)]  # the index the program carried (0 when the output-strict LMIs fail)

    # The KYP program while its Lyapunov variables are few; frequency cuts for large coupled models.
    program = vertex_program if kyp_entries(ch1w, vch) <= KYP_MAX_ENTRIES else sampled_vertex_program
    kyp_name = "clarabel (KYP LMI, one positive-real constraint per plant)"
    cuts_name = "frequency cuts (every plant's passivity sampled, the cuts from a fine grid; exact tests after)"
    # Per candidate (keyed by its F_d, kept alive here so that an id is never reused): whether frequency cuts
    # produced it and the index its program was tightened to.
    made: dict[int, tuple[Matrix, bool, float]] = {}

    def note(fd: Matrix, cuts: bool, tight: float) -> None:
        made[id(fd)] = (fd, cuts, tight)

    def how(fd: Matrix) -> tuple[bool, float]:
        rec = made.get(id(fd))
        return (rec[1], rec[2]) if rec is not None and rec[0] is fd else (program is not vertex_program, 0.0)

    def solve(c: float | None, tighten: float = 0.0) -> tuple[Matrix, Matrix] | None:
        carried = max(program_index[0], tighten)
        sol = program(ch1w, vch, M, index=carried, feedthrough=c, m=P.m, q2=P.q2)
        status.append(sol.status)
        if sol.phi is None and program is vertex_program and sol.status not in INFEASIBLE and (
                carried == 0 or tighten > 0):
            # The KYP solve failed without proving infeasibility (Clarabel's solver_error on ill-conditioned
            # channels): the same program by frequency cuts (a declared index keeps the path below: plain
            # passivity, the index bought by the move).
            sol = sampled_vertex_program(ch1w, vch, M, index=carried, feedthrough=c, m=P.m, q2=P.q2)
            status.append(sol.status)
            cuts = True
        else:
            cuts = program is not vertex_program
        if tighten > 0:
            return None if sol.phi is None else _gains(sol.phi, cuts)
        if sol.phi is None and program_index[0] > 0 and sol.status not in INFEASIBLE:
            # The output-strict LMIs are ill-conditioned on some vertex channels (the solver fails, it does not
            # prove infeasibility): carry plain passivity and buy the index by moving towards theta = 0 below.
            program_index[0] = 0.0
            sol = program(ch1w, vch, M, index=0.0, feedthrough=c, m=P.m, q2=P.q2)
            status.append(sol.status)
            cuts = program is not vertex_program
        return None if sol.phi is None else _gains(sol.phi, cuts)

    def _gains(phi: Matrix, cuts: bool) -> tuple[Matrix, Matrix]:
        fd_s, fw2 = theta_to_gains(M @ phi, red.nd, P.m, P.q2)
        g = (full(fd_s), fw2)
        note(g[0], cuts, 0.0)
        return g

    def judged(fd: Matrix, fw2: Matrix, plants: Sequence[tuple[str, AdmittanceProblem]]
               ) -> tuple[MemberCertificate, ...]:
        K = assemble_controller(problem, F, L, fd, fw2, Q)
        return tuple(certify_member(problem, pl, K, float(index), lb, any(lb == q for q, _ in prog))
                     for lb, pl in plants)

    def restored(gains: tuple[Matrix, Matrix], plants: Sequence[tuple[str, AdmittanceProblem]]
                 ) -> tuple[tuple[Matrix, Matrix], tuple[MemberCertificate, ...], float] | None:
        # The optimum sits on the passivity boundary of some plant (the exact verdict there is decided by
        # rounding) or below a declared index the program could not carry. theta = 0 (no feed-forward: the robot
        # under the stabilizing feedback F alone) is strictly passive for every plant here and inside any
        # feed-through bound; the passive sets are convex, so a small step towards it is certified at a price of
        # at most that fraction of the gains. The smallest fraction every exact test certifies is taken.
        fd, fw2 = gains
        for lam in (0.0, *RESTORE_FRACTIONS):
            trial = judged(*shrink(fd, fw2, lam), plants)
            if all(m.verdict == "certified" for m in trial):
                if lam == 0.0:
                    return (fd, fw2), trial, lam
                moved = shrink(fd, fw2, lam)
                note(moved[0], *how(fd))
                return moved, trial, lam
        return None

    own_index = certify_member(problem, problem, nom.controller, 0.0, "nominal").output_index

    def candidate(c: float | None) -> tuple[Matrix, Matrix] | None:
        g = solve(c)
        if g is None:
            return None
        r = restored(g, prog)  # the program plants certified (with the index) before the screen judges the gains
        if r is None and math.isfinite(own_index) and own_index > 0 and status[-1] != "max_iter":
            # No step towards theta = 0 certifies them (on a coupled robot theta = 0 need not be passive on the other
            # plants): tighten the program to an output index, a fraction of the nominal design's own, so that its
            # optimum lies inside every plant's passive set rather than on a boundary the cuts only approach.
            for frac in TIGHTEN_FRACTIONS:
                if frac * own_index <= program_index[0]:
                    continue  # the program carries that index already
                gt = solve(c, frac * own_index)
                if gt is not None:
                    note(gt[0], how(gt[0])[0], frac * own_index)
                rt = None if gt is None else restored(gt, prog)
                if rt is not None:
                    return rt[0]
        return g if r is None else r[0]

    def screen(gains: tuple[Matrix, Matrix]) -> float:
        Kd = sampled_controller(problem, F, L, gains[0], gains[1], Q, T)
        return max(screen_radius(pl, Kd, deployment, environment) for _, pl in prog)

    nominal_screen = screen((nom.feedforward.Fd, nom.feedforward.Fw2))
    gains = candidate(feedthrough)
    if gains is None:
        raise InfeasibleError(f"the program found no feed-forward gains that make every one of the {len(prog)} program "
                              f"plants passive with output index {index:g}" + ("" if feedthrough is None else
                                                                              f" and ||F_w2|| <= {feedthrough:g}")
                              + f" (solver status {status[-1]!r}; a failed solve is not a proof of infeasibility); "
                              "lower the index, narrow the uncertainty or raise the feed-through bound")
    bound = feedthrough
    radius = screen(gains)
    if feedthrough is None and radius >= 1.0:
        lo, hi = 0.0, float(np.linalg.norm(gains[1], 2))
        best: tuple[tuple[Matrix, Matrix], float] | None = None
        for _ in range(bisection_steps):
            c = 0.5 * (lo + hi)
            g = candidate(c)
            r = screen(g) if g is not None else math.inf
            if g is not None and r < 1.0:
                lo, best = c, (g, r)
            else:
                hi = c
        if best is None:
            g = candidate(0.0)
            if g is not None:
                best, lo = (g, screen(g)), 0.0
        if best is not None:
            gains, radius = best
            bound = lo
    t2 = time.perf_counter()
    timings["program_and_screen"] = t2 - t1
    Fd, Fw2 = gains
    cuts_made, tightened = how(Fd)
    solver = cuts_name if cuts_made else kyp_name
    moved = restored((Fd, Fw2), certs)  # every member certified as they are (fraction 0) or after the move
    if moved is not None:
        (Fd, Fw2), members, fraction = moved
    else:  # no fraction certifies them all: the verdicts of the gains as they are, for the refusal
        members, fraction = judged(Fd, Fw2, certs), 0.0
    env_design = _design_with(nom, problem, Fd, Fw2, feedthrough=bound, index=index, programs=len(prog),
                              fraction=fraction, program_index=max(program_index[0], tightened), solver=solver)
    t3 = time.perf_counter()
    timings["members_exact"] = t3 - t2
    Kd = sampled_controller(problem, F, L, Fd, Fw2, Q, T)
    verified = prog if box_members == "all" else prog[:1]
    boxes = {}
    for i, (lb, pl) in enumerate(verified):
        if progress is not None:
            progress(f"box {i + 1}/{len(verified)} ({lb}): certifying every environment of the box")
        tb = time.perf_counter()
        boxes[lb] = box_stability(pl, Kd, deployment, environment, max_cells=max_cells)
        if progress is not None:
            progress(f"box {i + 1}/{len(verified)} ({lb}): {boxes[lb].verdict}, {boxes[lb].evaluated} cells, "
                     f"{time.perf_counter() - tb:.1f} s")
    t4 = time.perf_counter()
    timings["box_stability"] = t4 - t3
    port = port_passivity(problem, Kd, deployment) if deployment.filter_cutoff is not None else None
    timings["port_passivity"] = time.perf_counter() - t4
    timings["total"] = time.perf_counter() - t0
    result = EnvelopeDesign(env_design, nom, environment, deployment,
                            uncertainty if isinstance(uncertainty, ParameterBox) else None, float(index), bound,
                            members, boxes, port, radius, nominal_screen, timings, alignment)
    if not result.certified:
        raise _refusal(result, problem, Kd, limit_cells(max_cells))
    return result


def _fixed_dc_check(prog: Sequence[tuple[str, AdmittanceProblem]], channels: Sequence[Any], joint: bool) -> None:
    """Refuse, with the proof, a plant whose admittance at DC is not passive whatever the feed-forward.

    For a free-drive design: ``T_i(0) = G_i(0) + H_i(0) V(0)`` and ``H_i(0)``, the loop's velocity at rest under a
    constant ``r``, vanishes: the DC value is fixed by ``F, L, Q``. A free axis makes it nonzero (the drift's
    velocity, ``1 / b_d`` nominally); on another plant the drifted posture the feedback holds can move the port
    along another axis too, and ``T_i(0) + T_i(0)^T`` is then indefinite (measured on the planar arm's pose box).
    The check runs where the feed-forward's part at DC is rounding only (else the program decides).
    """
    for (label, _), ch in zip(prog, channels):
        M0, Mt = ch.response(0.0)
        size = max(float(np.abs(M0).max(initial=0.0)), np.finfo(float).tiny)
        if np.abs(Mt).max(initial=0.0) > DC_FIXED_RTOL * size:
            continue  # the feed-forward reaches DC here: the program decides
        lam = float(np.linalg.eigvalsh(M0 + M0.conj().T).min())
        scale = float(np.linalg.norm(M0 + M0.conj().T, 2))
        if lam < -DC_FIXED_RTOL * scale:
            hint = ("; the drift the free axes integrate moves this plant's port along another axis too (the "
                    "feedback holds a different posture): narrow the uncertainty, or give the free axes a small "
                    "desired stiffness" + (" and set [uncertainty] align_stiffness = true (the loop's static "
                                           "stiffness aligned with the desired one)" if joint else
                                           " (then the program must make the plants' static compliance symmetric: "
                                           "the stiffness alignment that helps there is for joint-space ports only)"))
            raise InfeasibleError(
                f"no feed-forward makes the plant {label!r} passive: its admittance at DC is fixed by the feedback "
                f"(F, L, Q; the feed-forward acts through the loop's velocity, which vanishes at rest) and "
                f"T(0) + T(0)^T has the eigenvalue {lam:.3g} against {scale:.3g}" + hint)


def _design_with(nom: Design, problem: AdmittanceProblem, Fd: Matrix, Fw2: Matrix, *, feedthrough: float | None,
                 index: float, programs: int, fraction: float = 0.0, program_index: float | None = None,
                 solver: str = "clarabel (KYP LMI, one positive-real constraint per plant)") -> Design:
    """The nominal :class:`~admittance.synthesis.Design` with the envelope's ``(F_d, F_w2)``, re-verified."""
    from ..analysis import hinf_norm, passivity
    from ..closedloop import nominal_maps
    from ..controller import Gains
    from ..feedforward.design import FeedforwardDesign
    from ..verification import check_theorem2

    F, L, rob = nom.nominal.F, nom.nominal.L, nom.robust
    T1, T2 = nominal_maps(problem, F, Fd, Fw2)
    h, wpk = hinf_norm(T1)
    pas = passivity(T2)
    lb = nom.feedforward.lower_bound
    ff = FeedforwardDesign(
        Fd=Fd, Fw2=Fw2, hinf_z1w2=float(h), peak_frequency=float(wpk), lower_bound=float(lb),
        lower_bound_source=f"{nom.feedforward.lower_bound_source} (of the unconstrained (14): a valid lower bound)",
        passive=bool(pas.passive), passivity_margin=float(pas.margin), passivity_frequency=float(pas.frequency),
        solver=solver, method="envelope", solver_objective=float(h),
        tightened=False, note=(f"envelope design: {programs} plants, output index >= {index:g}"
                               + ("" if program_index is None or program_index == index else
                                  f" (the program carried {program_index:g}" + ("; the index bought by the move below)"
                                                                                if program_index < index else
                                                                                ", tightened so that every member "
                                                                                "is certified)"))
                               + ("" if feedthrough is None else f", ||F_w2|| <= {feedthrough:.6g}")
                               + ("" if not fraction else f"; moved a fraction {fraction:g} towards theta = 0 so that "
                                  "every member's exact test certifies it")),
        iterations=1, passivity_tolerance=float(pas.tolerance), admittance_passivity=pas)
    gains = Gains(F, L, Fd, Fw2, rob.Q)
    K, K0 = gains.controller(problem), gains.without_q().controller(problem)
    report = check_theorem2(problem, nom.nominal, Fd, Fw2, rob, controllers=(K, K0), hinf_z1w2=float(h))
    return replace(nom, feedforward=ff, controller=K, nominal_controller=K0, theorem2=report, admittance=T2,
                   admittance_passivity=pas)


def _largest(problem: AdmittanceProblem, K: SS, dep: Deployment, box: EnvironmentBox, which: str,
             max_cells: int, steps: int = 4) -> float:
    """Largest upper end of the mass (``which="mass"``) or stiffness range certified by :func:`box_stability`.

    The other of the two at its lower end, the damping range as declared; bisection on the screen
    (:func:`screen_radius`), then, if the verified analysis does not certify the screened value, ``steps``
    bisection steps between 0 and it with :func:`box_stability` itself (what is returned is certified).
    """
    top = max(hi for _, hi in getattr(box, which))

    def sub(v: float) -> EnvironmentBox:
        lo_m = tuple((lo, lo) for lo, _ in box.mass)
        lo_k = tuple((lo, lo) for lo, _ in box.stiffness)
        rng = tuple((min(lo, v), v) for lo, _ in getattr(box, which))
        return EnvironmentBox(rng if which == "mass" else lo_m, box.damping, lo_k if which == "mass" else rng)

    lo, hi = 0.0, top
    if screen_radius(problem, K, dep, sub(top)) < 1.0:
        lo = top
    else:
        for _ in range(12):
            mid = 0.5 * (lo + hi)
            if screen_radius(problem, K, dep, sub(mid)) < 1.0:
                lo = mid
            else:
                hi = mid
    # Then bisection with the verified analysis between 0 and the screened value.
    if lo > 0 and box_stability(problem, K, dep, sub(lo), max_cells=max_cells).stable:
        return lo
    good, bad = 0.0, lo
    for _ in range(steps):
        if bad <= 0:
            break
        mid = 0.5 * (good + bad)
        if box_stability(problem, K, dep, sub(mid), max_cells=max_cells).stable:
            good = mid
        else:
            bad = mid
    return good


def _refusal(result: EnvelopeDesign, problem: AdmittanceProblem, Kd: SS, max_cells: int) -> EnvelopeError:
    """The error naming the largest certified envelope and what would buy the rest."""
    env, dep = result.environment, result.deployment
    failed = [m for m in result.members if m.verdict != "certified"]
    bad = {k: b for k, b in result.box.items() if not b.stable}
    mass = _largest(problem, Kd, dep, env, "mass", max_cells)
    stiff = _largest(problem, Kd, dep, env, "stiffness", max_cells)
    m_hi = max(hi for _, hi in env.mass)
    k_hi = max(hi for _, hi in env.stiffness)
    what = []
    if failed:
        what.append(f"{len(failed)} plant(s) of the uncertainty set not certified passive with output index "
                    f">= {result.index:g} (first: {failed[0].label}, {failed[0].verdict}, index {failed[0].output_index:.4g})")
    for k, b in bad.items():
        what.append(f"box on {k}: {b.describe()}")
    hints = []
    mech = problem.metadata.get("mechanics")
    fw2 = float(np.linalg.norm(result.design.feedforward.Fw2, 2))
    if mass < m_hi and mech is not None:
        m = float(np.linalg.eigvalsh(mech["inertia"]).min())
        md = m / (2.0 + m / m_hi)
        hints.append(f"the limb threshold m/(F_w2 - 1) does not change with the rate; a desired inertia of at least "
                     f"{md:.3g} (the DC force gain m/m_d - 1 then stays below 1 + m/m_h = {1 + m / max(m_hi, 1e-300):.3g}; "
                     f"now ||F_w2|| = {fw2:.3g})")
    if stiff < k_hi:
        if stiff > 0:
            hints.append(f"a contact of {k_hi:g}: about {dep.rate * k_hi / stiff:.3g} Hz (the certified stiffness of a "
                         "sampled contact grows about linearly with the rate) or more desired damping")
        else:
            hints.append("a stiffer contact: more desired damping, or a higher rate (no contact stiffness is certified "
                         "at this rate with this design)")
    if any(b.verdict == "undecided" for b in bad.values()):
        hints.append(("a passivity index ([uncertainty] passivity_index, e.g. 1: the rendered damping that moves the "
                      "slow coupled poles off the unit circle)" if result.index == 0 else
                      f"a larger passivity index than {result.index:g}")
                     + f" or a larger cell budget (max_cells; {max_cells} per bisection step here)")
    if failed and result.alignment is None and len(result.members) > 1 and problem.plant.m > 1 and joint_port(problem):
        hints.append("a Q that aligns the loop's static stiffness with the desired one, so that the plants share the "
                     "feedback ([uncertainty] align_stiffness = true, joint-space ports; ||T_z1w1|| pays)")
    if dep.delay_samples:
        hints.append("no computational delay (delay_samples = 0)")
    msg = (f"the envelope cannot be certified at {dep.describe()}: " + "; ".join(what)
           + f". Largest certified: limb mass {mass:.4g} (declared {m_hi:g}) with the declared damping and the lowest "
           f"stiffness; contact stiffness {stiff:.4g} (declared {k_hi:g}) with the lowest mass"
           + (". What would buy the rest: " + "; ".join(hints) if hints else "")
           + f". Price so far: ||T_z1w2||_inf {result.hinf_nominal:.6g} -> {result.hinf_envelope:.6g}")
    return EnvelopeError(msg, largest_mass=mass, largest_stiffness=stiff, design=result)

