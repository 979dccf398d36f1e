"""The declared operating envelope: the model's uncertainty, and the three tables together (issue #23, item 1).

* :class:`Uncertainty` — ranges of the sweep's parameters (:data:`~admittance.parameters.PARAMETERS`:
  ``payload`` [kg] with its ``lever`` [m], ``inertia_scale``, ``damping_scale``,
  ``stiffness_scale``) and, for a URDF model, a box of joint angles around the design pose (the
  sweep's ``q1 ... qN``), each with the meaning the sweep gives it
  (:class:`~admittance.sweep.plant.PlantFamily`);
* :class:`Envelope` — the environment on the ports (:class:`~admittance.envelope.box.EnvironmentBox`),
  the uncertainty and the deployment (:class:`~admittance.envelope.box.Deployment`), each optional:
  the configuration's ``[environment]``, ``[uncertainty]`` and ``[deployment]`` tables.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, fields
from typing import Any, Sequence

from ..exceptions import InvalidInputError
from ..parameters import UNCERTAIN_PARAMETERS, parameter_value
from ..validation import finite_number, nonnegative_number, positive_numbers
from .box import Deployment, EnvironmentBox, Range

__all__ = ["Uncertainty", "Envelope"]


def _range(name: str, value: Any, parameter: str | None) -> Range:
    """``value`` as ``(low, high)``: two numbers (each in ``parameter``'s domain when given), ``low <= high``."""
    try:
        lo_raw, hi_raw = value
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a range (low, high); found {value!r}") from None
    if parameter is None:
        lo, hi = finite_number(f"{name}[0]", lo_raw), finite_number(f"{name}[1]", hi_raw)
    else:
        lo, hi = parameter_value(parameter, lo_raw), parameter_value(parameter, hi_raw)
    if lo > hi:
        raise InvalidInputError(f"{name} is reversed: low {lo!r} > high {hi!r} (a range is written low, high)")
    return (lo, hi)


@dataclass(frozen=True)
class Uncertainty:
    """Ranges of the model's uncertain parameters, with the sweep's names and meaning.

    Each range is ``(low, high)``, ``low <= high``, both in the parameter's domain
    (:data:`~admittance.parameters.PARAMETERS`); ``None`` leaves the parameter at its nominal value.

    Parameters
    ----------
    payload
        Point mass [kg] added at the tool (negative: lighter than the model). On a joint or joints
        model it sits at the end of a planar arm of link lengths ``lever`` hanging straight down
        (the sweep's :class:`~admittance.sweep.cases.SweepSettings` with that lever: ``m l²`` of
        inertia and ``m g l`` of gravity stiffness for one joint); on a URDF model at its frame.
    lever
        Link lengths [m] of that planar arm: one number (every link) or one per joint (joint and
        joints models only); ``None``: the sweep's default geometry
        (:class:`~admittance.sweep.cases.SweepSettings`).
    inertia_scale
        Factor on the inertia matrix ``M`` (a URDF model: on every link's mass and inertia).
    damping_scale
        Factor on the damping (friction) matrix ``B``.
    stiffness_scale
        Factor on the stiffness matrix ``K`` (joint and joints models only).
    pose
        Offsets [rad] from the design pose ``plant.pose`` of a URDF model: one range for every
        joint, or one per joint (the sweep's ``q1 ... qN`` are the design pose plus these).

    Examples
    --------
    >>> u = Uncertainty(payload=(-2.0, 2.0), lever=0.3, damping_scale=(0.5, 1.5))
    >>> u.lever, u.ranges()
    ((0.3,), {'payload': (-2.0, 2.0), 'damping_scale': (0.5, 1.5)})
    >>> len(u.corners())
    4
    """

    payload: Range | None = None
    lever: float | tuple[float, ...] | None = None
    inertia_scale: Range | None = None
    damping_scale: Range | None = None
    stiffness_scale: Range | None = None
    pose: Range | tuple[Range, ...] | None = None

    def __post_init__(self) -> None:
        for name in UNCERTAIN_PARAMETERS:
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _range(name, value, name))
        if self.lever is not None:
            object.__setattr__(self, "lever", positive_numbers("lever", self.lever))
        if self.pose is not None:
            seq = list(self.pose)
            if len(seq) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in seq):
                seq = [tuple(seq)]
            if not seq:
                raise InvalidInputError("pose is empty: give one range (low, high) of offsets, or one per joint")
            object.__setattr__(self, "pose", tuple(_range(f"pose[{i}]", r, None) for i, r in enumerate(seq)))

    def ranges(self, pose: Sequence[float] | None = None) -> dict[str, Range]:
        """The declared ranges under the sweep's parameter names.

        Parameters
        ----------
        pose
            The design pose ``plant.pose`` [rad]; with a pose box, adds ``q1 ... qN`` (the pose plus
            the offsets; one range for every joint is repeated).

        Returns
        -------
        dict
            Parameter name -> ``(low, high)``, the declared ones only.
        """
        out: dict[str, Range] = {name: getattr(self, name) for name in UNCERTAIN_PARAMETERS
                                 if getattr(self, name) is not None}
        if self.pose is not None and pose is not None:
            boxes = self.pose_box(pose)
            out.update({f"q{i + 1}": r for i, r in enumerate(boxes)})
        return out

    def pose_box(self, pose: Sequence[float]) -> tuple[Range, ...]:
        """The box of joint angles [rad]: ``pose[i] + offsets[i]`` per joint.

        Parameters
        ----------
        pose
            The design pose [rad], one per joint.

        Returns
        -------
        tuple of (float, float)

        Raises
        ------
        InvalidInputError
            No pose box, or one whose number of ranges is neither 1 nor the number of joints.
        """
        if self.pose is None:
            raise InvalidInputError("the uncertainty declares no pose box")
        q0 = [float(v) for v in pose]
        offsets = self.pose
        assert isinstance(offsets, tuple)
        if len(offsets) not in (1, len(q0)):
            raise InvalidInputError(f"pose has {len(offsets)} ranges; the robot has {len(q0)} joints (give 1 or "
                                    f"{len(q0)})")
        rs = offsets * len(q0) if len(offsets) == 1 else offsets
        return tuple((q + r[0], q + r[1]) for q, r in zip(q0, rs))  # type: ignore[index]

    def corners(self, pose: Sequence[float] | None = None) -> list[dict[str, float]]:
        """Every corner of the box of :meth:`ranges`, as sweep cases (parameter name -> value).

        Parameters
        ----------
        pose
            The design pose, for the pose box (as in :meth:`ranges`).

        Returns
        -------
        list of dict
            ``2**k`` cases for ``k`` declared ranges (a degenerate range counts once); ``[{}]`` for none.
        """
        rs = self.ranges(pose)
        axes = [sorted({lo, hi}) for lo, hi in rs.values()]
        return [dict(zip(rs, values)) for values in itertools.product(*axes)]

    def to_dict(self) -> dict[str, Any]:
        """JSON form: the declared ranges as ``[low, high]`` (the ``[uncertainty]`` table's keys)."""
        out: dict[str, Any] = {name: list(getattr(self, name)) for name in UNCERTAIN_PARAMETERS
                               if getattr(self, name) is not None}
        if self.lever is not None:
            lever = self.lever
            assert isinstance(lever, tuple)
            out["lever"] = lever[0] if len(lever) == 1 else list(lever)
        if self.pose is not None:
            offsets = self.pose
            assert isinstance(offsets, tuple)
            out["pose"] = [list(r) for r in offsets]  # type: ignore[arg-type]
        return out


