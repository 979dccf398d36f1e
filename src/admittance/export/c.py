"""C99 code of a deployed controller: ``admittance_controller.h`` and ``admittance_controller.c``.

The files come from the templates in ``admittance/export/templates`` (plain
:class:`string.Template`, no template engine needed). The generated code has a
state struct, ``init``, ``reset``, ``update(state, dt, y, w2, u)`` (the guarded step of
:mod:`~admittance.export.runtime`, returning its status word) and
``step(state, const double y[], const double w2[], double u[])`` (``update`` at the design
period); the header documents the wiring contract (every signal's unit, frame and offset,
``q0``, ``g(q0)``, the rate, both hashes) and holds a complete "how to call it" program
between ``BEGIN EXAMPLE`` and ``END EXAMPLE`` (:func:`header_example` extracts it; the test
suite compiles and runs it). The matrices are ``static const`` arrays, the sizes macros; no heap,
nothing beyond the C standard library (not even ``<math.h>``). ``double`` values are
printed with 17 significant digits (they round-trip exactly); the ``float`` variant
rounds each entry to single precision (9 digits round-trip) and states in the header
the deviation from ``double`` measured on the Section IV scenario
(:attr:`~admittance.export.deployed.DeployedController.float_deviation`).
"""

from __future__ import annotations

import math
from importlib import resources
from string import Template
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..exceptions import InvalidInputError
from .deployed import PRECISIONS, DeployedController, environment_units

__all__ = ["render_c", "header_example", "HEADER", "SOURCE"]

#: File names of the generated code.
HEADER, SOURCE = "admittance_controller.h", "admittance_controller.c"


def _template(name: str) -> Template:
    return Template(resources.files("admittance.export").joinpath("templates", name).read_text(encoding="utf-8"))


def _number(x: float, precision: str) -> str:
    if not math.isfinite(x):
        raise InvalidInputError(f"cannot export a non-finite controller entry ({x!r})")
    if precision == "float":
        f = float(np.float32(x))
        if not math.isfinite(f):
            raise InvalidInputError(f"controller entry {x:.6g} overflows single precision; export as double")
        text = f"{f:.9g}"
        suffix = "f"
    else:
        text = f"{float(x):.17g}"
        suffix = ""
    if not any(c in text for c in ".eEn"):
        text += ".0"
    return text + suffix


def _array(M: NDArray[np.float64], precision: str, indent: str = "    ") -> str:
    M = np.asarray(M, dtype=float)
    if M.ndim == 1:
        return "{" + ", ".join(_number(v, precision) for v in M) + "}"
    rows = [indent + "{" + ", ".join(_number(v, precision) for v in row) + "}" for row in M]
    return "{\n" + ",\n".join(rows) + "\n}"


def _names(names: list[str]) -> str:
    return ", ".join(names)


def _units(units: list[str]) -> str:
    u = sorted(set(units))
    return ", ".join(x or "unspecified" for x in u)


def _doubles(values: Any) -> str:
    return "{" + ", ".join(_number(float(v), "double") for v in np.asarray(values, dtype=float).reshape(-1)) + "}"


def _wiring_doc(K: DeployedController) -> str:
    """The header's wiring lines: one per signal, then q0, g(q0), frame and axes."""
    w = K.wiring
    lines = []
    for group, arg in (("y", "y"), ("w2", "w2"), ("u", "u")):
        for sig in w.get(group, []):
            unit = sig["unit"] or "unspecified"
            lines.append(f"{arg}[{sig['index']}]  {sig['name']}  [{unit}]  {sig['quantity']}")
    if w.get("q0") is not None:
        lines.append(f"q0 (design pose, ADMITTANCE_Q0) = {', '.join(f'{v:.17g}' for v in w['q0'])}")
        lines.append(f"g(q0) (holding torque, ADMITTANCE_G_Q0) = {', '.join(f'{v:.17g}' for v in w['g_q0'])}")
        lines.append("y = q - q0; apply tau = g(q0) + u (u does not contain the holding torque)")
    elif w.get("y_offset") == "q":
        lines.append("y = q (the linear model's joint position); apply tau = u (no gravity term)")
    if w.get("frame") is not None:
        lines.append(f"interaction frame {w['frame']!r}, axes {', '.join(w['axes'] or [])}: "
                     f"{w.get('wrench_axes') or 'joint space'}")
    port = w.get("port")
    if port:
        lines.append(f"port velocity {port['velocity']} [{', '.join(u or 'unspecified' for u in port['units'])}]")
    return "\n".join(" *   " + ln.replace("*/", "* /") for ln in lines)


