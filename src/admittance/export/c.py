"""C99 code of a deployed controller: ``admittance_controller.h`` and ``admittance_controller.c``.

The files come from the templates in ``admittance/export/templates`` (plain
:class:`string.Template`, no template engine needed). The generated code has a
state struct, ``init``, ``reset`` and ``step(state, const double y[], const double w2[],
double u[])``; the matrices are ``static const`` arrays, the sizes macros; no heap,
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

import numpy as np
from numpy.typing import NDArray

from ..exceptions import InvalidInputError
from .deployed import PRECISIONS, DeployedController

__all__ = ["render_c", "HEADER", "SOURCE"]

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
    saturate = ""
    if saturated:
        limits = (f"/* saturation limits of u */\nstatic const admittance_real ADMITTANCE_U_MIN[ADMITTANCE_NU] = "
                  f"{_array(K.u_min, precision)};\nstatic const admittance_real ADMITTANCE_U_MAX[ADMITTANCE_NU] = "
                  f"{_array(K.u_max, precision)};\n")
        saturate = ("        if (acc < ADMITTANCE_U_MIN[i]) {\n            acc = ADMITTANCE_U_MIN[i];\n        }\n"
                    "        if (acc > ADMITTANCE_U_MAX[i]) {\n            acc = ADMITTANCE_U_MAX[i];\n        }\n")
    rd = K.rate_design
    note = rd.note if len(rd.note) < 200 else rd.note[:197] + "..."
    nq = sum(s.startswith("x_q") for s in K.states)
    n = (nx - nq) // 2
    values = dict(
        version=__version__, rate=f"{K.rate:g}", period=f"{K.period:g}",
        rate_c=_number(K.rate, "double"), period_c=_number(K.period, "double"),
        sat_formula="sat(C s[k] + D v[k])" if saturated else "C s[k] + D v[k]",
        gamma=f"{cert['gamma']:.6g}", hinf_z1w1=f"{cert['hinf_z1w1']:.6g}", hinf_z1w2=f"{cert['hinf_z1w2']:.10g}",
        sampled_verdict=sp["verdict"],
        sampled_margin=f"{sp['margin']:.3g}", sampled_frequency=f"{sp['frequency']:.4g}",
        rate_note=" ".join(note.split()).replace("*/", "* /"),
        problem_sha256=K.problem_sha256, controller_sha256=K.controller_sha256,
        precision=precision, float_note=float_note,
        y_names=_names(K.inputs[:ny]), y_units=_units(K.input_units[:ny]),
        w2_names=_names(K.inputs[ny:]), w2_units=_units(K.input_units[ny:]),
        u_names=_names(K.outputs), u_units=_units(K.output_units),
        nx=nx, ny=ny, nw2=nw2, nu=nu, saturated=int(saturated), real=precision,
        state_doc=(f"[xi (x_hat minus its force-interpolation term, {n}); xi_d (x_d likewise, {n}); "
                   f"x_q (Q, {nq})]"),
        A=_array(K.A, precision), B=_array(K.B, precision), C=_array(K.C, precision), D=_array(K.D, precision),
        x0=_array(K.x0, precision), limits=limits, saturate=saturate,
    )
    return {HEADER: _template(HEADER + ".in").substitute(values),
            SOURCE: _template(SOURCE + ".in").substitute(values)}