@dataclass(frozen=True)
class Envelope:
    """The declared operating envelope: environment, uncertainty and deployment, each optional.

    Parameters
    ----------
    environment
        The environment on the interaction ports (``[environment]``), or ``None``.
    uncertainty
        The model's uncertainty (``[uncertainty]``), or ``None``.
    deployment
        How the controller runs (``[deployment]``), or ``None``.
    passivity_index
        The output-strict passivity index every plant of the uncertainty set keeps under the envelope
        design (``[uncertainty] passivity_index``; for one port the least damping the port renders,
        ``min_omega Re Z``, in the port's damping units); 0: plain passivity.
    align_stiffness
        ``[uncertainty] align_stiffness``: design with a ``Q`` that aligns the loop's static stiffness with the
        desired one (:func:`~admittance.envelope.alignment.align_static_stiffness`), so that a cell of plants of a
        coupled robot shares the feedback; ``||T_z1w1||`` pays, measured and reported.

    Examples
    --------
    >>> env = Envelope(deployment=Deployment(1000.0))
    >>> env.to_dict()["deployment"]["rate"]
    1000.0
    """

    environment: EnvironmentBox | None = None
    uncertainty: Uncertainty | None = None
    deployment: Deployment | None = None
    passivity_index: float = 0.0
    align_stiffness: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.align_stiffness, bool):
            raise InvalidInputError(f"align_stiffness must be True or False; found {self.align_stiffness!r}")
        for f, kind in zip(fields(self), (EnvironmentBox, Uncertainty, Deployment)):
            value = getattr(self, f.name)
            if value is not None and not isinstance(value, kind):
                raise InvalidInputError(f"{f.name} must be a {kind.__name__} or None; found {type(value).__name__}")
        object.__setattr__(self, "passivity_index", nonnegative_number("passivity_index", self.passivity_index))

    def to_dict(self) -> dict[str, Any]:
        """JSON form, one entry per declared table, with the configuration's keys.

        Returns
        -------
        dict
            ``environment``: per port ``mass``, ``damping``, ``stiffness`` as ``[[low, high], ...]``;
            ``uncertainty``: :meth:`Uncertainty.to_dict`; ``deployment``: ``rate``,
            ``delay_samples``, ``filter_cutoff`` (when there is a filter), ``filter_order``, ``hold``.
        """
        out: dict[str, Any] = {}
        if self.environment is not None:
            box = self.environment
            out["environment"] = {k: [list(r) for r in getattr(box, k)] for k in ("mass", "damping", "stiffness")}
        if self.uncertainty is not None or self.passivity_index or self.align_stiffness:
            out["uncertainty"] = {**({} if self.uncertainty is None else self.uncertainty.to_dict()),
                                  **({"passivity_index": self.passivity_index} if self.passivity_index else {}),
                                  **({"align_stiffness": True} if self.align_stiffness else {})}
        if self.deployment is not None:
            d = self.deployment
            dep: dict[str, Any] = {"rate": d.rate, "delay_samples": d.delay_samples}
            if d.filter_cutoff is not None:
                dep.update(filter_cutoff=d.filter_cutoff, filter_order=d.filter_order)
            dep["hold"] = d.hold
            out["deployment"] = dep
        return out
