"""The feed-forward design (14) for a free-drive desired model (Remark 1: ``Ad`` with eigenvalues at 0).

The strategy of :mod:`admittance.freedrive`: the desired model's drift directions are removed
(:func:`~admittance.freedrive.reduced_problem`), (14) is solved on the reduced, Hurwitz problem by
the regular design, the gains are mapped back with the gain on the drift fixed by the steady state
(:func:`~admittance.freedrive.expand_gains`) and the result is verified on the full maps (15) with
the drift removed (:func:`~admittance.freedrive.finite_nominal_maps`). The regular design is
passed in (``solve``), so that this module sits below :mod:`admittance.feedforward.design`, which
calls it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..analysis import hinf_norm, passivity
from ..exceptions import VerificationError
from ..freedrive import axis_modes, expand_gains, finite_nominal_maps, reduced_problem, steady_state
from ..problem import AdmittanceProblem
from ..tolerances import CERTIFICATE_TOL

if TYPE_CHECKING:  # the result type only (design.py imports this module)
    from .design import FeedforwardDesign

__all__ = ["free_drive_feedforward"]


def free_drive_feedforward(problem: AdmittanceProblem, F: NDArray[np.float64],
                           solve: Callable[..., FeedforwardDesign], **options: Any) -> FeedforwardDesign:
    """(14) for a free-drive problem: solved on the reduced problem, mapped back, verified on the full maps.

    Parameters
    ----------
    problem
        The design problem, ``Ad`` with eigenvalues at 0.
    F : (m, n) array
        Stabilizing state feedback.
    solve
        The design of a problem with a Hurwitz desired model,
        :func:`~admittance.feedforward.feedforward_design`, called as ``solve(reduced, F, **options)``.
    **options
        Passed to ``solve`` (``method``, ``tol``, ...).

    Returns
    -------
    FeedforwardDesign
        ``Fd`` on the full ``x_d``; norm and passivity measured on the full maps (15) with the
        drift removed by :func:`~admittance.freedrive.finite_nominal_maps`, and the certificate of
        the reduced problem (the constraint ``F_d W = U - F X`` is forced for every finite design,
        so its lower bound bounds the full problem's optimum).

    Raises
    ------
    VerificationError
        The gains fail the exact passivity test on the full maps, or the full norm disagrees
        with the reduced problem's.
    """
    modes = axis_modes(problem.desired)
    steady = steady_state(problem, modes)
    red = reduced_problem(problem, modes, steady)
    d = solve(red, F, **options)
    Fd = expand_gains(modes, steady, F, d.Fd)
    T1, T2 = finite_nominal_maps(problem, F, Fd, d.Fw2, modes, steady)
    h, wpk = hinf_norm(T1)
    pas = passivity(T2)
    if not pas.passive:
        raise VerificationError(
            f"the free-drive feed-forward gains fail the exact passivity test on the full maps (margin "
            f"{pas.margin:.3g} at w = {pas.frequency:.6g} rad/s) although they pass it on the reduced problem")
    if abs(h - d.hinf_z1w2) > 1e-7 * max(h, d.hinf_z1w2) or d.lower_bound > h * (1 + CERTIFICATE_TOL):
        raise VerificationError(
            f"free drive: the full ||T_z1w2||_inf {h:.12g} disagrees with the reduced problem's {d.hinf_z1w2:.12g} "
            f"(lower bound {d.lower_bound:.12g})")
    note = (f"free drive: {modes.r} drift direction(s) of the desired model removed (gain on the drift fixed by "
            f"the steady state, residual {steady.residual:.1e})")
    return replace(d, Fd=Fd, hinf_z1w2=float(h), peak_frequency=float(wpk), passive=True,
                   passivity_margin=float(pas.margin), passivity_frequency=float(pas.frequency),
                   note=f"{note}; {d.note}" if d.note else note)
