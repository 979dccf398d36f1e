"""``admittance envelope``: the deployed loop with a person or a contact on the port, each verdict with what it assumes.

The design is deployed at the rate as ``admittance export`` deploys it (:func:`admittance.export.deploy`),
and :func:`admittance.envelope.certify_envelope` decides, on that controller: coupled stability over
the declared environment box (and, when it fails, the largest limb inertia and contact stiffness
certified), passivity of the sampled robot's physical port, and the held-force sampled passivity the
export prints. ``--out DIR`` writes the Z-width map (``zwidth.png``, ``zwidth.svg``).

:func:`envelope_from_options` is the one place where the command-line options (here and in
``admittance export``) become an :class:`~admittance.envelope.EnvironmentBox` and a
:class:`~admittance.envelope.Deployment`, over a declared pair (a configuration's tables) that the
options override.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, Any, Optional

import typer

from ..defaults import DEFAULT_MAX_CELLS
from ..frontend import (
    console,
    envelope_design,
    json_text,
    load_config_or_example,
    prepare_out,
    run_design,
    write_outputs,
)
from .options import (
    ConfigArg,
    DampingOpt,
    DelayOpt,
    ExampleOpt,
    FilterCutoffOpt,
    FilterOrderOpt,
    MassOpt,
    StiffnessOpt,
)

if TYPE_CHECKING:
    from pathlib import Path

    from ..config import DesignConfig
    from ..envelope import Deployment, EnvelopeCertificate, EnvironmentBox, ZWidthMap
    from ..problem import AdmittanceProblem

__all__ = ["EnvelopeOptions", "envelope_from_options", "config_envelope", "parse_ranges", "port_units", "envelope", "write_zwidth",
           "write_zwidth_comparison"]

#: Files of the Z-width figure in ``--out``.
ZWIDTH_STEM = "zwidth"


@dataclass(frozen=True)
class EnvelopeOptions:
    """The environment box and the deployment of a run.

    Attributes
    ----------
    box
        The environment box, or ``None`` when neither an option nor a declared box gives one.
    deployment
        Rate, delay, filter and hold.
    given
        Whether any envelope option or declared table was given (the export certifies the envelope
        only then).
    """

    box: EnvironmentBox | None
    deployment: Deployment
    given: bool


def parse_ranges(option: str, text: str, ports: int) -> tuple[tuple[float, float], ...]:
    """``LO:HI`` (every port), ``LO:HI,LO:HI,...`` (one per port) or ``X`` (exactly ``X``) as one range per port.

    Parameters
    ----------
    option
        The option's name, for messages (``"--mass"``).
    text
        Its value.
    ports
        Number of interaction ports.

    Returns
    -------
    tuple of (float, float)
        Not yet checked for ``0 <= LO <= HI`` (:class:`~admittance.envelope.EnvironmentBox` does that).

    Raises
    ------
    InvalidInputError
        Text that is not a range, or one range per port with the wrong number of ports.
    """
    from ..exceptions import InvalidInputError

    parts = [p.strip() for p in text.split(",")]
    out = []
    for p in parts:
        ends = p.split(":")
        try:
            if len(ends) == 1:
                lo = hi = float(ends[0])
            elif len(ends) == 2:
                lo, hi = float(ends[0]), float(ends[1])
            else:
                raise ValueError(p)
        except ValueError:
            raise InvalidInputError(f"{option} must be LO:HI (or LO:HI,LO:HI,... one per port); found {text!r}") from None
        out.append((lo, hi))
    if len(out) == 1:
        out = out * ports
    elif len(out) != ports:
        raise InvalidInputError(f"{option} gives {len(out)} ranges; the problem has {ports} interaction port(s): "
                                "give one range for every port, or one per port")
    return tuple(out)


def config_envelope(cfg: "DesignConfig", *, rate: float | None, delay: int | None, filter_cutoff: float | None,
                    filter_order: int | None, mass: str | None, damping: str | None,
                    stiffness: str | None) -> EnvelopeOptions:
    """The envelope options of a command over the configuration's declared tables (:func:`envelope_from_options`).

    The ports are the problem's, the default rate the scenario's, and the declared box and deployment
    the configuration's ``[environment]`` and ``[deployment]`` tables (``DesignConfig.envelope``).

    Parameters
    ----------
    cfg
        The loaded configuration.
    rate, delay, filter_cutoff, filter_order, mass, damping, stiffness
        The command's options (``None``: not given), as :func:`envelope_from_options` takes them.

    Returns
    -------
    EnvelopeOptions
    """
    env = getattr(cfg, "envelope", None)
    declared = (None, None) if env is None else (env.environment, env.deployment)
    return envelope_from_options(cfg.problem.plant.q2, rate=rate, delay=delay, filter_cutoff=filter_cutoff,
                                 filter_order=filter_order, mass=mass, damping=damping, stiffness=stiffness,
                                 default_rate=getattr(cfg.scenario, "rate", None), declared=declared)


def envelope_from_options(
    ports: int,
    *,
    rate: float | None = None,
    delay: int | None = None,
    filter_cutoff: float | None = None,
    filter_order: int | None = None,
    mass: str | None = None,
    damping: str | None = None,
    stiffness: str | None = None,
    default_rate: float | None = None,
    declared: tuple[EnvironmentBox | None, Deployment | None] = (None, None),
) -> EnvelopeOptions:
    """The environment box and the deployment from the options, over the declared ones (the options win).

    Each option replaces its own field of the declared box or deployment; a quantity neither gives is
    ``[0, 0]`` (no mass, damping or spring) and a deployment field neither gives is the default of
    :class:`~admittance.envelope.Deployment`.

    Parameters
    ----------
    ports
        Number of interaction ports of the problem.
    rate
        ``--rate`` [Hz].
    delay
        ``--delay``: 0 or 1 sample.
    filter_cutoff, filter_order
        ``--filter-cutoff`` [Hz] and ``--filter-order``.
    mass, damping, stiffness
        ``--mass``, ``--damping``, ``--stiffness``: :func:`parse_ranges` text.
    default_rate
        The rate when neither ``rate`` nor a declared deployment gives one (the scenario's).
    declared
        The configuration's environment box and deployment (``[environment]``, ``[deployment]``), or ``None``.

    Returns
    -------
    EnvelopeOptions

    Raises
    ------
    InvalidInputError
        A bad range, a box with the wrong number of ports, a delay other than 0 or 1, a cut-off at or
        above Nyquist, a bad order, no rate.
    """
    from dataclasses import replace

    from ..envelope import Deployment, EnvironmentBox
    from ..exceptions import InvalidInputError

    box0, dep0 = declared
    flags = {"mass": mass, "damping": damping, "stiffness": stiffness}
    if box0 is not None and box0.ports != ports:
        raise InvalidInputError(f"the declared environment box has {box0.ports} ports; the problem has {ports}")
    box = None
    if box0 is not None or any(v is not None for v in flags.values()):
        zero = ((0.0, 0.0),) * ports
        fields = {q: (parse_ranges(f"--{q}", v, ports) if v is not None else
                      (getattr(box0, q) if box0 is not None else zero)) for q, v in flags.items()}
        box = EnvironmentBox(**fields)
    changes: dict[str, Any] = {}
    if delay is not None:
        changes["delay_samples"] = delay
    if filter_cutoff is not None:
        changes["filter_cutoff"] = filter_cutoff
    if filter_order is not None:
        changes["filter_order"] = filter_order
    r = rate if rate is not None else (dep0.rate if dep0 is not None else default_rate)
    if r is None:
        raise InvalidInputError("no deployment rate: give --rate")
    changes["rate"] = r
    if filter_order is not None and filter_cutoff is None and (dep0 is None or dep0.filter_cutoff is None):
        raise InvalidInputError("--filter-order needs a force filter: give --filter-cutoff too")
    deployment = replace(dep0, **changes) if dep0 is not None else Deployment(**changes)
    given = box is not None or dep0 is not None or any(v is not None for v in (delay, filter_cutoff, filter_order))
    return EnvelopeOptions(box, deployment, given)


def port_units(problem: AdmittanceProblem) -> dict[str, str]:
    """Units of the environment's mass, damping and stiffness on the ports (:func:`admittance.export.environment_units`).

    Parameters
    ----------
    problem
        The problem.

    Returns
    -------
    dict
    """
    from ..export import environment_units, wiring

    return environment_units(wiring(problem))


def write_zwidth(zmap: ZWidthMap, units: dict[str, str], directory: Path) -> list[Path]:
    """A Z-width map as ``zwidth.png`` and ``zwidth.svg`` (one panel per damping level, the box drawn).

    Parameters
    ----------
    zmap
        The map (:meth:`admittance.envelope.EnvelopeCertificate.zwidth`,
        :func:`admittance.envelope.certificate.zwidth_around`).
    units
        :func:`port_units`.
    directory
        Where the files go.

    Returns
    -------
    list of Path
    """
    from ..envelope.plots import plot_zwidth

    return _save(plot_zwidth(zmap, mass_unit=units["mass"], stiffness_unit=units["stiffness"]), directory, ZWIDTH_STEM)


def _save(fig: Any, directory: Path, stem: str) -> list[Path]:
    """``fig`` as ``stem.png`` and ``stem.svg`` in ``directory``, then closed."""
    paths = []
    for ext in ("png", "svg"):
        path = directory / f"{stem}.{ext}"
        fig.savefig(path, dpi=150 if ext == "png" else None, bbox_inches="tight")
        paths.append(path)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return paths


def write_zwidth_comparison(maps: list[tuple[str, ZWidthMap]], units: dict[str, str], directory: Path) -> list[Path]:
    """The Z-width maps of the nominal and the envelope design as ``zwidth_compare.png`` and ``.svg``.

    Parameters
    ----------
    maps
        ``(label, map)`` per design, on one grid.
    units
        :func:`port_units`.
    directory
        Where the files go.

    Returns
    -------
    list of Path
    """
    from ..envelope.plots import plot_zwidth_comparison

    fig = plot_zwidth_comparison(maps, mass_unit=units["mass"], stiffness_unit=units["stiffness"])
    return _save(fig, directory, f"{ZWIDTH_STEM}_compare")


def print_certificate(cert: EnvelopeCertificate, units: dict[str, str], title: str) -> None:
    """The certificate as a table: one row per verdict, with its result and what it assumes.

    Parameters
    ----------
    cert
        The certificate.
    units
        :func:`port_units`.
    title
        The first line.
    """
    from rich.markup import escape
    from rich.table import Table

    out = console()
    out.print(escape(title))
    for line in cert.header(units):
        out.print(escape(line))
    table = Table(title="The deployed loop")
    for col in ("verdict", "result", "assumes"):
        table.add_column(col)
    for a, b, c in cert.rows(units):
        table.add_row(escape(a), escape(b), escape(c))
    out.print(table)


def envelope(
    config: ConfigArg = None,
    example: ExampleOpt = None,
    rate: Annotated[Optional[float], typer.Option("--rate", help="Deployment rate [Hz] (default: the scenario's).",
                                                  show_default=False)] = None,
    delay: DelayOpt = None,
    filter_cutoff: FilterCutoffOpt = None,
    filter_order: FilterOrderOpt = None,
    mass: MassOpt = None,
    damping: DampingOpt = None,
    stiffness: StiffnessOpt = None,
    max_cells: Annotated[int, typer.Option("--max-cells", help="Cells each box certification may evaluate "
                                           "(about 3 ms each for one joint).")] = DEFAULT_MAX_CELLS,
    points: Annotated[int, typer.Option("--points", help="Grid points per axis of the Z-width map.")] = 30,
    out: Annotated[Optional[str], typer.Option("--out", help="Directory for the Z-width map (zwidth.png, .svg).",
                                               show_default=False)] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
) -> None:
    """The deployed loop with a person or a contact on the port: coupled stability over the box, port passivity."""
    from .._lti import SS
    from ..envelope import EnvironmentBox, certify_envelope, zwidth_map
    from ..exceptions import InvalidInputError
    from ..export import deploy

    for name, value, low in (("--max-cells", max_cells, 1), ("--points", points, 2)):
        if value < low:
            raise InvalidInputError(f"{name} must be an integer >= {low}; found {value}")
    cfg = load_config_or_example(config, example)
    q2 = cfg.problem.plant.q2
    opts = config_envelope(cfg, rate=rate, delay=delay, filter_cutoff=filter_cutoff, filter_order=filter_order,
                           mass=mass, damping=damping, stiffness=stiffness)
    out_dir = None if out is None else prepare_out(out)
    nominal = run_design(cfg, for_envelope=False)
    made = envelope_design(cfg, nominal)  # the envelope design when the configuration declares one
    result = nominal if made is None else made.design
    dep = deploy(result, opts.deployment.rate, measure_float=False, guard=cfg.guard)
    box = opts.box if opts.box is not None else EnvironmentBox.uniform(q2)
    cert = certify_envelope(result.problem, SS(dep.A, dep.B, dep.C, dep.D), opts.deployment, box,
                            held=dep.rate_design.sampled, max_cells=max_cells)
    units = port_units(result.problem)
    zmap = None if out_dir is None else cert.zwidth(points)

    def figures(d: Path) -> list[Path]:
        assert zmap is not None
        paths = write_zwidth(zmap, units, d)
        if made is not None:  # the trade-off: the nominal design's map beside the envelope design's, same grid
            nom = deploy(made.nominal, opts.deployment.rate, measure_float=False, guard=cfg.guard)
            other = zwidth_map(result.problem, SS(nom.A, nom.B, nom.C, nom.D), opts.deployment, zmap.mass,
                               zmap.stiffness, zmap.damping, zmap.box)
            paths += write_zwidth_comparison([(f"nominal design (||T_z1w2|| {made.hinf_nominal:.4g})", other),
                                              (f"envelope design (||T_z1w2|| {made.hinf_envelope:.4g})", zmap)],
                                             units, d)
        return paths

    files = [] if out_dir is None else write_outputs(out_dir, figures)
    if json_out:
        report = {"envelope": cert.as_dict(), "controller_sha256": dep.controller_sha256,
                  "files": [str(p) for p in files]}
        sys.stdout.write(json_text(report) + "\n")
        return
    title = (f"admittance envelope — {result.problem.description or 'design problem'}, the controller "
             f"`admittance export --rate {dep.rate:g}` writes")
    print_certificate(cert, units, title)
    if opts.box is None:
        sys.stdout.write("note: no environment declared (--mass, --damping, --stiffness): the robot alone\n")
    for p in files:
        sys.stdout.write(f"wrote {p}\n")
