"""Inside the accepted ranges of :mod:`admittance.limits` the design is right; just outside, one clear refusal.

Issue 12, item 4: an inertia of 1e-6 and an effort weight of 1e-6 were inside the accepted range but refused
("cutting-plane found no exactly passive gains"). The inertia now designs (the lifted realization of (14) no
longer drops the desired model's states as unobservable when ``A`` is 1e7: its staircase is also run on the
balanced matrix); below ``INERTIA_MIN`` and above ``WEIGHT_RATIO_MAX`` the input is refused with the reason.
Each design is checked on the nominal loop (15) rebuilt from the returned gains (:func:`_checked`).
"""

import numpy as np
import pytest

from admittance import design, joint_problem
from admittance._lti import frequency_response
from admittance.analysis import hinf_norm, passivity
from admittance.closedloop import nominal_maps
from admittance.exceptions import InvalidInputError
from admittance.feedforward.channels import lift
from admittance.limits import INERTIA_MIN, WEIGHT_RATIO_MAX
from admittance.nominal import h2_design

PAPER = dict(inertia=1.2, damping=7.232, stiffness=10.0, desired_inertia=0.24, desired_damping=1.4464,
             desired_stiffness=2.0, gamma="optimal")


def _checked(**kw):
    """Design, then check the guarantees on the nominal loop (15) rebuilt from the returned gains.

    Not on the complete closed loop with the observer and ``Q``: at these extremes its 12-state
    realization holds entries of 1e7 to 1e9 and evaluates the structural zero ``T_z2w2(0) = 0`` with a
    rounding error of about 4e-7 (inertia 1e-6), beyond the exact passivity test's tolerance; its norm
    agrees with the design's to about 1e-6 only (inertia 1e-5, effort weight 1e-4). The design's own
    checks of that loop (Theorem 2, the admittance's exact test) hold.
    """
    problem = joint_problem(**{**PAPER, **kw})
    d = design(problem)
    ff = d.feedforward
    assert d.admittance_passivity.passive and d.theorem2.ok
    T1, T2 = nominal_maps(problem, d.nominal.F, ff.Fd, ff.Fw2)
    assert passivity(T2).passive
    h = hinf_norm(T1)[0]
    assert abs(h - ff.hinf_z1w2) <= 1e-7 * h
    assert ff.lower_bound <= h * (1 + 1e-9)
    assert (h - ff.lower_bound) / h <= 1e-6, ff.note
    return d


def test_inertia_at_the_lower_limit_designs():
    _checked(inertia=INERTIA_MIN)


def test_inertia_below_the_lower_limit_is_refused_with_the_reason():
    with pytest.raises(InvalidInputError, match=r"inertia = 5e-07 is outside the accepted range \[1e-06"):
        joint_problem(**{**PAPER, "inertia": 5e-7})


def test_lifted_channel_keeps_the_desired_model_states_of_a_fast_plant():
    """With inertia 1e-6, ``A`` holds 1e7 and the desired model moves at 1 rad/s; the lifted channel of
    ``z1`` must still equal the loop (15) for gains that use every state of ``x_d`` (the exact
    model-matching gains: ``Fd`` has a position entry of 1000)."""
    problem = joint_problem(**{**PAPER, "inertia": 1e-6})
    P, Dm = problem.plant, problem.desired
    F = h2_design(problem).F
    X = np.linalg.lstsq(P.B3, np.hstack([Dm.Ad - P.A, Dm.Bd - P.B2]), rcond=None)[0]
    Fd, Fw2 = X[:, :P.n] - F, X[:, P.n:]
    theta = np.r_[Fd.ravel(order="F"), Fw2.ravel(order="F")]
    ch1, _ = lift(problem, F)
    ws = np.logspace(-2, 3, 11)
    ref = frequency_response(nominal_maps(problem, F, Fd, Fw2)[0], ws)
    got = ch1.values(ws, theta)
    # Rounding of the lifted realization (entries 1e7, a cancelling position error weighted by 1000): 4e-6
    # relative; with the desired position state dropped the difference is of the size of the map.
    assert np.abs(got - ref).max() <= 1e-4 * np.abs(ref).max()


def test_effort_weight_of_1e_6_designs_with_tracking_weights_in_ratio():
    _checked(effort_weight=1e-6, position_weight=1.0, velocity_weight=1.0)


def test_effort_weight_at_the_ratio_limit_designs_and_past_it_is_refused():
    """Tightness of the ratio rule on the paper's joint (position weight 1000)."""
    _checked(effort_weight=1000.0 / WEIGHT_RATIO_MAX)
    with pytest.raises(InvalidInputError, match=r"effort weight = 1e-06 is too small next to the tracking weight 1000"):
        joint_problem(**{**PAPER, "effort_weight": 1e-6})
    with pytest.raises(InvalidInputError, match=r"ratio 1\.1e\+07 > 1e\+07"):
        joint_problem(**{**PAPER, "effort_weight": 1000.0 / WEIGHT_RATIO_MAX / 1.1})
