"""The declared model uncertainty: parameter ranges turned into vertex plants (issue #23, items 1 and 3).

:class:`ParameterBox` holds ranges of the parameters the sweep perturbs (one meaning: a point mass
``payload`` [kg] at the tool of a planar arm with links ``lever`` at ``pose``, adding ``payload J' J``
to the inertia and ``payload K_g`` to the stiffness; ``inertia_scale``, ``damping_scale`` (friction),
``stiffness_scale`` multiplying ``M``, ``B``, ``K``), for a joint or joints model built by
:func:`~admittance.builders.joints_problem` (``problem.metadata["mechanics"]``). :meth:`ParameterBox.plants`
returns the plants at the vertices of the box (``points=2``) or on a grid over it, each rebuilt with the
same builder, desired model and weights, so the nominal parameters reproduce the nominal plant.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..builders import joints_problem, planar_payload_terms
from ..exceptions import InvalidInputError
from ..feedforward.force_filter import same_structure
from ..problem import AdmittanceProblem
from .box import Range

if TYPE_CHECKING:  # pragma: no cover
    from .declared import Uncertainty

__all__ = ["ParameterBox", "PARAMETERS"]

#: The uncertain parameters and their nominal values.
PARAMETERS = {"payload": 0.0, "inertia_scale": 1.0, "damping_scale": 1.0, "stiffness_scale": 1.0}


def _range(name: str, value: Any) -> Range:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"uncertainty {name} must be a range (low, high); found {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise InvalidInputError(f"uncertainty {name} must satisfy low <= high (finite); found ({lo!r}, {hi!r})")
    if name != "payload" and lo < 0:
        raise InvalidInputError(f"uncertainty {name} is a scale factor and must be >= 0; found ({lo!r}, {hi!r})")
    return lo, hi


@dataclass(frozen=True)
class ParameterBox:
    """Ranges of the plant's uncertain parameters (the sweep's ``payload`` and scale factors), as vertex plants.

    The declared :class:`~admittance.envelope.declared.Uncertainty` (the ``[uncertainty]`` table) becomes one
    with :meth:`from_declared`; this class adds the payload geometry and builds the plants.

    Parameters
    ----------
    payload
        Point mass at the tool [kg], ``(low, high)`` (negative: lighter than the model).
    inertia_scale, damping_scale, stiffness_scale
        Factors on ``M``, ``B`` (friction), ``K``.
    lever, pose, gravity
        The payload's geometry (as the sweep's settings): link lengths [m], joint angles [rad] from
        hanging down, gravity [m/s^2]; one number or one per joint.

    Examples
    --------
    >>> from admittance.examples import paper
    >>> u = ParameterBox(payload=(-2.0, 2.0), damping_scale=(0.5, 1.5))
    >>> [round(float(p.plant.A[1, 0]), 4) for _, p in u.plants(paper())][:2]  # -K/M at payload -2 kg
    [-4.0333, -4.0333]
    """

    payload: Range = (0.0, 0.0)
    inertia_scale: Range = (1.0, 1.0)
    damping_scale: Range = (1.0, 1.0)
    stiffness_scale: Range = (1.0, 1.0)
    lever: float | tuple[float, ...] = 0.3
    pose: float | tuple[float, ...] = 0.0
    gravity: float = 9.81

    def __post_init__(self) -> None:
        for name in PARAMETERS:
            object.__setattr__(self, name, _range(name, getattr(self, name)))
        for name in ("lever", "pose"):
            raw = getattr(self, name)
            vals = (raw,) if isinstance(raw, (int, float)) else tuple(raw)
            if not vals or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals):
                raise InvalidInputError(f"uncertainty {name} must be a finite number or a list of them; found {raw!r}")
            if name == "lever" and min(vals) <= 0:
                raise InvalidInputError(f"uncertainty lever must be positive; found {raw!r}")
            object.__setattr__(self, name, tuple(float(v) for v in vals))
        if not (isinstance(self.gravity, (int, float)) and math.isfinite(self.gravity) and self.gravity >= 0):
            raise InvalidInputError(f"uncertainty gravity must be a finite number >= 0; found {self.gravity!r}")

    @classmethod
    def from_declared(cls, declared: "Uncertainty") -> "ParameterBox":
        """The box of a declared :class:`~admittance.envelope.declared.Uncertainty` (absent ranges nominal).

        Parameters
        ----------
        declared
            The ``[uncertainty]`` table's ranges; its ``lever`` (``None``: the sweep's default, 0.3 m) is the
            payload's geometry, hanging straight down as in the sweep.

        Returns
        -------
        ParameterBox

        Raises
        ------
        InvalidInputError
            If it declares a pose box (URDF models: not turned into vertex plants here).
        """
        if declared.pose is not None:
            raise InvalidInputError("a pose box (uncertainty.pose) is not turned into vertex plants by the envelope "
                                    "design; give the uncertainty as a list of plants")
        kw: dict[str, Any] = {k: getattr(declared, k) for k in PARAMETERS if getattr(declared, k) is not None}
        if declared.lever is not None:
            kw["lever"] = declared.lever
        return cls(**kw)

    def ranges(self) -> dict[str, Range]:
        """The parameters that vary (``low < high``) and their ranges."""
        return {k: getattr(self, k) for k in PARAMETERS if getattr(self, k)[0] < getattr(self, k)[1]}

    def to_dict(self) -> dict[str, Any]:
        """JSON form: every range and the payload geometry."""
        return {**{k: list(getattr(self, k)) for k in PARAMETERS}, "lever": list(self.lever),  # type: ignore[arg-type]
                "pose": list(self.pose), "gravity": self.gravity}  # type: ignore[arg-type]

    def _geometry(self, k: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        out = []
        for name in ("lever", "pose"):
            vals: tuple[float, ...] = getattr(self, name)
            if len(vals) not in (1, k):
                raise InvalidInputError(f"uncertainty {name} has {len(vals)} entries; the model has {k} joints")
            out.append(np.broadcast_to(np.array(vals), (k,)).copy())
        return out[0], out[1]

    def plant(self, problem: AdmittanceProblem, params: dict[str, float]) -> AdmittanceProblem:
        """The plant with the parameters ``params`` (absent ones nominal), rebuilt like ``problem``.

        Parameters
        ----------
        problem
            A joint or joints problem (:func:`~admittance.builders.joints_problem`).
        params
            Values of :data:`PARAMETERS`.

        Raises
        ------
        InvalidInputError
            If the problem has no mechanical model, or the perturbed inertia is not positive definite.
        """
        mech = problem.metadata.get("mechanics")
        if mech is None:
            raise InvalidInputError("parameter ranges need a joint or joints model (joints_problem); for any other "
                                    "model give the uncertainty as a list of plants")
        P = problem.plant
        k = mech["inertia"].shape[0]
        lever, pose = self._geometry(k)
        Jm, Kg = planar_payload_terms(lever, pose, self.gravity)
        v = {**PARAMETERS, **params}
        M = v["inertia_scale"] * mech["inertia"] + v["payload"] * Jm
        B = v["damping_scale"] * mech["damping"]
        K = v["stiffness_scale"] * mech["stiffness"] + v["payload"] * Kg
        eig = np.linalg.eigvalsh(0.5 * (M + M.T))
        if eig.min() <= 1e-9 * max(1.0, abs(eig).max()):
            raise InvalidInputError(f"the inertia at {params} is not positive definite (smallest eigenvalue "
                                    f"{eig.min():.4g}): narrow the payload or inertia_scale range")
        wp, wv, wu = np.diag(P.C1[:k, :k]), np.diag(P.C1[k:2 * k, k:2 * k]), np.diag(P.D13[2 * k:3 * k, :])

        def one(a: NDArray[np.float64]) -> Any:
            return float(a.ravel()[0]) if k == 1 else a

        rebuilt = joints_problem(one(M), one(B), one(K), one(mech["desired_inertia"]), one(mech["desired_damping"]),
                                 one(mech["desired_stiffness"]), noise=one(mech["noise"]), position_weight=one(wp),
                                 velocity_weight=one(wv), effort_weight=one(wu), gamma=problem.gamma,
                                 description=problem.description, effort_reference=mech["effort_reference"])
        return same_structure(problem, rebuilt)  # the controller's force-filter state, if the nominal has one

    def plants(self, problem: AdmittanceProblem, points: int = 2) -> list[tuple[dict[str, float], AdmittanceProblem]]:
        """The plants on a grid of ``points`` values per varying parameter (2: the vertices).

        Parameters
        ----------
        problem
            The nominal joint or joints problem.
        points
            Values per varying parameter, ends included (at least 2).

        Returns
        -------
        list of (dict, AdmittanceProblem)
            The parameters and the plant, the vertices first.
        """
        if not isinstance(points, int) or points < 2:
            raise InvalidInputError(f"points must be an integer >= 2; found {points!r}")
        rs = self.ranges()
        if not rs:
            return []
        axes = [np.linspace(lo, hi, points) for lo, hi in rs.values()]
        combos = [dict(zip(rs, (float(x) for x in c))) for c in itertools.product(*axes)]
        ends = [{n: lo_hi for n, lo_hi in zip(rs, c)} for c in itertools.product(*rs.values())]
        ordered = ends + [c for c in combos if c not in ends]
        return [(c, self.plant(problem, c)) for c in ordered]
