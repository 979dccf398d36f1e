"""Design mode: one design per case (a gain schedule), and each design checked at its grid neighbours.

:func:`design_case` runs the whole design (:func:`admittance.synthesis.design`) on the case's
plant and returns its certificate (feed-forward optimality gap, ``gamma_opt``, Theorem 2
residuals, Riccati residuals) with the figures of
:func:`~admittance.sweep.evaluate.evaluate_case` measured on that same plant and the gains, so
that the schedule can be stored and cross-checked.

:func:`cross_check` evaluates one case's design on another case's plant (a grid neighbour):
whether that loop is stable and passive, continuous and sampled at the neighbour's rate.
:func:`regions` turns the cross-checks into the region around each case where its design stays
passive: per grid axis, the range of neighbouring values (and its own) where it does.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from .._lti import SS
from .evaluate import FixedDesign, _drop_desired, evaluate_case, hurwitz
from .plant import PlantFamily

if TYPE_CHECKING:  # pragma: no cover
    from ..envelope import Deployment, EnvironmentBox
    from ..problem import AdmittanceProblem

__all__ = ["design_case", "cross_check", "regions", "cell_ranges", "cell_plants", "declared_plants", "CellEnvelope",
           "MAX_POSE_CORNERS", "DESIGN_COLUMNS",
           "ENVELOPE_COLUMNS", "CROSS_COLUMNS"]

#: Certificate columns of :func:`design_case` (followed by the evaluate figures and ``gains``).
DESIGN_COLUMNS = ("gamma", "gamma_opt", "ff_lower_bound", "ff_gap", "theorem2_i", "theorem2_ii", "theorem2_rtol",
                  "riccati_residual", "design_time")
#: Columns a design sweep with ``envelope`` adds (:func:`design_case` with a cell): the envelope design's
#: ``||T_z1w2||_inf``, its ratio to the nominal design's, the members certified (``"14/14"``), the worst output
#: index and the feed-through bound.
ENVELOPE_COLUMNS = ("envelope_hinf", "envelope_price", "envelope_members", "envelope_worst_index",
                    "envelope_feedthrough", "envelope_align_scale")
#: Columns of :func:`cross_check`.
CROSS_COLUMNS = ("stable", "passive", "passivity_margin", "sampled_passive", "sampled_margin")


@dataclass(frozen=True)
class CellEnvelope:
    """How a design sweep with an envelope designs each case: for its grid cell, the declared environment and rate.

    Each case's design is :func:`admittance.envelope.design_for_envelope` with the plants of its grid cell
    (:func:`cell_plants`: the grid neighbours and the corners of the box they span, built by the sweep's
    :class:`~admittance.sweep.plant.PlantFamily`) as its uncertainty, so that the schedule holds where it
    switches.

    Attributes
    ----------
    environment
        The declared environment box, or ``None`` (no environment: the bare sampled loop at the rate).
    deployment
        The declared deployment, or ``None`` (the case's rate, no delay, no filter).
    index
        The declared output-strict passivity index.
    align_stiffness
        ``[uncertainty] align_stiffness``: each case's ``Q`` aligned
        (:func:`~admittance.envelope.alignment.align_static_stiffness`).
    """

    environment: "EnvironmentBox | None" = None
    deployment: "Deployment | None" = None
    index: float = 0.0
    align_stiffness: bool = False


def cell_ranges(params: Mapping[str, float], neighbours: Mapping[str, float] | list[tuple[str, float]]
                ) -> dict[str, tuple[float, float]]:
    """Per grid axis, the range from the case's lower neighbour (or itself) to its upper one (or itself).

    Parameters
    ----------
    params
        The case's parameters.
    neighbours
        ``(axis, value)`` of each grid neighbour.
    """
    items = neighbours.items() if isinstance(neighbours, Mapping) else neighbours
    out: dict[str, tuple[float, float]] = {}
    for axis, value in items:
        lo, hi = out.get(axis, (float(params[axis]), float(params[axis])))
        out[axis] = (min(lo, float(value)), max(hi, float(value)))
    return out


def cell_plants(family: PlantFamily, params: Mapping[str, float], cell: Mapping[str, tuple[float, float]]
                ) -> dict[str, "AdmittanceProblem"]:
    """The plants of a case's grid cell: its neighbours and the corners of the box they span (label -> plant).

    Parameters
    ----------
    family
        The plant family.
    params
        The case's parameters.
    cell
        :func:`cell_ranges` (axes that do not change the plant, ``rate`` and ``env_*``, are ignored).

    Returns
    -------
    dict
        ``"q2=-0.711, q4=-2.11"`` -> plant; the case's own plant is not among them.
    """
    axes = {k: v for k, v in cell.items() if family.plant_key({k: v[0]}) and v[0] < v[1]}
    own_key = family.plant_key(params)
    out: dict[str, Any] = {}
    points = [dict(zip(axes, c)) for c in itertools.product(*axes.values())]
    points += [{k: v} for k, (lo, hi) in axes.items() for v in (lo, hi) if v != params[k]]
    seen = {own_key}
    for change in points:
        q = {**params, **change}
        key = family.plant_key(q)
        if key in seen:  # the own plant, or one already in (a neighbour that is also a corner)
            continue
        seen.add(key)
        label = ", ".join(f"{k}={v:.6g}" for k, v in change.items() if v != params[k])
        if label in out:  # values equal to six digits: the exact ones
            label = ", ".join(f"{k}={v!r}" for k, v in change.items() if v != params[k])
        out[label] = family.problem(q)
    return out


#: Largest number of pose-box corners :func:`declared_plants` certifies (2**8: a robot of up to 8 joints).
MAX_POSE_CORNERS = 256


def declared_plants(family: PlantFamily, declared: Any) -> tuple[dict[str, "AdmittanceProblem"],
                                                                dict[str, "AdmittanceProblem"]]:
    """The plants of a declared ``[uncertainty]`` on a URDF model, built by the sweep's plant family (one meaning).

    The model's plant is not affine in the pose, and a box of ``N`` joints has ``2**N`` corners; the program (14)
    carries the cheaper set and the exact certificates take the corners too:

    * **program**: the corners of the other ranges (payload, inertia and damping scales) at the design pose,
      and each joint at either end of its range with the others at the design pose (``2 N`` plants);
    * **members** (certified, not in the program): every corner of the whole box (at most
      :data:`MAX_POSE_CORNERS`; beyond that, none, and the certificate covers the program's plants only: the
      caller says so).

    A range that is one value applies to every plant. ``certify_points`` (the grid of a joint model's
    :class:`~admittance.envelope.uncertainty.ParameterBox`) does not apply: the corners are the members.

    Neither is a proof over the continuum of poses: the verdicts are the members'.

    Parameters
    ----------
    family
        The plant family of the nominal problem (:class:`~admittance.sweep.plant.PlantFamily`).
    declared
        The :class:`~admittance.envelope.declared.Uncertainty`.

    Returns
    -------
    (dict, dict)
        Program plants and further members, label -> plant (the nominal plant in neither).
    """
    from ..envelope.uncertainty import PARAMETERS as NOMINAL

    pose = getattr(family, "pose", None)
    ranges = declared.ranges(None if pose is None else list(pose))
    # A range that is one value moves every plant there (the nominal included: it is the family's at that value).
    own = {k: (float(v[0]) if v[0] == v[1] else float(family.pose[int(k[1:]) - 1]) if k.startswith("q")
               else NOMINAL[k]) for k, v in ranges.items()}
    rs = {k: v for k, v in ranges.items() if v[0] < v[1]}
    poses = [k for k in rs if k.startswith("q")]
    other = {k: v for k, v in rs.items() if k not in poses}
    seen = {family.plant_key(own)}
    program: dict[str, Any] = {}
    members: dict[str, Any] = {}

    def add(out: dict[str, Any], change: Mapping[str, float]) -> None:
        q = {**own, **change}
        key = family.plant_key(q)
        if key in seen:
            return
        seen.add(key)
        label = ", ".join(f"{k}={v:.6g}" for k, v in change.items())
        if label in program or label in members:  # ends equal to six digits: the exact values
            label = ", ".join(f"{k}={v!r}" for k, v in change.items())
        out[label] = family.problem(q)

    for corner in itertools.product(*other.values()):
        add(program, dict(zip(other, corner)))
    for k in poses:
        for v in rs[k]:
            add(program, {k: v})
    if 2 ** len(rs) <= MAX_POSE_CORNERS:
        for corner in itertools.product(*rs.values()):
            add(members, dict(zip(rs, corner)))
    return program, members


def _envelope_design(family: PlantFamily, params: Mapping[str, float], problem: "AdmittanceProblem", nominal: Any,
                     cell: Mapping[str, tuple[float, float]], how: CellEnvelope, rate: float) -> Any:
    """The envelope design of one case for its grid cell (:class:`CellEnvelope`)."""
    from ..envelope import Deployment, EnvironmentBox, design_for_envelope

    box = how.environment if how.environment is not None else EnvironmentBox.uniform(problem.plant.q2)
    dep = how.deployment if how.deployment is not None else Deployment(rate)
    return design_for_envelope(problem, box, dep, cell_plants(family, params, cell), index=how.index, nominal=nominal,
                               align_stiffness=how.align_stiffness)


def design_case(family: PlantFamily, params: Mapping[str, float], *, gamma: float | str, gamma_margin: float,
                rate: float, cell: Mapping[str, tuple[float, float]] | None = None,
                envelope: CellEnvelope | None = None) -> dict[str, Any]:
    """Design for the plant of one case and certify it (with ``envelope``: for its grid cell).

    Parameters
    ----------
    family
        The plant family.
    params
        The case's parameters.
    gamma, gamma_margin
        As in :func:`admittance.synthesis.design`.
    rate
        Sampling rate [Hz] of the sampled-data figures.
    cell
        The case's grid cell (:func:`cell_ranges`), with ``envelope``.
    envelope
        Design for the cell (:class:`CellEnvelope`) instead of the case's plant alone: the certificate columns
        are the nominal design's, :data:`ENVELOPE_COLUMNS` the envelope design's, and the figures and gains are
        the envelope design's.

    Returns
    -------
    dict
        :data:`DESIGN_COLUMNS` (and :data:`ENVELOPE_COLUMNS`), the evaluate figures and ``gains`` (JSON of the
        gains, for the schedule).

    Raises
    ------
    AdmittanceError
        Whatever the design raises (an assumption failing at this case, gamma below gamma_opt, an envelope
        that cannot be certified, ...).
    """
    from ..synthesis import design

    problem = family.problem(params)
    d = design(problem, gamma=gamma, gamma_margin=gamma_margin)
    unchanged, central = d.theorem2_summary()
    N, FF, R = d.nominal, d.feedforward, d.robust
    res = [N.control.residual, N.filter.residual, *R.residuals.values()]
    row: dict[str, Any] = {
        "gamma": float(R.gamma), "gamma_opt": float(R.gamma_opt), "ff_lower_bound": float(FF.lower_bound),
        "ff_gap": float(FF.gap), "theorem2_i": float(unchanged), "theorem2_ii": float(central),
        "theorem2_rtol": float(d.theorem2.rtol), "riccati_residual": float(max(res)),
        "design_time": float(d.timings["total"]),
    }
    if envelope is not None:
        ed = _envelope_design(family, params, problem, d, cell or {}, envelope, rate)
        ok = sum(m.verdict == "certified" for m in ed.members)
        row.update(envelope_hinf=ed.hinf_envelope, envelope_price=ed.price,
                   envelope_members=f"{ok}/{len(ed.members)}", envelope_worst_index=ed.worst_index(),
                   envelope_feedthrough=ed.feedthrough,
                   envelope_align_scale=None if ed.alignment is None else ed.alignment.scale)
        row["design_time"] = float(d.timings["total"]) + float(ed.timings["total"])
        d = ed.design
    fixed = FixedDesign.from_design(d)
    row.update(evaluate_case(fixed, family, params, rate=rate))
    row["gains"] = json.dumps(fixed.to_dict(), separators=(",", ":"))
    return row


def cross_check(gains: Mapping[str, Any], family: PlantFamily, own: Mapping[str, float], at: Mapping[str, float],
                *, rate: float) -> dict[str, Any]:
    """One case's design on another case's plant: stability and passivity, continuous and sampled.

    Parameters
    ----------
    gains
        The design's gains (:meth:`FixedDesign.to_dict`).
    family
        The plant family.
    own
        Parameters of the case the design was made for (its observer's plant).
    at
        Parameters of the case whose plant it runs on.
    rate
        Sampling rate [Hz] at ``at``.

    Returns
    -------
    dict
        :data:`CROSS_COLUMNS` -> value.
    """
    from .._lti import Sampled
    from ..analysis import passivity
    from ..closedloop import closed_loop, subsystem
    from ..sampled import sampled_passivity

    fixed = _fixed(gains, family.problem(own))
    problem = family.problem(at)
    P = problem.plant
    Gr = _drop_desired(problem, closed_loop(problem, fixed.controller()))
    stable = hurwitz(np.linalg.eigvals(Gr.A), Gr.A)
    row: dict[str, Any] = {"stable": stable, "passive": False, "passivity_margin": -math.inf}
    if stable:
        pas = passivity(subsystem(Gr, slice(P.q3, P.q3 + P.q2), slice(P.q1, P.q1 + P.q2)), indices=False)
        row.update(passive=bool(pas.passive), passivity_margin=float(pas.margin))
    sp = sampled_passivity(problem, Sampled(fixed.sampled(rate), 1.0 / rate), rate)
    row.update(sampled_passive=sp.passive, sampled_margin=sp.margin)
    return row


def _fixed(gains: Mapping[str, Any], problem: Any) -> FixedDesign:
    P = problem.plant
    arr = lambda key, shape: np.array(gains[key], dtype=float).reshape(shape)  # noqa: E731
    nq = len(gains["Aq"])
    Q = SS(arr("Aq", (nq, nq)), arr("Bq", (nq, P.p)), arr("Cq", (P.m, nq)), arr("Dq", (P.m, P.p)))
    return FixedDesign(problem, arr("F", (P.m, P.n)), arr("L", (P.n, P.p)), arr("Fd", (P.m, problem.nd)),
                       arr("Fw2", (P.m, P.q2)), Q, float(gains["gamma"]))


def regions(case_set: Any, rows: Mapping[str, Mapping[str, Any]],
            checks: Mapping[tuple[str, str], Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The region around each grid case where its design stays passive (continuous test).

    Parameters
    ----------
    case_set
        The grid (:class:`~admittance.sweep.cases.CaseSet`).
    rows
        Case id -> its design row (``passive`` for its own plant, ``error`` if it failed).
    checks
        ``(design case, plant case)`` -> :func:`cross_check` row.

    Returns
    -------
    list of dict
        Per case: ``case_id``, ``neighbours``, ``neighbours_passive``, ``neighbours_sampled_passive`` and,
        per axis, ``<axis>_lo`` and ``<axis>_hi``: the smallest and largest value along that axis
        (its own and its two neighbours') at which the design is passive (empty if it is nowhere).
    """
    params = {c.case_id: c.params for c in case_set.cases}
    out = []
    for cid, nbrs in case_set.neighbours().items():
        row = rows.get(cid, {})
        rec: dict[str, Any] = {"case_id": cid}
        ok = not row.get("error") and row.get("passive") is True
        results = [(nid, axis, checks.get((cid, nid))) for nid, axis, _ in nbrs] if ok else []
        rec["neighbours"] = len(nbrs) if ok else 0
        rec["neighbours_passive"] = sum(1 for _, _, r in results if r and r.get("passive") is True)
        rec["neighbours_sampled_passive"] = sum(1 for _, _, r in results if r and r.get("sampled_passive") is True)
        for axis in case_set.axes:
            vals = [params[cid][axis]] if ok else []
            vals += [params[nid][axis] for nid, a, r in results if a == axis and r and r.get("passive") is True]
            rec[f"{axis}_lo"] = min(vals) if vals else None
            rec[f"{axis}_hi"] = max(vals) if vals else None
        out.append(rec)
    return out
