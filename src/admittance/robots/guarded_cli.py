"""``admittance simulate CONFIG --guarded SPEC``: the exported step function on the nonlinear robot.

The deployed controller at the scenario's rate (:func:`~admittance.export.deployed.deploy`
with the config's ``[guard]`` table), its C step compiled on the fly and called through
ctypes (:mod:`~admittance.export.native`; the Python model when no compiler works, with a
note on stderr saying why), run with and without its guard in
:func:`~admittance.robots.guarded.simulate_guarded` on the scenario of ``SPEC``
(:func:`~admittance.robots.guarded.parse_scenario_spec`). Prints a table, or one JSON object.
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from typing import Any, Optional

__all__ = ["simulate_guarded_command"]


def simulate_guarded_command(cfg: Any, result: Any, spec: str, rate: Optional[float], duration: Optional[float],
                             json_out: bool) -> dict[str, Any]:
    """Run and print the guarded and unguarded step function on the robot of a URDF config.

    Parameters
    ----------
    cfg
        The :class:`~admittance.config.DesignConfig` of a ``model = "urdf"`` file.
    result
        Its design (:func:`admittance.design`).
    spec
        The scenario (``--guarded``'s text).
    rate, duration
        Command-line overrides (``None``: the file's scenario rate, the spec's duration).
    json_out
        Print one JSON object instead of the table.

    Returns
    -------
    dict
        The report printed (``scenario``, ``backend``, ``controllers`` with the metrics).

    Raises
    ------
    InvalidInputError
        A bad spec or override.
    """
    from ..exceptions import InvalidInputError
    from ..export.deployed import deploy
    from .guarded import guarded_controllers, parse_scenario_spec, simulate_guarded

    r = cfg.scenario.rate if rate is None else rate
    sc = parse_scenario_spec(spec, r)
    if duration is not None:
        if not duration > 0:
            raise InvalidInputError(f"--duration must be a positive number; found {duration!r}")
        sc = replace(sc, duration=duration)
    dep = deploy(result, sc.rate, guard=cfg.guard, measure_float=False)
    controllers, backend = guarded_controllers(dep)
    if backend != "c":
        sys.stderr.write(f"note: running the Python model of the step function: {backend}\n")
        backend = "python"
    runs = simulate_guarded(cfg.problem, controllers, sc, backend=backend)
    metrics = {n: run.metrics for n, run in runs.items()}
    report = {"scenario": sc.to_dict(), "backend": backend, "controllers": metrics}
    if json_out:
        sys.stdout.write(json.dumps(report, indent=2, allow_nan=False) + "\n")
        return report
    from rich.table import Table

    from ..frontend import console
    from .problem import robot_setup

    axes = robot_setup(cfg.problem).axes
    unit = "rad" if axes is None else "/".join(sorted({"rad" if a.startswith("r") else "m" for a in axes}))
    env = sc.environment
    table = Table(title=f"Step function ({backend}) on the nonlinear robot: {sc.duration:g} s at {sc.rate:g} Hz, "
                        f"port mass {env.mass:g}, damping {env.damping:g}, stiffness {env.stiffness:g}; "
                        f"jitter {sc.jitter:g}, lost {sc.lost:g}")
    heads = (f"RMS e [{unit}]", f"RMS e' [{unit}/s]", f"max |p| [{unit}]", f"final |p| [{unit}]", "joints moved [rad]", "passivity calls", "held calls",
             "min E [J]", "diverged")
    table.add_column("controller")
    for h in heads:
        table.add_column(h, justify="right")
    for name, m in metrics.items():
        div = f"at {m['diverged_at']:.3g} s" if m["diverged"] else "no"
        table.add_row(name, *(f"{m[k]:.4g}" for k in ("rms_position_error", "rms_velocity_error", "max_port_excursion",
                                                     "final_port_excursion", "max_joint_excursion")),
                      str(m["passivity_calls"]), str(m["held_calls"]), f"{m['min_energy']:.3g}", div)
    console().print(table)
    return report
