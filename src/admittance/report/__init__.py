"""The design report: one self-contained HTML file a person reads and signs off.

:func:`build_report` designs, deploys (:func:`admittance.export.deploy`) and simulates,
then renders ``templates/report.html.j2`` (Jinja2, the ``report`` extra) into one HTML
file: the problem, the assumption checks, the design table, every certificate and
tolerance, Theorem 2, passivity (plot and indices), the simulation metrics with
Fig. 6 and Fig. 7, the sampled-data passivity at the deployment rate and the lowest
passive rate, and the hashes of the export. Figures are matplotlib SVG inlined in the
page, the CSS is inline, and nothing refers to the network or needs JavaScript.
"""

from __future__ import annotations

import datetime as _dt
import importlib
import inspect
import math
import re
import tempfile
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import InfeasibleError, MissingExtraError

if TYPE_CHECKING:  # pragma: no cover
    from ..config import DesignConfig
    from ..envelope import Deployment, EnvironmentBox
    from ..export import DeployedController
    from ..linear_simulation import LinearSimulationResult
    from ..robots.simulate import RobotSimulation
    from ..simulation import SimulationResult
    from ..synthesis import Design

__all__ = ["Report", "build_report", "render_report", "write_report", "tolerances", "TEMPLATE"]

#: The page template, shipped in ``admittance/report/templates``.
TEMPLATE = "report.html.j2"

#: Modules whose documented constants (``#:`` comments) are listed as the report's tolerances.
# Every tolerance of the design lives in admittance.tolerances (each with its reason); the modules that still
# define their own are listed after it.
_TOLERANCE_MODULES = ("admittance.tolerances", "admittance.export.rate", "admittance.freedrive")


@dataclass(frozen=True)
class Report:
    """Everything the report shows.

    Attributes
    ----------
    config
        The configuration the design came from.
    continuous
        The continuous design (:func:`admittance.design`).
    deployed
        The controller deployed at the report's rate (its ``rate_design.design`` is the
        design the rest of the report describes).
    simulation
        Section IV with the deployed controller and the baselines (a mechanical joint model).
    lowest_passive_rate
        Lowest rate [Hz] at which the continuous design's sampled loop is passive, or ``None``.
    html
        The rendered page.
    robot_simulation
        The nonlinear robot simulation (a URDF robot), with the deployed controller.
    linear_simulation
        The linear simulation of a raw state-space model (interaction force only).
    """

    config: "DesignConfig"
    continuous: "Design"
    deployed: "DeployedController"
    simulation: "SimulationResult | None"
    lowest_passive_rate: float | None
    html: str
    robot_simulation: "RobotSimulation | None" = None
    linear_simulation: "LinearSimulationResult | None" = None


def tolerances() -> list[dict[str, str]]:
    """Every documented numerical tolerance of the package: module, name, value and its one-line why.

    Returns
    -------
    list of dict
        ``{"module", "name", "value", "why"}``, read from the ``#:`` comments above the constants.
    """
    rows: list[dict[str, str]] = []
    seen: set[tuple[str, str]] = set()
    for modname in _TOLERANCE_MODULES:
        try:
            mod = importlib.import_module(modname)
        except ImportError:
            continue
        try:
            lines = inspect.getsource(mod).splitlines()
        except (OSError, TypeError):
            continue
        doc: list[str] = []
        for line in lines:
            s = line.strip()
            if s.startswith("#:"):
                doc.append(s[2:].strip())
                continue
            m = re.match(r"^([A-Z][A-Z0-9_]*)\s*(?::[^=]+)?=\s*(.+)$", line)
            if m and doc:
                name = m.group(1)
                value = getattr(mod, name, None)
                numbers = value if isinstance(value, tuple) else (value,)
                if (numbers and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in numbers)
                        and (modname, name) not in seen):
                    seen.add((modname, name))
                    text = ", ".join(f"{v:g}" for v in numbers)
                    rows.append({"module": modname, "name": name, "value": text, "why": " ".join(doc)})
            doc = []
    return rows


