"""admittance: robust admittance control with complementary passivity.

Implements Xu, Chen, Tan and Zou, *Robust Admittance Control with
Complementary Passivity*. The package reads as the method, in order:

* :mod:`~admittance.problem` — the generalized plant (6), (9), (10) and the
  desired admittance (7), with builders from physical parameters;
* :mod:`~admittance.assumptions` — Assumptions 1-3, ``R1 > 0``, ``R3 > 0``;
* :mod:`~admittance.riccati` — verified Riccati solutions;
* :mod:`~admittance.nominal` — the H2 gains ``(F, L)`` of (13);
* :mod:`~admittance.feedforward` — the passivity-constrained gains ``(F_d, F_w2)`` of (14)
  (a subpackage: lifted realization, KYP LMI, sampled blocks, certificate, restoration);
* :mod:`~admittance.freedrive` — free-drive desired models (Remark 1: ``Ad`` with eigenvalues at 0);
* :mod:`~admittance.robust` — the robustification ``Q`` of Theorem 1 and ``gamma_opt``;
* :mod:`~admittance.controller` — the complete controller (11), continuous and sampled;
* :mod:`~admittance.verification` — Theorem 2, measured;
* :mod:`~admittance.analysis` — exact H2/H-infinity norms and passivity tests;
* :mod:`~admittance.closedloop` — the closed-loop maps (15) and the interconnection;
* :mod:`~admittance.synthesis` — the whole design, :func:`design`;
* :mod:`~admittance.simulation`, :mod:`~admittance.baselines`, :mod:`~admittance.sampled`,
  :mod:`~admittance.plots` — Section IV in the time domain, Fig. 1's controllers,
  sampled-data passivity, Fig. 6 and 7;
* :mod:`~admittance.taskspace`, :mod:`~admittance.robots` — Cartesian admittance at a frame;
  robots from URDF through pinocchio (the ``robots`` extra), validated on the nonlinear robot;
* :mod:`~admittance.export`, :mod:`~admittance.report` — the hand-over: the controller a robot
  runs (sampled, passive at its rate; JSON and C99) and the HTML design report;
* :mod:`~admittance.config`, :mod:`~admittance.cli` — the TOML format and the command line (one module
  per command), over :mod:`~admittance.frontend`, the layer its add-ons share (console, JSON, outputs).

The layers every step uses: :mod:`admittance._lti` (state-space data, frequency
response, the stability rule, interconnection, discretization),
:mod:`~admittance.tolerances` (every tolerance, with its reason),
:mod:`~admittance.defaults` (user-facing defaults), :mod:`~admittance.validation`
and :mod:`~admittance.limits` (input checks and accepted ranges),
:mod:`~admittance.exceptions` (errors by kind).

The entry points are importable from the package itself (``from admittance
import design, h2_design, feedforward_design, robust_design, check_theorem2,
joints_problem, hinf_norm, passivity``, ...; see ``__all__``, which ``dir(admittance)``
lists exactly); they are loaded on first use. The hand-over and the add-ons are there
too, loaded on first use as well (those marked need an extra only when they run):
``export_controller`` and ``deploy`` (:mod:`admittance.export`), ``report`` (the
module :mod:`admittance.report`; ``report`` extra), ``run_sweep``
(:mod:`admittance.sweep`; ``distributed`` extra for a Dask cluster) and
``urdf_problem`` (:mod:`admittance.robots`; ``robots`` extra).
:class:`StateSpaceData` is the type of the realizations the package returns
(``Design.controller``, ``Design.admittance``).
"""

__version__ = "0.1.0"

# Errors, by kind.
from . import examples
from .builders import joint_problem, joints_problem, problem_from_statespace, state_space_problem
from .exceptions import (
    AdmittanceError,
    AssumptionError,
    ConfigError,
    InfeasibleError,
    InvalidInputError,
    MissingExtraError,
    NumericalError,
    OutputError,
    RiccatiError,
    UndecidedStabilityError,
    UnstableSystemError,
    VerificationError,
)

# Problem model (6), (7), (9), (10) and its builders from physical parameters.
from .problem import AdmittanceProblem, DesiredAdmittance, GeneralizedPlant

# The method's entry points, in the paper's order, imported on first use: they pull in SciPy and the
# solvers, which ``import admittance`` and the CLI's ``--help`` do not need. Name -> defining module.
_LAZY = {
    # State-space data: the type of the realizations the package returns.
    "StateSpaceData": "_lti",
    # Assumptions 1-3 and the nominal H2 gains (13).
    "check_assumptions": "assumptions",
    "h2_design": "nominal",
    "NominalDesign": "nominal",
    # The feed-forward gains (14).
    "feedforward_design": "feedforward",
    "FeedforwardDesign": "feedforward",
    # Theorem 1: the robustification Q and gamma_opt.
    "robust_design": "robust",
    "gamma_optimal": "robust",
    "RobustDesign": "robust",
    # The controller (11), continuous and sampled.
    "assemble_controller": "controller",
    "sampled_controller": "controller",
    # The closed-loop maps (15) and the interconnection.
    "nominal_maps": "closedloop",
    "closed_loop": "closedloop",
    # Theorem 2, measured.
    "check_theorem2": "verification",
    "Theorem2Report": "verification",
    # The whole design.
    "design": "synthesis",
    "Design": "synthesis",
    # Exact norms and the passivity test.
    "hinf_norm": "analysis",
    "h2_norm": "analysis",
    "passivity": "analysis",
    "PassivityResult": "analysis",
    # Section IV in the time domain; sampled-data passivity.
    "simulate": "simulation",
    "Scenario": "simulation",
    "sampled_passivity": "sampled",
    # Configuration files.
    "load_config": "config",
    # The hand-over: the controller a robot runs, and the design report (a module; Jinja2 when rendered).
    "export_controller": "export",
    "deploy": "export",
    "report": None,
    # Add-ons: robustness sweeps (Dask for a cluster) and robots from URDF (pinocchio).
    "run_sweep": "sweep",
    "urdf_problem": "robots.problem",
}

__all__ = [
    "__version__",
    # Errors.
    "AdmittanceError", "InvalidInputError", "ConfigError", "AssumptionError", "UnstableSystemError",
    "InfeasibleError", "NumericalError", "RiccatiError", "UndecidedStabilityError", "VerificationError", "MissingExtraError", "OutputError",
    # The problem and its builders.
    "GeneralizedPlant", "DesiredAdmittance", "AdmittanceProblem",
    "joint_problem", "joints_problem", "state_space_problem", "problem_from_statespace",
    "examples",
    *_LAZY,
]


def __getattr__(name: str) -> object:
    if name not in _LAZY:
        raise AttributeError(f"module 'admittance' has no attribute {name!r}")
    import importlib

    module = _LAZY[name]
    if module is None:  # a subpackage: importing it binds it here
        value: object = importlib.import_module(f".{name}", __name__)
    else:
        value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    """The public names, exactly ``__all__`` (the modules' internals stay out)."""
    return sorted(__all__)
