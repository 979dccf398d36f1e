"""The layer every front end shares: console, JSON encoding, output directories, verdict wording, tables.

The command line (:mod:`admittance.cli`) and its add-ons (:mod:`admittance.robots.cli`,
:mod:`admittance.sweep.command`) import this module; it imports none of them (as every viewer of
pinocchio's ``visualize`` package imports ``base_visualizer.py``, and the base no viewer).

* :func:`console` — the ``rich`` console the tables are printed on;
* :func:`jsonable`, :func:`json_text` — the one JSON encoding of a report (non-finite numbers as
  the strings ``"inf"``, ``"-inf"``, ``"nan"``; NumPy scalars as Python numbers);
* :func:`prepare_out`, :func:`write_outputs`, :func:`remove_created`, :func:`clear_created` — output
  directories: created before any work, written all at once, removed again when the run fails;
* :func:`sampled_verdict` — the one wording of a sampled-data passivity verdict;
* :func:`format_matrix`, :func:`format_vector`, :func:`format_frequency` — numbers in the tables;
* :func:`load_config_or_example`, :func:`run_design`, :func:`scenario_changes` — a configuration
  and its design with the command-line overrides (``--example``, ``--gamma``, ``--duration``, ...).

Heavy modules (``rich``, the design pipeline, the configuration format) are imported where they are
used: importing this module stays cheap.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping, Optional

import numpy as np

if TYPE_CHECKING:
    from rich.console import Console

    from .config import DesignConfig
    from .envelope import EnvelopeDesign
    from .synthesis import Design

__all__ = ["console", "jsonable", "json_text", "SMALL_MATRIX", "format_matrix", "format_vector", "format_frequency",
           "sampled_verdict", "SAMPLED_ASSUMES", "prepare_out", "write_outputs", "remove_created", "clear_created",
           "load_config_or_example", "gamma_option", "run_design", "envelope_design", "scenario_changes"]


def console() -> Console:
    """The console the front ends print their tables on.

    Returns
    -------
    rich.console.Console
        As wide as the terminal; not a terminal (a pipe, a file): 120 columns, which keeps the
        tables unwrapped.
    """
    import shutil

    from rich.console import Console

    return Console(width=shutil.get_terminal_size((120, 24)).columns)


def jsonable(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by ``"inf"``, ``"-inf"`` or ``"nan"`` (JSON has no such numbers).

    Dictionaries, lists and tuples are converted entry by entry (tuples become lists); a NumPy scalar
    becomes the Python number it holds; anything else is returned as it is.

    Parameters
    ----------
    obj
        A report: nested dictionaries, lists and numbers.

    Returns
    -------
    Any
        The same structure, ready for ``json.dumps(..., allow_nan=False)``.
    """
    if isinstance(obj, float):
        if math.isfinite(obj):
            return obj
        return "nan" if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, dict):
        return {k: jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    return obj


def json_text(obj: Any) -> str:
    """The JSON text of a report as the front ends print and save it: :func:`jsonable`, indented by 2.

    Parameters
    ----------
    obj
        A report.

    Returns
    -------
    str
        Without a final newline.
    """
    return json.dumps(jsonable(obj), indent=2, allow_nan=False)


#: Largest matrix the human table prints entry by entry (rows, columns); larger ones are summarised.
SMALL_MATRIX = (4, 6)


def format_matrix(M: Any, digits: int = 4) -> str:
    """A matrix for a table: one bracketed line per row, or a one-line summary above :data:`SMALL_MATRIX`.

    Parameters
    ----------
    M
        The matrix (a vector is one row).
    digits
        Decimals of each entry.

    Returns
    -------
    str
    """
    M = np.atleast_2d(np.asarray(M, dtype=float))
    if M.shape[0] > SMALL_MATRIX[0] or M.shape[1] > SMALL_MATRIX[1]:
        i, j = np.unravel_index(np.argmax(np.abs(M)), M.shape)
        return (f"{M.shape[0]} x {M.shape[1]} matrix: norm {np.linalg.norm(M, 2):.4g}, "
                f"largest entry {M[i, j]:.4g} at [{i}, {j}] (whole in --json)")
    rows = ["[" + "  ".join(f"{v:.{digits}f}" for v in row) + "]" for row in M]
    return "\n".join(rows)


def format_vector(v: Any) -> str:
    """A vector on one line, four significant digits per entry: ``[1.5  -0.25]``.

    Parameters
    ----------
    v
        The entries.

    Returns
    -------
    str
    """
    return "[" + "  ".join(f"{x:.4g}" for x in v) + "]"


def format_frequency(w: float) -> str:
    """A frequency for a table: ``"12.5 rad/s"``, or ``"∞"``.

    Parameters
    ----------
    w
        Angular frequency [rad/s].

    Returns
    -------
    str
    """
    return "∞" if math.isinf(w) else f"{w:.4g} rad/s"


#: What the sampled-data passivity test of :func:`admittance.sampled.sampled_passivity` assumes, said with its verdict.
SAMPLED_ASSUMES = "zero-order hold on u, the force held over each sample, no computational delay"


def sampled_verdict(sampled: Mapping[str, Any]) -> str:
    """The one wording of a sampled-data verdict: "passive (margin ...)", "NOT passive (...)" or "unstable (...)".

    Parameters
    ----------
    sampled
        The ``sampled_data`` entry of a report: ``stable``, ``spectral_radius``, ``passive``,
        ``margin`` and ``verdict`` (the three-way wording of a stable loop).

    Returns
    -------
    str
    """
    if not sampled["stable"]:
        return f"unstable (spectral radius {sampled['spectral_radius']:.4g} >= 1)"
    verdict = sampled["verdict"] if sampled["passive"] else "NOT passive"
    return f"{verdict} (margin {sampled['margin']:.3g})"


#: Directories created by this run (:func:`prepare_out`), removed by :func:`remove_created` if left empty.
_CREATED: list[Path] = []


def prepare_out(out: str) -> Path:
    """Create the output directory, or fail with a clear message before any work is done.

    A directory created here is registered so that :func:`remove_created` (called by
    :func:`admittance.cli.main` when the command fails or is interrupted) removes it again if it
    is still empty: a failed run leaves nothing behind.

    Parameters
    ----------
    out
        The directory (``--out``; ``""`` is refused).

    Returns
    -------
    Path
    """
    from .output import prepare_directory

    return prepare_directory(out, _CREATED)


def write_outputs(out: Path, writer: Callable[[Path], list[Path]]) -> list[Path]:
    """Run ``writer(tmpdir)`` and move its files into ``out``: no partial set on failure.

    Parameters
    ----------
    out
        The output directory (from :func:`prepare_out`).
    writer
        Writes the files into the directory it is given and returns their paths.

    Returns
    -------
    list of Path
        The files, in ``out``.
    """
    from .output import staged_directory

    return staged_directory(out, writer)


def remove_created() -> None:
    """Remove the directories :func:`prepare_out` created in this run, if they are still empty."""
    from .output import remove_created as remove

    remove(_CREATED)


def clear_created() -> None:
    """Forget the directories created so far: a new command starts (they are its predecessor's results)."""
    _CREATED.clear()


def load_config_or_example(config: Optional[Path], example: Optional[str]) -> DesignConfig:
    """The configuration from a file (``CONFIG``), a named example (``--example``), or the paper's default.

    Parameters
    ----------
    config
        The problem file, or ``None``.
    example
        ``"paper"`` or ``"chain:N"`` (:func:`admittance.examples.by_name`), or ``None``.

    Returns
    -------
    DesignConfig

    Raises
    ------
    InvalidInputError
        Both are given, or either is invalid.
    """
    from dataclasses import replace

    from .config import load_config
    from .examples import by_name
    from .exceptions import InvalidInputError

    if example is None:
        return load_config(config)
    if config is not None:
        raise InvalidInputError("give a CONFIG file or --example, not both")
    return replace(load_config(None), problem=by_name(example), source=f"example {example}")


def gamma_option(value: Optional[str]) -> float | str | None:
    """The ``--gamma`` option: ``None``, ``"optimal"``, or a checked number.

    Parameters
    ----------
    value
        The option's text.

    Returns
    -------
    float, str or None
    """
    from .limits import check_gamma

    if value is None or value == "optimal":
        return value
    return check_gamma(value, "--gamma")


def run_design(cfg: DesignConfig, gamma: Optional[str] = None, gamma_margin: Optional[float] = None,
               method: Optional[str] = None, progress: Optional[Callable[[str], None]] = None,
               for_envelope: bool = True) -> Design:
    """The design of a configuration, with the command-line overrides (:func:`admittance.synthesis.design`).

    A design estimated to take more than a minute gets a note on stderr; one that does not fit in
    the memory available is refused before it starts (:func:`admittance.resources.check_fits`).

    Parameters
    ----------
    cfg
        The configuration.
    gamma
        ``--gamma``: a number or ``"optimal"`` (``None``: the configuration's).
    gamma_margin
        ``--gamma-margin`` (only with ``gamma = "optimal"``; ``None``: the configuration's).
    method
        ``--method`` of the feed-forward design (14) (``None``: the configuration's).
    progress
        Called with the name of each step as it starts.
    for_envelope
        With a declared envelope (``[environment]`` and ``[deployment]``), return the design made for it
        (:func:`envelope_design`); ``False``: the nominal design.

    Returns
    -------
    Design
    """
    from .exceptions import InvalidInputError
    from .limits import check_gamma_margin
    from .synthesis import design

    g = gamma_option(gamma)
    g = cfg.problem.gamma if g is None else g
    if gamma_margin is not None:
        check_gamma_margin(gamma_margin, "--gamma-margin")
        if g != "optimal":
            raise InvalidInputError(
                f"--gamma-margin applies only when gamma is \"optimal\" (here gamma = {g:g}); "
                "drop it, or pass --gamma optimal"
            )
    margin = cfg.gamma_margin if gamma_margin is None else gamma_margin
    from .resources import check_fits

    est = check_fits(cfg.problem.plant.n, cfg.problem.description or "the design")
    if est.seconds > 60:
        sys.stderr.write(f"note: {cfg.problem.plant.n} plant states: the design needs {est.describe()} "
                         "(estimated for a 2-core machine)\n")
    from .config import feedforward_method

    ff_method: Any = cfg.feedforward_method if method is None else feedforward_method(method, "--method")
    result = design(cfg.problem, gamma=g, gamma_margin=margin, feedforward_method=ff_method, progress=progress)
    if not for_envelope:
        return result
    made = envelope_design(cfg, result, progress)
    return result if made is None else made.design


def envelope_design(cfg: DesignConfig, result: Design,
                    progress: Optional[Callable[[str], None]] = None) -> EnvelopeDesign | None:
    """The design for the configuration's declared envelope (issue #23 item 3), or ``None`` without one.

    It needs both ``[environment]`` and ``[deployment]`` (``[uncertainty]`` adds its vertex plants):
    :func:`admittance.envelope.design_for_envelope` on top of ``result``. Every command that deploys the
    design (export, simulate, envelope, plot, report) runs this one, so they all use what ``design`` prints.

    Parameters
    ----------
    cfg
        The configuration.
    result
        Its nominal design (:func:`admittance.synthesis.design`).
    progress
        Called with the name of the step as it starts.

    Returns
    -------
    EnvelopeDesign or None

    Raises
    ------
    EnvelopeError
        If the box cannot be certified at the rate: the message names the largest envelope that can.
    """
    env = getattr(cfg, "envelope", None)
    if env is None or env.environment is None or env.deployment is None:
        if env is not None and env.environment is not None:
            sys.stderr.write("note: [environment] without [deployment]: the design is not made for the envelope "
                             "(give the rate in [deployment])\n")
        if env is not None and env.align_stiffness:
            sys.stderr.write("note: [uncertainty] align_stiffness acts on a design for the envelope (with "
                             "[environment] and [deployment]) or a design sweep with --envelope: this design "
                             "keeps Theorem 1's Q\n")
        return None
    if env.align_stiffness and env.uncertainty is None:
        sys.stderr.write("note: [uncertainty] align_stiffness without uncertainty ranges: one plant, nothing to "
                         "share; Theorem 1's Q is kept\n")
    from .envelope import design_for_envelope

    if progress is not None:
        progress(f"design for the envelope at {env.deployment.rate:g} Hz (every plant of the uncertainty, "
                 "the box verified)")
    uncertainty: Any = env.uncertainty
    members = None
    if uncertainty is not None and cfg.problem.metadata.get("urdf_build") is not None:
        # A URDF model: the declared ranges (a pose box among them) as the sweep builds them (one meaning).
        from .sweep.plant import PlantFamily
        from .sweep.schedule import MAX_POSE_CORNERS, declared_plants

        fam = PlantFamily(cfg.problem)
        declared = uncertainty
        uncertainty, members = declared_plants(fam, declared)
        if len(declared.corners(list(fam.pose))) > MAX_POSE_CORNERS:
            sys.stderr.write(f"note: the declared box has more than {MAX_POSE_CORNERS} corners: they are not "
                             "certified, only the program's plants (each joint at either end)\n")
        if progress is not None:
            progress(f"{len(uncertainty)} plants of the declared uncertainty in the program, {len(members)} more "
                     "certified (the box's corners)")
    return design_for_envelope(cfg.problem, env.environment, env.deployment, uncertainty,
                               index=env.passivity_index, nominal=result, align_stiffness=env.align_stiffness,
                               members=members, progress=progress)


def scenario_changes(duration: Optional[float], rate: Optional[float], noise: Optional[float]) -> dict[str, float]:
    """The validated command-line overrides of the scenario (``--duration``, ``--rate``, ``--noise``).

    Parameters
    ----------
    duration
        Simulated time [s], or ``None``.
    rate
        Controller sampling rate [Hz], or ``None``.
    noise
        Angle-sensor noise standard deviation [rad], or ``None``.

    Returns
    -------
    dict
        The given ones, for ``dataclasses.replace(scenario, **changes)``.

    Raises
    ------
    InvalidInputError
        A duration or rate that is not a positive number, a negative noise.
    """
    from .exceptions import InvalidInputError

    changes = {}
    for name, value in (("duration", duration), ("rate", rate)):
        if value is not None:
            if not (math.isfinite(value) and value > 0):
                raise InvalidInputError(f"--{name} must be a positive number; found {value!r}")
            changes[name] = value
    if noise is not None:
        if not (math.isfinite(noise) and noise >= 0):
            raise InvalidInputError(f"--noise must be a number >= 0; found {noise!r}")
        changes["noise"] = noise
    return changes