def _template() -> tuple[Any, Any]:
    """The compiled page template and the ``Markup`` type (Jinja2 is the ``report`` extra)."""
    try:
        import jinja2
        from markupsafe import Markup
    except ImportError:
        raise MissingExtraError(
            "the HTML report needs Jinja2, the 'report' extra: pip install 'admittance[report]'") from None
    text = resources.files("admittance.report").joinpath("templates", TEMPLATE).read_text(encoding="utf-8")
    env = jinja2.Environment(autoescape=True, undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    env.filters["num"] = _num
    env.filters["freq"] = _freq
    env.filters["mat"] = _mat
    return env.from_string(text), Markup


def _num(x: Any, digits: int = 6) -> str:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    if math.isnan(v):
        return "nan"
    if math.isinf(v):
        return "∞" if v > 0 else "−∞"
    return f"{v:.{digits}g}"


def _freq(w: Any) -> str:
    v = float(w)
    return "∞" if math.isinf(v) else f"{v:.4g} rad/s"


def _mat(M: Any, digits: int = 5) -> list[list[str]]:
    A = np.atleast_2d(np.asarray(M, dtype=float))
    return [[f"{v:.{digits}g}" for v in row] for row in A]


def _svg(path: Path) -> str:
    """The ``<svg>`` element of a matplotlib SVG file (no XML prolog or DOCTYPE, which refers to a URL)."""
    text = path.read_text(encoding="utf-8")
    start = text.index("<svg")
    svg = text[start:]
    # A fixed size in pt would overflow narrow screens: let CSS size it, keeping the viewBox.
    svg = re.sub(r'<svg([^>]*?)\swidth="[^"]*"\s+height="[^"]*"', r'<svg\1', svg, count=1)
    return svg


def _figures(design: "Design", sim: "SimulationResult | None", robot_sim: "RobotSimulation | None",
             directory: Path) -> dict[str, str]:
    from .._lti import SS
    from ..export.deployed import port_channels
    from ..plots import plot_bode, plot_passivity, plot_robot_motion, plot_time_response

    Dm = design.problem.desired
    q2 = design.problem.plant.q2
    desired = SS(Dm.Ad, Dm.Bd, Dm.Cd, np.zeros((q2, q2)))
    names, unit = port_channels(design.problem)
    figs = {"passivity": plot_passivity(design.admittance, design.admittance_passivity, directory, unit=unit),
            "fig7": plot_bode(design.admittance, desired, directory, channels=names, unit=unit)}
    if sim is not None:
        figs["fig6"] = plot_time_response(sim, directory)
    if robot_sim is not None:
        figs["robot_motion"] = plot_robot_motion(robot_sim, directory)
    return {k: _svg(next(p for p in v if p.suffix == ".svg")) for k, v in figs.items()}


def _robot(problem: Any) -> dict[str, Any] | None:
    """The robot section: pose, ``g(q0)``, joints and their units, frame, axes, effort limits (``None``: no robot)."""
    from ..export.deployed import wiring

    setup = problem.metadata.get("robot")
    if setup is None:
        return None
    w = wiring(problem)
    lin = setup.linearization
    return {"joints": w["joints"], "units": [s_["unit"] for s_ in w["u"]], "pose": w["q0"], "g_q0": w["g_q0"],
            "pose_units": [s_["unit"] for s_ in w["y"]], "effort_limit": np.asarray(lin.effort_limit, float).tolist(),
            "frame": w["frame"], "axes": w["axes"], "wrench_axes": w["wrench_axes"], "source": str(setup.robot.source),
            "w2": w["w2"], "port": w["port"]}


_RST_ROLE = re.compile(r":(?:func|data|class|meth|mod|attr|exc):`~?([^`]+)`")
_RST_CODE = re.compile(r"``([^`]+)``")


def _rst(text: str) -> str:
    """A tolerance's reStructuredText comment as HTML: ``code`` in ``<code>``, a role by its last name, escaped."""
    from markupsafe import escape

    out = str(escape(text))
    out = _RST_ROLE.sub(lambda m: f"<code>{m.group(1).split('.')[-1]}</code>", out)
    return _RST_CODE.sub(lambda m: f"<code>{m.group(1)}</code>", out)


def _numeric(mech: dict[str, Any] | None) -> dict[str, Any] | None:
    """The numeric matrices of a mechanical model (skipping labels such as the model name)."""
    if mech is None:
        return None
    out = {}
    for k, v in mech.items():
        try:
            out[k] = np.atleast_2d(np.asarray(v, dtype=float))
        except (TypeError, ValueError):
            continue
    return out


def build_report(config: "DesignConfig", *, rate: float | None = None, design: "Design | None" = None,
                 environment: "EnvironmentBox | None" = None, deployment: "Deployment | None" = None) -> Report:
    """Design, deploy at ``rate`` and simulate ``config``, and render the HTML report.

    Parameters
    ----------
    config
        A loaded configuration (:func:`admittance.config.load_config`).
    rate
        Deployment rate [Hz]; the scenario's rate by default.
    design
        A design of ``config.problem`` already computed (designed here if omitted).
    environment, deployment
        A declared environment box and deployment (delay, filter; at ``rate``): the report then shows
        the deployed loop's certificate (:func:`admittance.export.with_envelope`); without them, no
        such section.

    Returns
    -------
    Report

    Raises
    ------
    MissingExtraError
        Jinja2 (the ``report`` extra) is not installed.
    RateInfeasibleError
        No feed-forward makes the sampled loop passive at ``rate``.
    """
    from .. import __version__
    from ..baselines import force_feedforward_controller, pd_position_controller
    from ..export import deploy
    from ..sampled import lowest_passive_rate
    from ..simulation import simulate
    from ..synthesis import design as run_design

    template, Markup = _template()
    sc = config.scenario if rate is None else replace(config.scenario, rate=float(rate))
    d0 = design or run_design(config.problem, gamma=config.problem.gamma, gamma_margin=config.gamma_margin)
    mech = config.problem.metadata.get("mechanics")
    dep = deploy(d0, sc.rate, scenario=sc, measure_float=mech is not None)
    if environment is not None or deployment is not None:
        from ..export import environment_units, with_envelope

        dep = with_envelope(dep, environment, deployment)
    units = environment_units(dep.wiring) if dep.envelope is not None else {}
    d = dep.rate_design.design
    try:
        lowest: float | None = lowest_passive_rate(d0.problem, d0.sampled_controller, start=sc.rate)
    except InfeasibleError:
        lowest = None
    # The deployed controller itself (its matrices, not a re-discretization) and its gains without Q.
    ctrls: dict[str, Any] = {"complementary": dep.sampled(), "nominal": d.sampled_controller(sc.rate, with_q=False)}
    sim = robot_sim = linear_sim = None
    robot = _robot(d.problem)
    if mech is not None:
        ctrls.update(pd_position=pd_position_controller(d.problem), force_feedforward=force_feedforward_controller(d.problem))
        sim = simulate(d.problem, ctrls, sc)
    elif robot is not None:
        from ..robots.simulate import simulate_robot

        robot_sim = simulate_robot(d.problem, ctrls, replace(config.scenario, rate=sc.rate))
    else:
        from ..linear_simulation import simulate_linear

        linear_sim = simulate_linear(d.problem, ctrls, sc)
    with tempfile.TemporaryDirectory(prefix="admittance-report-") as tmp:
        svgs = {k: Markup(v) for k, v in _figures(d, sim, robot_sim, Path(tmp)).items()}
    from ..export import controller_dict
    from ..export.rate import change_text

    cert = dep.certificates()
    pas = d.admittance_passivity
    N, FF, R = d.nominal, d.feedforward, d.robust
    riccati = {N.control.equation: N.control.residual, N.filter.equation: N.filter.residual, **R.residuals}
    ctx = dict(
        version=__version__, generated=_dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        source=config.source, problem=d.problem, plant=d.problem.plant.matrices(), desired=d.problem.desired.matrices(),
        mechanics=_numeric(mech), checks=d.checks, d=d, d0=d0, N=N, FF=FF, R=R, pas=pas,
        pas_verdict=pas.verdict,
        riccati=riccati, theorem2=d.theorem2, theorem2_rows=d.theorem2.as_dict(), cert=cert,
        sampled=dep.rate_design.sampled, rate_design=dep.rate_design,
        sampled_verdict=dep.rate_design.sampled.verdict,
        lowest=lowest, sim=sim, scenario=sc.to_dict(), svgs=svgs, dep=dep, export=controller_dict(dep),
        tolerances=[dict(t, why=Markup(_rst(t["why"]))) for t in tolerances()], timings=d0.timings,
        robot=robot, robot_sim=robot_sim, linear_sim=linear_sim,
        C1d=d.problem.C1d if d.problem.desired.Ad.shape[0] != d.problem.plant.n
        or not np.array_equal(d.problem.C1d, d.problem.plant.C1) else None,
        hinf_change=change_text(d0.feedforward.hinf_z1w2, FF.hinf_z1w2, 10),
        envelope_header=dep.envelope.header(units) if dep.envelope is not None else [],
        envelope_rows=dep.envelope.rows(units) if dep.envelope is not None else [],
    )
    html = template.render(**ctx)
    return Report(config=config, continuous=d0, deployed=dep, simulation=sim, lowest_passive_rate=lowest, html=html,
                  robot_simulation=robot_sim, linear_simulation=linear_sim)


def render_report(report: Report) -> str:
    """The HTML text of ``report`` (already rendered by :func:`build_report`).

    Parameters
    ----------
    report
        A built report.

    Returns
    -------
    str
    """
    return report.html


def write_report(report: Report, path: str | Path) -> Path:
    """Write the report atomically (a temporary file and a rename; never a half-written page).

    Parameters
    ----------
    report
        A built report.
    path
        Target file.

    Returns
    -------
    Path
    """
    from ..output import write_atomic

    return write_atomic(path, report.html)