def _example(K: DeployedController) -> str:
    """The header's "how to call it" program (``//`` comments: it lives inside a ``/* */`` block)."""
    w = K.wiring
    robot = w.get("q0") is not None
    ny = K.ny
    yu = (w["y"][0]["unit"] if w.get("y") else "") or "unspecified"
    uu = (w["u"][0]["unit"] if w.get("u") else "") or "unspecified"
    if w.get("axes"):
        where = f"wrench at {w['frame']}, world axes {', '.join(w['axes'])}"
    else:
        where = "external joint torques"
    wu = ", ".join(sorted({s["unit"] or "unspecified" for s in w.get("w2", [])}))
    pose = "ADMITTANCE_Q0" if robot else "{" + ", ".join(["0.0"] * ny) + "}"
    code = [
        "#include <stdio.h>",
        '#include "admittance_controller.h"',
        "",
        "// Stand-ins for the robot's interface; replace them with your driver's calls.",
        "// Here: the robot held at its design pose, a constant push of 1 on the first port axis.",
        "static void read_joint_positions(double q[ADMITTANCE_NY])",
        "{",
        f"    static const double pose[ADMITTANCE_NY] = {pose};",
        "    int i;",
        "    for (i = 0; i < ADMITTANCE_NY; ++i) {",
        "        q[i] = pose[i];",
        "    }",
        "}",
        "",
        "static void read_interaction(double w2[ADMITTANCE_NW2])",
        "{",
        "    int i;",
        "    for (i = 0; i < ADMITTANCE_NW2; ++i) {",
        "        w2[i] = i == 0 ? 1.0 : 0.0;",
        "    }",
        "}",
        "",
        "static double measured_period(void)",
        "{",
        "    return ADMITTANCE_PERIOD_S; // your clock: the time since the previous update [s]",
        "}",
        "",
        "static void apply_torques(const double tau[ADMITTANCE_NU])",
        "{",
        "    (void)tau; // your driver: command the joint torques, held until the next sample",
        "}",
        "",
        "int main(void)",
        "{",
    ]
    if robot:
        code += ["    static const double q0[ADMITTANCE_NY] = ADMITTANCE_Q0;     // design pose",
                 "    static const double g_q0[ADMITTANCE_NU] = ADMITTANCE_G_Q0; // holding torque g(q0)"]
    code += [
        "    admittance_controller_state ctrl;",
        "    double q[ADMITTANCE_NY], y[ADMITTANCE_NY], w2[ADMITTANCE_NW2], u[ADMITTANCE_NU], tau[ADMITTANCE_NU];",
        "    unsigned status, seen = 0u;",
        "    int i, k;",
        "    admittance_controller_init(&ctrl);                     // once, before the first update",
        f"    for (k = 0; k < {EXAMPLE_STEPS}; ++k) {{                          // the real-time loop, every ADMITTANCE_PERIOD_S",
        "        read_joint_positions(q);",
        "        for (i = 0; i < ADMITTANCE_NY; ++i) {",
        (f"            y[i] = q[i] - q0[i];                           // y = q - q0 [{yu}]" if robot else
         f"            y[i] = q[i];                                   // y = q [{yu}]"),
        "        }",
        f"        read_interaction(w2);                              // {where} [{wu}]",
        "        status = admittance_controller_update(&ctrl, measured_period(), y, w2, u);",
        "        seen |= status;                                    // log it: what the guard did",
        "        for (i = 0; i < ADMITTANCE_NU; ++i) {",
        (f"            tau[i] = g_q0[i] + u[i];                       // tau = g(q0) + u [{uu}]" if robot else
         f"            tau[i] = u[i];                                 // tau = u [{uu}]"),
        "        }",
        "        apply_torques(tau);",
        "    }",
        "    for (i = 0; i < ADMITTANCE_NU; ++i) {",
        '        printf("%.17g\\n", u[i]);',
        "    }",
        '    printf("status %u\\n", seen);',
        "    return 0;",
        "}",
    ]
    return "\n".join((" * " + ln).rstrip() for ln in code)


#: Updates the header's example runs (a tenth of a second at 1 kHz).
EXAMPLE_STEPS = 100


