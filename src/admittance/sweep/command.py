"""The ``admittance sweep`` command (registered in :mod:`admittance.cli.commands`).

``admittance sweep [CONFIG] [--cases FILE | --grid NAME=VALUES ... [--random N --seed S]]
[--mode evaluate|design] [--design FILE] [--out DIR] [--workers N] [--scheduler ADDRESS] [--resume] [--envelope]``

Everything is validated before any case runs: a bad cases file, parameter, option or output
directory is one ``error:`` line and exit code 2.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

__all__ = ["sweep"]


def sweep(
    config: Annotated[Optional[Path], typer.Argument(help="Problem file (TOML). Omit for the paper's example.",
                                                     show_default=False)] = None,
    example: Annotated[Optional[str], typer.Option("--example", help='A shipped example: "paper" or "chain:N".',
                                                   show_default=False)] = None,
    cases: Annotated[Optional[Path], typer.Option("--cases", help="Cases file: CSV (header of parameter names) or "
                                                  "TOML (case tables, one grid table or one random table).", show_default=False)] = None,
    grid: Annotated[Optional[list[str]], typer.Option(
        "--grid", help="A grid axis NAME=a,b,c or NAME=lo:hi:num[:log] (repeat for more axes); with --random a "
        "range NAME=lo:hi[:log] or a list. Names: inertia_scale, damping_scale, stiffness_scale, payload, noise, "
        "rate, env_mass, env_damping, env_stiffness, (one joint) inertia, damping, stiffness, (model = "
        "\"urdf\") q1 ... qN: the angle [rad] of unlocked joint i in URDF order, e.g. --grid q2=0.4,0.8,1.2.",
        show_default=False)] = None,
    random: Annotated[Optional[int], typer.Option("--random", help="Draw N random cases from the --grid ranges.",
                                                  show_default=False)] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of --random.")] = 0,
    mode: Annotated[str, typer.Option("--mode", help="evaluate: one fixed design on every case; design: a design "
                                      "per case and its grid neighbours.")] = "evaluate",
    design_file: Annotated[Optional[Path], typer.Option("--design", help="Saved design (admittance design --save) "
                                                        "to evaluate; default: the nominal design.",
                                                        show_default=False)] = None,
    out: Annotated[Path, typer.Option("--out", help="Output directory.")] = Path("out/sweep"),
    workers: Annotated[Optional[int], typer.Option("--workers", help="Local worker processes (default: all cores).",
                                                   show_default=False)] = None,
    scheduler: Annotated[Optional[str], typer.Option("--scheduler", help="Dask scheduler address tcp://HOST:PORT "
                                                     "(needs admittance[distributed]).", show_default=False)] = None,
    resume: Annotated[bool, typer.Option("--resume", help="Continue the sweep in --out, skipping finished cases.")] = False,
    batch: Annotated[Optional[int], typer.Option("--batch", help="Cases per task (default 20 evaluate, 1 design).",
                                                 show_default=False)] = None,
    simulate_: Annotated[bool, typer.Option("--simulate", help="Add the time-domain metrics (evaluate).")] = False,
    lever: Annotated[Optional[str], typer.Option("--lever", help="Payload geometry: link lengths [m], one or one per "
                                                 "joint, comma-separated (default 0.3).", show_default=False)] = None,
    pose: Annotated[Optional[str], typer.Option("--pose", help="Joint angles [rad] from hanging down at which the "
                                                "payload's gravity acts (default 0).", show_default=False)] = None,
    heatmap: Annotated[Optional[str], typer.Option("--heatmap", help="Two parameters X,Y of the heat map.",
                                                   show_default=False)] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the summary as JSON on stdout.")] = False,
    envelope: Annotated[bool, typer.Option("--envelope", help="Design mode: design each case for its grid cell (its "
                                           "neighbours' plants) at the [deployment] rate with the [environment] box.")
                        ] = False,
) -> None:
    """Sweep operating points and uncertain parameters: passivity, robustness and coupled stability per case."""
    from dataclasses import replace

    from ..exceptions import InvalidInputError
    from ..frontend import console, json_text, load_config_or_example
    from .cases import SweepSettings, grid_cases, parse_axis, random_cases, read_cases
    from .run import run_sweep
    from .summary import print_summary

    if mode not in ("evaluate", "design"):
        raise InvalidInputError(f"--mode must be evaluate or design; found {mode!r}")
    if scheduler is None:
        from .local import start_fork_server

        start_fork_server()  # the local workers' imports run while the configuration loads and the cases are checked
    cfg = load_config_or_example(config, example)
    if cases is not None and (grid or random is not None):
        raise InvalidInputError("give --cases FILE or --grid options, not both")
    if cases is not None:
        case_set = read_cases(cases)
    elif grid:
        if random is not None:
            case_set = random_cases(dict(parse_axis(g, random=True) for g in grid), random, seed)
        else:
            axes = dict(parse_axis(g) for g in grid)
            if len(axes) != len(grid):
                raise InvalidInputError("a --grid parameter is given twice")
            case_set = grid_cases(axes)
    else:
        raise InvalidInputError("no cases: give --cases FILE or --grid NAME=VALUES (for example --grid payload=-1:1:5)")
    if lever is not None or pose is not None:
        def floats(text: str, name: str) -> tuple[float, ...]:
            try:
                return tuple(float(v) for v in text.split(","))
            except ValueError:
                raise InvalidInputError(f"--{name} must be numbers separated by commas; found {text!r}") from None
        s = case_set.settings
        case_set = replace(case_set, settings=SweepSettings(
            lever=floats(lever, "lever") if lever is not None else s.lever,
            pose=floats(pose, "pose") if pose is not None else s.pose, gravity=s.gravity))
    axes_hm = [a.strip() for a in heatmap.split(",")] if heatmap else None
    try:
        result = run_sweep(cfg, case_set, mode=mode, design=design_file, out=out, workers=workers,
                           scheduler=scheduler, resume=resume, batch=batch, simulate=simulate_, heatmap=axes_hm,
                           progress=False if json_out else None, envelope=envelope)
    except KeyboardInterrupt as exc:  # typer would turn it into exit code 130 and lose what the sweep kept
        import signal

        from ..output import Interrupted

        stop = Interrupted(signal.SIGINT)
        stop.kept = getattr(exc, "kept", None)  # type: ignore[attr-defined]
        raise stop from None
    if json_out:
        sys.stdout.write(json_text(result.summary) + "\n")
        return
    screen = console()
    print_summary(result.summary, screen)
    screen.print(f"{result.ran} cases run in {result.seconds:.1f} s; wrote {', '.join(str(p) for p in result.files)}")
