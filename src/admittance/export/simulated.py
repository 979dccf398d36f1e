"""The controllers ``admittance simulate`` and the report run: the deployed one, not a copy.

:func:`simulation_controllers` deploys the design at the simulation's rate
(:func:`~admittance.export.deployed.deploy`, the function ``admittance export`` calls:
the feed-forward re-chosen when the continuous design is not passive sampled at that
rate) and hands the simulations its matrices, so that the simulated controller is the
exported one, matrix for matrix (the same ``controller_sha256``). The ``nominal``
companion is the deployed gains without ``Q``. At a rate where no feed-forward makes
the sampled loop passive (:class:`~admittance.export.rate.RateInfeasibleError`: export
refuses it), or where the rate-aware program fails (:class:`~admittance.exceptions.NumericalError`:
export fails too), the continuous design's sampled controller runs instead, and
:attr:`SimulationControllers.info` says so.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ..exceptions import NumericalError
from .deployed import DeployedController, deploy
from .rate import RateInfeasibleError, change_text

if TYPE_CHECKING:  # pragma: no cover
    from .._lti import SS, Sampled
    from ..sampled import SampledPassivity
    from ..synthesis import Design

__all__ = ["SimulationControllers", "simulation_controllers", "controller_info", "ran_text"]


@dataclass(frozen=True)
class SimulationControllers:
    """What a simulation runs, by the report's names.

    Attributes
    ----------
    controllers
        ``complementary`` (the deployed controller), ``nominal`` (its gains without ``Q``)
        and, when asked, the baselines ``pd_position`` and ``force_feedforward``.
    deployed
        The deployed controller, or ``None`` when the rate admits none.
    sampled
        Sampled-data passivity of the ``complementary`` loop at the rate.
    info
        Which controller ran (:func:`controller_info`): the JSON's ``controller`` block.
    """

    controllers: dict[str, "SS | Sampled"]
    deployed: DeployedController | None
    sampled: "SampledPassivity"
    info: dict[str, Any]


def controller_info(dep: DeployedController) -> dict[str, Any]:
    """Which controller ran: rate, whether the feed-forward was re-chosen for it, norms and both hashes.

    Parameters
    ----------
    dep
        The deployed controller.

    Returns
    -------
    dict
        ``deployed`` (true), ``rate`` [Hz], ``feedforward_rechosen_for_rate``, ``hinf_z1w2`` (of the
        gains that ran), ``hinf_z1w2_continuous_design``, ``note``, ``problem_sha256`` and
        ``controller_sha256`` (equal to those ``admittance export --rate`` writes).
    """
    rd = dep.rate_design
    return {
        "deployed": True, "rate": dep.rate, "feedforward_rechosen_for_rate": rd.redesigned,
        "hinf_z1w2": rd.design.feedforward.hinf_z1w2, "hinf_z1w2_continuous_design": rd.hinf_z1w2_continuous_design,
        "note": rd.note, "problem_sha256": dep.problem_sha256, "controller_sha256": dep.controller_sha256,
    }


def simulation_controllers(design: "Design", rate: float, *, baselines: bool = False) -> SimulationControllers:
    """The controllers of a simulation at ``rate`` Hz, the complementary one as deployed (module docstring).

    Parameters
    ----------
    design
        The continuous design (:func:`admittance.design`).
    rate
        The simulation's sampling rate [Hz].
    baselines
        Add the PD position and force feed-forward baselines (a mechanical problem).

    Returns
    -------
    SimulationControllers
    """
    from ..provenance import problem_hash
    from ..sampled import sampled_passivity

    try:
        dep: DeployedController | None = deploy(design, rate, measure_float=False)
    except (RateInfeasibleError, NumericalError) as exc:  # export refuses (or fails at) this rate: said in info
        dep, why = None, str(exc)
    if dep is not None:
        d = dep.rate_design.design
        K = dep.sampled()
        sampled = dep.rate_design.sampled
        info = controller_info(dep)
    else:
        d = design
        K = design.sampled_controller(rate)
        sampled = sampled_passivity(design.problem, K, rate)
        info = {"deployed": False, "rate": float(rate), "feedforward_rechosen_for_rate": False,
                "hinf_z1w2": design.feedforward.hinf_z1w2, "hinf_z1w2_continuous_design": design.feedforward.hinf_z1w2,
                "note": f"the continuous design's sampled controller ran: {why}",
                "problem_sha256": problem_hash(design.problem), "controller_sha256": None}
    controllers: dict[str, SS | Sampled] = {"complementary": K, "nominal": d.sampled_controller(rate, with_q=False)}
    if baselines:
        from ..baselines import force_feedforward_controller, pd_position_controller

        controllers["pd_position"] = pd_position_controller(d.problem)
        controllers["force_feedforward"] = force_feedforward_controller(d.problem)
    return SimulationControllers(controllers, dep, sampled, info)


def ran_text(info: dict[str, Any]) -> str:
    """One line saying which controller ran, from :func:`controller_info` (or the fallback's block).

    Parameters
    ----------
    info
        :attr:`SimulationControllers.info`.

    Returns
    -------
    str
    """
    if not info["deployed"]:
        return f"controller: NOT the exported one ({info['note']})"
    how = ("feed-forward re-chosen for the rate, ||T_z1w2||_inf "
           f"{change_text(info['hinf_z1w2_continuous_design'], info['hinf_z1w2'])}"
           if info["feedforward_rechosen_for_rate"] else "the continuous design's gains, passive at the rate")
    return (f"controller: the exported one at {info['rate']:g} Hz ({how}); "
            f"controller SHA-256 {info['controller_sha256'][:16]}…, problem SHA-256 {info['problem_sha256'][:16]}…")