def header_example(header: str) -> str:
    """The "how to call it" program of a generated header, as C source.

    Parameters
    ----------
    header
        The text of :data:`HEADER`.

    Returns
    -------
    str
        The lines between ``BEGIN EXAMPLE`` and ``END EXAMPLE``, without the comment's ``" * "``.
    """
    lines = header.splitlines()
    try:
        a = next(i for i, ln in enumerate(lines) if ln.strip() == "* BEGIN EXAMPLE")
        b = next(i for i, ln in enumerate(lines) if ln.strip() == "* END EXAMPLE")
    except StopIteration:
        raise InvalidInputError("the header has no BEGIN EXAMPLE / END EXAMPLE block") from None
    return "\n".join(ln[3:] if ln.startswith(" * ") else ln[2:] for ln in lines[a + 1:b]) + "\n"


def _envelope_doc(K: DeployedController) -> str:
    """The header's deployed-loop lines (the JSON's ``certificates.envelope``), or ``""`` when none was declared."""
    if K.envelope is None:
        return ""
    import textwrap

    lines = ["Deployed loop (admittance envelope; certificates.envelope of the JSON export):"]
    for ln in K.envelope.lines(environment_units(K.wiring)):
        lines += textwrap.wrap(ln, 104, initial_indent="  ", subsequent_indent="      ", break_on_hyphens=False)
    return "".join(" * " + ln.replace("*/", "* /") + "\n" for ln in lines)


def _guard_arrays(K: DeployedController) -> str:
    out = []
    if K.port is not None:
        out.append("/* run-time guard: port position p = Pi y, port force to torques G, damper cap [port force "
                   "per port velocity] */")
        out.append(f"static const double ADMITTANCE_PORT_POSITION[ADMITTANCE_NP][ADMITTANCE_NY] = "
                   f"{_array(K.port.position, 'double')};")
        out.append(f"static const double ADMITTANCE_PORT_TORQUE[ADMITTANCE_NU][ADMITTANCE_NP] = "
                   f"{_array(K.port.force_to_torque, 'double')};")
        out.append(f"#define ADMITTANCE_DAMPING_LIMIT {_number(K.port.damping_limit, 'double')}")
    if K.torque_rate_limit is not None:
        out.append("/* run-time guard: torque-rate limit [units of u per second] */")
        out.append(f"static const double ADMITTANCE_TORQUE_RATE_LIMIT[ADMITTANCE_NU] = "
                   f"{_doubles(K.torque_rate_limit)};")
    return "#if ADMITTANCE_GUARD\n" + "\n".join(out) + "\n#endif\n" if out else ""


