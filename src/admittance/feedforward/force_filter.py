r"""A force-filter state the feed-forward gains act on (issue #23, item 3).

The paper's feed-forward ``r = F_d x_d + F_{w_2} w_2`` passes the sampled force straight to ``u``. On a
sampled loop a limb of inertia ``m_h`` on the sensor then closes a sample-late loop of gain about
``F_w2 m_h / (m + m_h)`` that no rate cures (:mod:`admittance.envelope.design`). This module gives the
feed-forward a low-pass of the force to act on instead: the controller carries the states ``x_f`` of a
Butterworth filter (unit DC gain, cut-off ``cutoff`` Hz, :func:`admittance._lti.butterworth`),

.. math:: x_f' = A_f x_f + B_f w_2,

as extra states of the desired model (7'): ``x_r = [x_d; x_f]``, ``A_r = diag(A_d, A_f)``,
``B_r = [B_d; B_f]``, output ``C_{dd} [I 0]`` and tracking weight ``C_{1d} [I 0]`` (9'). The desired
admittance ``C_{dd}(sI - A_d)^{-1} B_d`` is unchanged (the filter states are unobservable from it), and
the paper's method applies as it stands: (14) chooses ``F_d`` over ``x_r``, that is gains on the desired
state and on the filtered force, and the envelope design's bound ``||F_w2|| <= c`` may then go to 0, a
controller whose force path to ``u`` is strictly proper (through the filter and the desired model).
Everything downstream (controller (11), export, simulation, the certificates) sees a desired model with
``n_d + n_f`` states and needs nothing else.

What it buys, measured on the paper joint (:mod:`admittance.envelope.design`): 1 % to 7 % of the envelope
design's price at a given feed-through bound, no more. A low-passed force feedback that lowers the rendered
inertia is not passive (on a mass ``m``, ``u = K w_c / (s + w_c) f`` renders ``Re Z`` down to ``-m K w_c``),
so it does not replace the direct feed-through, whose bound is what the limb needs.

The problem records the filter in ``metadata["force_filter"]`` (cut-off, order, the index of its first
state) so that plants rebuilt from the mechanics (the uncertainty set's vertices, a sweep's cases)
get the same structure: :func:`same_structure`.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from .._lti import butterworth
from ..exceptions import InvalidInputError
from ..problem import AdmittanceProblem, DesiredAdmittance

__all__ = ["with_force_filter", "force_filter_of", "same_structure", "MAX_ORDER"]

#: Largest filter order accepted (the Butterworth realization stays well conditioned).
MAX_ORDER = 4


def force_filter_of(problem: AdmittanceProblem) -> dict[str, Any] | None:
    """The force filter of a problem made by :func:`with_force_filter` (``cutoff``, ``order``, ``first_state``), or ``None``.

    Parameters
    ----------
    problem
        Any problem.
    """
    f = problem.metadata.get("force_filter")
    return dict(f) if isinstance(f, dict) else None


def with_force_filter(problem: AdmittanceProblem, cutoff: float, order: int = 1) -> AdmittanceProblem:
    """The problem whose desired model carries a low-pass of the force for the feed-forward (module docstring).

    Parameters
    ----------
    problem
        A problem without a force filter.
    cutoff
        Cut-off frequency [Hz], positive and finite.
    order
        Butterworth order, 1 to :data:`MAX_ORDER`.

    Returns
    -------
    AdmittanceProblem
        The same plant, weights and desired admittance; ``n_d`` grows by ``order`` per port.

    Raises
    ------
    InvalidInputError
        For a cut-off that is not a positive finite number, an order out of range, or a problem that
        already has a force filter.

    Examples
    --------
    >>> from admittance.examples import paper
    >>> p = with_force_filter(paper(), 20.0)
    >>> p.nd, force_filter_of(p)["cutoff"]
    (3, 20.0)
    """
    if isinstance(cutoff, bool) or not isinstance(cutoff, (int, float)) or not math.isfinite(cutoff) or cutoff <= 0:
        raise InvalidInputError(f"the force filter's cut-off must be a positive number of Hz; found {cutoff!r}")
    if isinstance(order, bool) or not isinstance(order, int) or not 1 <= order <= MAX_ORDER:
        raise InvalidInputError(f"the force filter's order must be an integer from 1 to {MAX_ORDER}; found {order!r}")
    if force_filter_of(problem) is not None:
        raise InvalidInputError("the problem already has a force filter; build it from the problem without one")
    q2 = problem.plant.q2
    f = butterworth(float(cutoff), order, q2)
    d, nd, nf = problem.desired, problem.nd, f.A.shape[0]
    Ar = np.block([[d.Ad, np.zeros((nd, nf))], [np.zeros((nf, nd)), f.A]])
    Br = np.vstack([d.Bd, f.B])
    Cr = np.hstack([d.Cd, np.zeros((d.Cd.shape[0], nf))])
    C1r = np.hstack([problem.C1d, np.zeros((problem.C1d.shape[0], nf))])
    meta = {**problem.metadata, "force_filter": {"cutoff": float(cutoff), "order": int(order), "first_state": nd}}
    return replace(problem, desired=DesiredAdmittance(Ar, Br, Cr), C1d=C1r, metadata=meta)


def same_structure(nominal: AdmittanceProblem, rebuilt: AdmittanceProblem) -> AdmittanceProblem:
    """``rebuilt`` (a plant rebuilt from the mechanics) with the force filter of ``nominal``, if it has one.

    Parameters
    ----------
    nominal
        The problem whose structure to keep.
    rebuilt
        A problem built from perturbed mechanics without the filter.
    """
    f = force_filter_of(nominal)
    if f is None or force_filter_of(rebuilt) is not None:
        return rebuilt
    return with_force_filter(rebuilt, f["cutoff"], f["order"])
