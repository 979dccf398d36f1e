"""Hand-over: the controller a robot runs, as JSON and as C99 code.

* :mod:`~admittance.export.rate` — the feed-forward re-chosen so that the sampled
  loop is passive at the deployment rate (or a refusal naming the lowest workable rate);
* :mod:`~admittance.export.deployed` — :func:`deploy`: the sampled controller
  (:func:`admittance.controller.sampled_controller`) with names, units, limits,
  certificates and hashes;
* :mod:`~admittance.export.runtime` — the run-time guard (passivity observer and
  controller, period check, torque-rate limit, saturation, bumpless start, status word)
  and :class:`~admittance.export.runtime.Runtime`, the Python model of the C step;
* :mod:`~admittance.export.simulated` — :func:`simulation_controllers`: the deployed controller
  in ``admittance simulate`` and the report (the simulated controller is the exported one);
* :mod:`~admittance.export.json`, :mod:`~admittance.export.c` — the two file formats;
* :func:`with_envelope` — the deployed loop certified with a declared environment and deployment
  (:mod:`admittance.envelope`);
* :func:`export` — all of it, written atomically to a directory.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

from ..exceptions import InvalidInputError
from .c import HEADER, SOURCE, header_example, render_c
from .deployed import (
    PRECISIONS,
    DeployedController,
    FloatDeviation,
    deploy,
    environment_units,
    problem_hash,
    scenario_inputs,
    wiring,
)
from .json import JSON_FILE, controller_dict, render_json
from .native import NativeRuntime, find_compiler, runtime_for
from .rate import RateDesign, RateInfeasibleError, lowest_workable_rate, rate_aware_design
from .runtime import GuardSettings, Runtime, RuntimeRun, status_names
from .simulated import SimulationControllers, controller_info, simulation_controllers

if TYPE_CHECKING:  # pragma: no cover
    from ..envelope import Deployment, EnvironmentBox
    from ..simulation import Scenario
    from ..synthesis import Design

__all__ = [
    "export", "export_controller", "ExportResult", "FORMATS", "PRECISIONS", "deploy", "DeployedController", "FloatDeviation",
    "problem_hash", "scenario_inputs", "write_files", "render_c", "render_json", "controller_dict", "RateDesign",
    "RateInfeasibleError", "rate_aware_design", "lowest_workable_rate", "HEADER", "SOURCE", "JSON_FILE",
    "GuardSettings", "Runtime", "RuntimeRun", "status_names", "header_example", "wiring", "with_envelope",
    "environment_units", "NativeRuntime", "runtime_for", "find_compiler",
    "SimulationControllers", "simulation_controllers", "controller_info",
]

#: Accepted output formats.
FORMATS = ("c", "json")


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export` wrote.

    Attributes
    ----------
    controller
        The deployed controller.
    files
        The files written, in order.
    """

    controller: DeployedController
    files: list[Path]


def write_files(out: Path, files: dict[str, str]) -> list[Path]:
    """Write ``files`` (name -> text) into ``out``: all of them or none (:func:`admittance.output.staged_directory`).

    Parameters
    ----------
    out
        Target directory (created if missing).
    files
        File name -> contents.

    Returns
    -------
    list of Path
        The written paths.
    """
    from ..output import new_file_mode, prepare_directory, staged_directory

    out = prepare_directory(out, [])

    def writer(tmp: Path) -> list[Path]:
        paths = []
        for name, text in files.items():
            p = tmp / name
            p.write_text(text, encoding="utf-8")
            os.chmod(p, new_file_mode())  # mkdtemp's folder is private; the files get the usual mode
            paths.append(p)
        return paths

    return staged_directory(Path(out), writer)


