"""The complete design, step by step, and its machine-readable report.

:func:`design` runs the method in the paper's order:

1. the assumption checks (:mod:`admittance.assumptions`);
2. the nominal H2 gains ``(F, L)`` of (13) (:mod:`admittance.nominal`);
3. the feed-forward gains ``(F_d, F_w2)`` of (14) (:mod:`admittance.feedforward`);
4. the robustification ``Q`` of Theorem 1 (:mod:`admittance.robust`);
5. the complete controller (11) (:mod:`admittance.controller`) and the
   Theorem 2 checks (:mod:`admittance.verification`).

Each step verifies its own result on the closed loop before returning it, so a
:class:`Design` object exists only for a design whose guarantees were measured.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ._lti import Sampled, StateSpaceData, to_statespace
from ._threads import problem_order, with_blas_policy
from .assumptions import AssumptionCheck, check_assumptions
from .controller import Gains, controller_signal_names
from .nominal import NominalDesign, h2_design
from .problem import AdmittanceProblem

if TYPE_CHECKING:  # imported at run time only where used: they pull in SciPy's sparse and the solvers
    from .analysis import PassivityResult
    from .feedforward import FeedforwardDesign
    from .feedforward.design import FeedforwardMethod
    from .robust import RobustDesign
    from .verification import Theorem2Report
from .defaults import DEFAULT_GAMMA_MARGIN
from .provenance import provenance

__all__ = ["Design", "design"]


def _mat(M: Any) -> list[list[float]]:
    """Row-major nested lists of floats, for JSON."""
    rows: list[list[float]] = np.atleast_2d(np.asarray(M, dtype=float)).tolist()
    return rows


@dataclass(frozen=True)
class Design:
    """Result of :func:`design`.

    Attributes
    ----------
    problem
        The problem solved.
    checks
        Outcomes of the assumption checks (all hold, or :func:`design` raised).
    nominal
        The nominal H2 design (13).
    feedforward
        The feed-forward design (14) with its optimality certificate.
    robust
        The robustification of Theorem 1.
    controller
        The complete controller (11): inputs ``[y; w2]``, output ``u``,
        states ``[x_hat; x_d; x_q]`` (a :class:`~admittance.StateSpaceData`; named
        signals: :meth:`controller_statespace`). Deployed at a rate by
        :func:`admittance.export_controller`.
    nominal_controller
        The same without ``Q``.
    theorem2
        The measured Theorem 2 residuals.
    admittance
        The closed-loop admittance ``T_z2w2`` (15).
    admittance_passivity
        Its exact passivity test (verdict, margin, indices).
    timings
        Seconds spent in each step.
    gamma_requested
        The gamma asked for (a number or ``"optimal"``), for the report's provenance.
    gamma_margin
        The margin above ``gamma_opt`` used with ``"optimal"``.
    """

    problem: AdmittanceProblem
    checks: list[AssumptionCheck]
    nominal: NominalDesign
    feedforward: FeedforwardDesign
    robust: RobustDesign
    controller: StateSpaceData
    nominal_controller: StateSpaceData
    theorem2: Theorem2Report
    admittance: StateSpaceData
    admittance_passivity: PassivityResult
    timings: dict[str, float] = field(default_factory=dict)
    gamma_requested: float | str | None = None
    gamma_margin: float | None = None

    def theorem2_summary(self) -> tuple[float, float]:
        """Worst relative residuals of Theorem 2 (i) (nominal maps unchanged by Q) and (ii) (central loop)."""
        checks = self.theorem2.checks
        return (max(c.relative for c in checks if c.part == "i"),
                max(c.relative for c in checks if c.part == "ii"))

    @property
    def gains(self) -> Gains:
        """``(F, L, Fd, Fw2, Q)`` of the controller (11), one value."""
        return Gains(self.nominal.F, self.nominal.L, self.feedforward.Fd, self.feedforward.Fw2, self.robust.Q)

    def sampled_controller(self, rate: float, *, with_q: bool = True) -> Sampled:
        """The controller as deployed at ``rate`` Hz (:func:`admittance.controller.sampled_controller`).

        Returns a :class:`~admittance._lti.Sampled` (with ``Q`` unless ``with_q`` is false).
        """
        from .validation import rate_value

        rate = rate_value("rate", rate)
        Ts = 1.0 / rate
        gains = self.gains if with_q else self.gains.without_q()
        return Sampled(gains.sampled(self.problem, Ts), Ts)

    def controller_statespace(self) -> Any:
        """The complete controller (11) as a named :class:`control.StateSpace`."""
        names = controller_signal_names(self.problem, self.robust.Q.A.shape[0])
        return to_statespace(self.controller, name="complementary_admittance_controller", **names)

    def statespace(self) -> dict[str, Any]:
        """Every system of the design as a named :class:`control.StateSpace`.

        Keys: ``"controller"`` (11), ``"nominal_controller"`` (11) without ``Q``, ``"Q"`` (18),
        ``"central"`` (the central H-infinity controller), ``"admittance"`` (``T_z2w2`` of (15)).
        """
        P = self.problem.plant
        f = [f"f[{i}]" for i in range(P.p)]
        uf = [f"u_f[{i}]" for i in range(P.m)]
        y = [f"y[{i}]" for i in range(P.p)]
        u = [f"u[{i}]" for i in range(P.m)]
        nominal_names = controller_signal_names(self.problem, 0)
        return {
            "controller": self.controller_statespace(),
            "nominal_controller": to_statespace(self.nominal_controller, name="nominal_controller", **nominal_names),
            "Q": to_statespace(self.robust.Q, inputs=f, outputs=uf, name="Q"),
            "central": to_statespace(self.robust.central, inputs=y, outputs=u, name="central_hinf_controller"),
            "admittance": to_statespace(self.admittance, inputs=[f"w2[{i}]" for i in range(P.q2)],
                                        outputs=[f"z2[{i}]" for i in range(P.q2)], name="T_z2w2"),
        }

    def to_dict(self) -> dict[str, Any]:
        """The JSON report: matrices as nested lists, row-major."""
        P, Dm, N, FF, R = self.problem.plant, self.problem.desired, self.nominal, self.feedforward, self.robust
        K = self.controller
        names = controller_signal_names(self.problem, R.Q.A.shape[0])
        pas = self.admittance_passivity
        t2 = self.theorem2
        unchanged, central = self.theorem2_summary()
        residuals = {N.control.equation: N.control.residual, N.filter.equation: N.filter.residual, **R.residuals}
        return {
            "plant": {k: _mat(v) for k, v in P.matrices().items()},
            "desired": {**{k: _mat(v) for k, v in Dm.matrices().items()}, "C1d": _mat(self.problem.C1d)},
            "nominal": {
                "F": _mat(N.F),
                "L": _mat(N.L),
                "h2_z1w1": N.h2_z1w1,
                "closed_loop_poles": [[float(p.real), float(p.imag)] for p in N.closed_loop_poles],
            },
            "feedforward": {
                "Fd": _mat(FF.Fd),
                "Fw2": _mat(FF.Fw2),
                "hinf_z1w2": FF.hinf_z1w2,
                "peak_frequency": FF.peak_frequency,
                "lower_bound": FF.lower_bound,
                "lower_bound_source": FF.lower_bound_source,
                "gap": FF.gap,
                "passive": bool(FF.passive),
                "passivity_verdict": FF.passivity_verdict,
                "passivity_margin": FF.passivity_margin,
                "passivity_tolerance": FF.passivity_tolerance,
                "passivity_frequency": FF.passivity_frequency,
                "solver": FF.solver,
                "method": FF.method,
                "tightened": bool(FF.tightened),
                "note": FF.note,
            },
            "robust": {
                "gamma": R.gamma,
                "gamma_opt": R.gamma_opt,
                "Aq": _mat(R.Aq),
                "Bq": _mat(R.Bq),
                "Cq": _mat(R.Cq),
                "Dq": _mat(R.Dq),
                "hinf_z1w1": R.hinf_z1w1,
                "peak_frequency": R.peak_frequency,
                "hinf_z1w1_without_q": R.hinf_z1w1_without_q,
                "peak_frequency_without_q": R.peak_frequency_without_q,
                "rho_P1P2": R.rho,
                **({"note": R.note} if R.note else {}),
            },
            "controller": {
                "A": _mat(K.A),
                "B": _mat(K.B),
                "C": _mat(K.C),
                "D": _mat(K.D),
                **names,
            },
            "admittance": {
                "passive": bool(pas.passive),
                "verdict": pas.verdict,
                "margin": pas.margin,
                "tolerance": pas.tolerance,
                "frequency": pas.frequency,
                "input_index": pas.input_index,
                "output_index": pas.output_index,
                "relative_index": pas.relative_index,
            },
            "checks": {
                "assumptions": {c.name: {"ok": c.ok, "detail": c.detail, "margin": c.margin} for c in self.checks},
                "riccati_residuals": residuals,
                "theorem2_nominal_unchanged": unchanged,
                "theorem2_equals_central": central,
                "theorem2_rtol": t2.rtol,
                "theorem2": t2.as_dict(),
            },
            "timings": self.timings,
            "provenance": provenance(self.problem, self.problem.gamma if self.gamma_requested is None
                                     else self.gamma_requested, self.gamma_margin),
        }


@with_blas_policy(problem_order)
def design(
    problem: AdmittanceProblem,
    *,
    gamma: float | str | None = None,
    gamma_margin: float | None = None,
    feedforward_method: FeedforwardMethod = "auto",
    progress: Callable[[str], None] | None = None,
) -> Design:
    """Design the complete admittance controller for ``problem``.

    Parameters
    ----------
    problem
        The design problem.
    gamma
        H-infinity bound of the robustification, ``"optimal"``, or ``None``
        for ``problem.gamma``.
    gamma_margin
        With ``"optimal"``: design at ``(1 + gamma_margin) * gamma_opt``;
        ``None`` for the default of :func:`admittance.robust.robust_design`.
    feedforward_method
        Method of :func:`admittance.feedforward.feedforward_design`.
    progress
        Called with the name of each step as it starts (the CLI shows it on a terminal).

    Returns
    -------
    Design

    Raises
    ------
    AssumptionError
        If an assumption fails (named in the message).
    InfeasibleError
        If passivity cannot be reached, or ``gamma`` is below the optimum.
    RiccatiError, VerificationError
        If a numerical step fails its checks.

    Examples
    --------
    >>> from admittance.examples import paper
    >>> d = design(paper())
    >>> d.admittance_passivity.passive, d.robust.hinf_z1w1 < 11
    (True, True)
    """
    from .analysis import passivity
    from .closedloop import nominal_maps
    from .feedforward import feedforward_design
    from .resources import check_fits
    from .robust import robust_design
    from .verification import check_theorem2

    check_fits(problem.plant.n, problem.description or "the design")
    timings: dict[str, float] = {}
    step = progress or (lambda name: None)
    t0 = time.perf_counter()
    step("assumption checks")
    checks = check_assumptions(problem)
    t1 = time.perf_counter()
    timings["assumptions"] = t1 - t0
    step("nominal H2 gains (13)")
    nominal = h2_design(problem)
    t2 = time.perf_counter()
    timings["nominal"] = t2 - t1
    step("feed-forward gains (14)")
    ff = feedforward_design(problem, nominal.F, method=feedforward_method)
    t3 = time.perf_counter()
    timings["feedforward"] = t3 - t2
    kwargs = {} if gamma_margin is None else {"gamma_margin": gamma_margin}
    step("robustification Q (Theorem 1)")
    rob = robust_design(problem, nominal, gamma, **kwargs)
    t4 = time.perf_counter()
    timings["robust"] = t4 - t3
    step("controller (11) and Theorem 2 checks")
    gains = Gains(nominal.F, nominal.L, ff.Fd, ff.Fw2, rob.Q)
    K, K0 = gains.controller(problem), gains.without_q().controller(problem)
    # The steps' own results are reused: the controllers just built, ||T_z1w2||_inf and the exact
    # passivity test of T_z2w2 from the feed-forward design (the same maps (15), the same gains).
    report = check_theorem2(problem, nominal, ff.Fd, ff.Fw2, rob, controllers=(K, K0), hinf_z1w2=ff.hinf_z1w2)
    step("exact passivity of the admittance T_z2w2")
    _, T = nominal_maps(problem, nominal.F, ff.Fd, ff.Fw2)
    pas = ff.admittance_passivity if ff.admittance_passivity is not None else passivity(T)
    t5 = time.perf_counter()
    timings["controller_and_checks"] = t5 - t4
    timings["total"] = t5 - t0
    return Design(
        problem=problem, checks=checks, nominal=nominal, feedforward=ff, robust=rob, controller=K,
        nominal_controller=K0, theorem2=report, admittance=T, admittance_passivity=pas, timings=timings,
        gamma_requested=problem.gamma if gamma is None else gamma,
        gamma_margin=DEFAULT_GAMMA_MARGIN if gamma_margin is None else float(gamma_margin),
    )