def render_c(controller: DeployedController, precision: str = "double") -> dict[str, str]:
    """The header and source of ``controller`` in the given arithmetic.

    Parameters
    ----------
    controller
        The deployed controller (:func:`~admittance.export.deployed.deploy`).
    precision
        ``"double"`` or ``"float"`` (the type of the matrices, the state and the
        arithmetic; the interface stays ``double``).

    Returns
    -------
    dict
        File name -> text, for :data:`HEADER` and :data:`SOURCE`.
    """
    from .. import __version__

    if precision not in PRECISIONS:
        raise InvalidInputError(f"precision must be one of {PRECISIONS}; found {precision!r}")
    K = controller
    cert = K.certificates()
    sp = cert["sampled_passivity"]
    nx, nu = K.A.shape[0], K.C.shape[0]
    ny, nw2 = K.ny, K.nw2
    saturated = K.u_min is not None and K.u_max is not None
    if precision == "float":
        dev = K.float_deviation
        if dev is None:
            float_note = ("\n * The single-precision deviation from double was not measured (no mechanical "
                          "scenario for this problem).")
        else:
            float_note = (f"\n * Measured deviation from the double version on the {dev.scenario}, {dev.samples} "
                          f"samples:\n *   max |u_float - u_double| = {dev.max_abs:.3g}, "
                          f"{dev.max_relative:.3g} relative to max |u|.")
    else:
        float_note = " Entries printed with 17 significant digits (exact round trip)."
    limits = ""
    if saturated:
        limits = (f"/* saturation limits of u */\nstatic const admittance_real ADMITTANCE_U_MIN[ADMITTANCE_NU] = "
                  f"{_array(K.u_min, precision)};\nstatic const admittance_real ADMITTANCE_U_MAX[ADMITTANCE_NU] = "
                  f"{_array(K.u_max, precision)};\n")
    rd = K.rate_design
    note = rd.note if len(rd.note) < 200 else rd.note[:197] + "..."
    nq = sum(s.startswith("x_q") for s in K.states)
    n = sum(s.startswith("xi[") for s in K.states)
    nd = sum(s.startswith("xi_d[") for s in K.states)
    npo = 0 if K.port is None else K.port.position.shape[0]
    w = K.wiring
    pose_macros = ""
    if w.get("q0") is not None:
        pose_macros = (f"#define ADMITTANCE_Q0 {_doubles(w['q0'])}  /* design pose q0: y = q - q0 */\n"
                       f"#define ADMITTANCE_G_Q0 {_doubles(w['g_q0'])}  /* holding torque g(q0): tau = g(q0) + u */")
    uu = _units(K.output_units)
    rate_limit_doc = ("none ([guard] torque_rate_limit not set)" if K.torque_rate_limit is None else
                      f"|u[k] - u[k-1]| <= [{', '.join(f'{v:g}' for v in K.torque_rate_limit)}] {uu}/s * dt")
    saturation_doc = "none ([guard] torque_limit and --u-max not set)"
    if K.u_min is not None and K.u_max is not None:
        saturation_doc = (f"u_min <= u <= u_max, u_min = [{', '.join(f'{v:g}' for v in K.u_min)}], "
                          f"u_max = [{', '.join(f'{v:g}' for v in K.u_max)}] {uu}")
    port_note = (" no observer: the port velocity is not a function of y (a raw state-space model), "
                 "so no passivity controller either" if K.port is None else "")
    damping_limit = "n/a" if K.port is None else f"alpha_max = {K.port.damping_limit:.6g} (1 / (T lambda_max(Cd B2)))"
    values = dict(
        version=__version__, rate=f"{K.rate:g}", period=f"{K.period:g}",
        rate_c=_number(K.rate, "double"), period_c=_number(K.period, "double"),
        sat_formula="sat(C s[k] + D v[k])" if saturated else "C s[k] + D v[k]",
        gamma=f"{cert['gamma']:.6g}" + ("" if "q_note" not in cert else
                                          " (Q aligned, not Theorem 1's: " + ("met" if cert["hinf_z1w1"] < cert["gamma"]
                                                                              else "NOT met") + ")"),
        hinf_z1w1=f"{cert['hinf_z1w1']:.6g}", hinf_z1w2=f"{cert['hinf_z1w2']:.10g}",
        sampled_verdict=sp["verdict"],
        sampled_margin=f"{sp['margin']:.3g}", sampled_frequency=f"{sp['frequency']:.4g}",
        rate_note=" ".join(note.split()).replace("*/", "* /"),
        problem_sha256=K.problem_sha256, controller_sha256=K.controller_sha256,
        precision=precision, float_note=float_note,
        y_names=_names(K.inputs[:ny]), y_units=_units(K.input_units[:ny]),
        w2_names=_names(K.inputs[ny:]), w2_units=_units(K.input_units[ny:]),
        u_names=_names(K.outputs), u_units=_units(K.output_units),
        nx=nx, ny=ny, nw2=nw2, nu=nu, saturated=int(saturated), real=precision,
        state_doc=(f"[xi (x_hat minus its force-interpolation term, {n}); xi_d (x_d likewise, {nd}); "
                   f"x_q (Q, {nq})]"),
        A=_array(K.A, precision), B=_array(K.B, precision), C=_array(K.C, precision), D=_array(K.D, precision),
        x0=_array(K.x0, precision), limits=limits, guard_arrays=_guard_arrays(K),
        wiring_doc=_wiring_doc(K), example=_example(K), port_note=port_note, damping_limit=damping_limit,
        rate_limit_doc=rate_limit_doc, saturation_doc=saturation_doc,
        period_tolerance=f"{K.guard.period_tolerance:g}", period_tolerance_c=_number(K.guard.period_tolerance, "double"),
        envelope_doc=_envelope_doc(K), np=npo, np_storage=max(npo, 1), rate_limited=int(K.torque_rate_limit is not None), pose_macros=pose_macros,
    )
    return {HEADER: _template(HEADER + ".in").substitute(values),
            SOURCE: _template(SOURCE + ".in").substitute(values)}