def export(
    design: "Design",
    rate: float,
    out: str | os.PathLike[str],
    *,
    format: str = "c",
    precision: str = "double",
    u_max: float | Sequence[float] | None = None,
    u_min: float | Sequence[float] | None = None,
    scenario: "Scenario | None" = None,
    guard: GuardSettings | None = None,
    environment: "EnvironmentBox | None" = None,
    deployment: "Deployment | None" = None,
    max_cells: int | None = None,
) -> ExportResult:
    """Export the controller for deployment at ``rate`` Hz into the directory ``out``.

    Parameters
    ----------
    design
        A continuous design (:func:`admittance.design`).
    rate
        Sampling rate of the robot's loop [Hz].
    out
        Output directory.
    format
        ``"c"`` (``admittance_controller.h`` and ``.c``) or ``"json"``
        (``admittance_controller.json``).
    precision
        ``"double"`` or ``"float"`` (C only).
    u_max, u_min
        Optional saturation of ``u``.
    scenario
        Scenario for the single-precision measurement (Section IV's by default).
    guard
        The run-time guard's limits (the config's ``[guard]`` table; defaults: no
        saturation or rate limit, period tolerance 0.5).
    environment, deployment
        The declared environment box and deployment (delay, force filter; its rate must be
        ``rate``). When either is given, the deployed loop is certified with them
        (:func:`admittance.envelope.certify_envelope`; a missing box is the robot alone, a missing
        deployment ``Deployment(rate)``) and the files state it (``certificates.envelope``, the
        header's comment); without them the files are exactly what they were.
    max_cells
        Cells each box certification may evaluate (default
        :data:`admittance.envelope.certificate.DEFAULT_MAX_CELLS`).

    Returns
    -------
    ExportResult

    Raises
    ------
    InvalidInputError
        Bad rate, format, precision or limits; an unwritable directory.
    RateInfeasibleError
        No feed-forward makes the sampled loop passive at ``rate`` (``exc.lowest`` names the
        lowest workable rate).
    """
    if format not in FORMATS:
        raise InvalidInputError(f"format must be one of {FORMATS}; found {format!r}")
    if precision not in PRECISIONS:
        raise InvalidInputError(f"precision must be one of {PRECISIONS}; found {precision!r}")
    if format == "json" and precision != "double":
        raise InvalidInputError("precision applies to the C code only; the JSON file holds doubles")
    dep = deploy(design, rate, u_max=u_max, u_min=u_min, scenario=scenario, measure_float=precision == "float",
                 guard=guard)
    if environment is not None or deployment is not None:
        dep = with_envelope(dep, environment, deployment, max_cells)
    files = render_c(dep, precision) if format == "c" else render_json(dep)
    return ExportResult(dep, write_files(Path(out), files))


def with_envelope(controller: DeployedController, environment: "EnvironmentBox | None" = None,
                  deployment: "Deployment | None" = None, max_cells: int | None = None) -> DeployedController:
    """``controller`` with the certificate of its deployed loop (:func:`admittance.envelope.certify_envelope`).

    Parameters
    ----------
    controller
        The deployed controller (:func:`deploy`).
    environment
        The environment box (``None``: nothing on the ports).
    deployment
        Delay, force filter and hold at the controller's rate (``None``: none, zero-order hold).
    max_cells
        Cells each box certification may evaluate (``None``: the default).

    Returns
    -------
    DeployedController
        With ``envelope`` set.

    Raises
    ------
    InvalidInputError
        A deployment at another rate than the controller's; a box with the wrong number of ports.
    """
    from dataclasses import replace

    from .._lti import SS
    from ..envelope import Deployment, EnvironmentBox, certify_envelope
    from ..envelope.certificate import DEFAULT_MAX_CELLS

    K = controller
    problem = K.rate_design.design.problem
    dep = deployment if deployment is not None else Deployment(K.rate)
    if abs(dep.rate - K.rate) > 1e-12 * K.rate:
        raise InvalidInputError(f"the deployment runs at {dep.rate:g} Hz; the controller is exported at {K.rate:g} Hz")
    box = environment if environment is not None else EnvironmentBox.uniform(problem.plant.q2)
    cert = certify_envelope(problem, SS(K.A, K.B, K.C, K.D), dep, box, held=K.rate_design.sampled,
                            max_cells=DEFAULT_MAX_CELLS if max_cells is None else max_cells)
    return replace(K, envelope=cert)


#: The entry point under its package-level name, :func:`admittance.export_controller` (``export`` is the CLI's).
export_controller = export
