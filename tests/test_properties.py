"""The whole design on random problems (hypothesis): every guarantee measured on the closed loop.

Random problems are random robots in random coordinates: ``k`` joints with random symmetric positive
definite inertia, positive definite damping and symmetric (possibly indefinite: unstable) stiffness,
a random passive desired model, random full-rank weights and sensor noise, all seen through a random
state similarity ``x = T [q; q']``, so that every matrix is dense and nothing mechanical is visible to
the design. Assumptions 1-3 hold generically; the physics (force and velocity collocated) makes
passivity of ``T_z2w2`` reachable.
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from _problems import random_robot
from admittance import AdmittanceError, design
from admittance._lti import restrict_states
from admittance.analysis import hinf_norm, passivity
from admittance.builders import joints_problem, state_space_problem
from admittance.closedloop import closed_loop, loop_states, subsystem


@st.composite
def problems(draw):
    seed = draw(st.integers(0, 2**31 - 1))
    # Up to 2 joints (4 states, 2 inputs per channel) in the default suite: from 3 joints (14) goes to
    # the cutting-plane method, seconds per design (see test_feedforward_three_joints below).
    k = draw(st.integers(1, 2))
    unstable = draw(st.booleans())
    problem = random_robot(seed, k, unstable)
    return problem, bool(np.linalg.eigvals(problem.plant.A).real.max() > 0)


@st.composite
def larger_problems(draw):
    seed = draw(st.integers(0, 2**31 - 1))
    unstable = draw(st.booleans())
    problem = random_robot(seed, 3, unstable)
    return problem, bool(np.linalg.eigvals(problem.plant.A).real.max() > 0)


@pytest.mark.slow
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems())
def test_design_guarantees_on_random_problems(drawn):
    _check_design_guarantees(*drawn)


# 3 joints (6 states, 3 inputs in every channel): (14) goes to the cutting-plane method (1-20 s per
# design), so fewer examples.
@pytest.mark.slow
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(larger_problems())
def test_design_guarantees_on_random_three_joint_robots(drawn):
    _check_design_guarantees(*drawn)


# 4 joints (8 states): 4-60 s per design, so two fixed draws (measured 4 s and 12 s) instead of a search.
@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_design_guarantees_on_random_four_joint_robots(seed):
    problem = random_robot(seed, 4, seed % 2 == 1)
    _check_design_guarantees(problem, None)


def _check_design_guarantees(problem, _unstable):
    d = design(problem, gamma="optimal", gamma_margin=0.05)
    P = problem.plant
    # Theorem 2 held to tolerance (design() raises otherwise); check the report anyway.
    assert d.theorem2.ok and all(c.relative <= c.tolerance * (1 + 1e-12) for c in d.theorem2.checks)
    # ||T_z1w1||_inf < gamma on the closed loop with the complete controller, rebuilt here.
    G = closed_loop(problem, d.controller)
    assert np.linalg.eigvals(G.A).real.max() < 0
    T11 = subsystem(G, slice(0, P.q3), slice(0, P.q1))
    # The desired model and the controller's copy of it are not driven by w1.
    val, _ = hinf_norm(restrict_states(T11, loop_states(problem, d.controller).feedback))
    assert val < d.robust.gamma
    # T_z2w2 passes the exact passivity test.
    T22 = subsystem(G, slice(P.q3, P.q3 + P.q2), slice(P.q1, P.q1 + P.q2))
    assert passivity(T22).passive
    # gamma_opt against slycot's SB10AD on random plants is tested in test_robust.py, with the
    # independent arbitration SB10AD needs (it is sometimes wrong); here: gamma_opt is tight.
    from admittance.robust import hinf_feasible

    assert hinf_feasible(problem, d.robust.gamma_opt * (1 + 1e-5))
    assert not hinf_feasible(problem, d.robust.gamma_opt * (1 - 1e-5))


def _degenerate_cases():
    m, b, k = 1.2, 7.232, 10.0
    base = joints_problem(m, b, k, 0.24, 1.4464, 2.0)
    mats = {**base.plant.matrices(), "Ad": base.desired.Ad, "Bd": base.desired.Bd}
    cases = {}
    # A lightly damped plant: poles (and the zeros of the loop) 1e-4 from the imaginary axis.
    cases["near-axis poles"] = state_space_problem(**{**mats, "A": [[0.0, 1.0], [-k / m, -1e-4]]})
    # Weights spanning 6 orders of magnitude.
    cases["weights over 6 decades"] = joints_problem(m, b, k, 0.24, 1.4464, 2.0, position_weight=1e5,
                                                     velocity_weight=1e-1, effort_weight=1e-1)
    # A nearly unweighted oscillation: Assumption 3 (i) almost fails.
    cases["nearly undetectable in z1"] = state_space_problem(
        **{**mats, "A": [[0.0, 1.0], [-k / m, 0.0]], "C1": [[1e-7, 0.0], [0.0, 0.0], [0.0, 0.0]]})
    # Very small sensor noise: R3 close to singular.
    cases["tiny sensor noise"] = joints_problem(m, b, k, 0.24, 1.4464, 2.0, noise=1e-7)
    return cases


# What each near-degenerate case does today: succeed with every guarantee verified, or refuse with a
# specific error. The refusals are documented limitations, not silent wrong answers:
# - weights over 6 decades: F reaches 1e5; the Theorem 2 residuals (2e-7 relative, rounding) are held
#   to the rounding level of those realizations (1.5e-4, verification.rounding_floor) and the design
#   succeeds (it refused with the fixed 1e-7 tolerance before);
# - nearly undetectable in z1: the Hamiltonian of (13) has eigenvalues within rounding of the axis.
EXPECTED = {
    "near-axis poles": None,
    "weights over 6 decades": None,
    "nearly undetectable in z1": "RiccatiError",
    "tiny sensor noise": None,
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(_degenerate_cases()))
def test_near_degenerate_problems_succeed_verified_or_fail_clearly(name):
    problem = _degenerate_cases()[name]
    try:
        d = design(problem, gamma="optimal")
    except AdmittanceError as exc:  # a specific, explained failure
        assert type(exc).__name__ == EXPECTED[name], (name, exc)
        assert str(exc).strip()
        return
    assert EXPECTED[name] is None, name
    assert d.theorem2.ok
    assert d.admittance_passivity.passive
    assert d.robust.hinf_z1w1 < d.robust.gamma


@pytest.mark.slow
def test_statespace_interoperability_round_trip():
    # A plant given as a named control.StateSpace gives the same design as the builder, and every
    # system of the result comes back as a control.StateSpace with the same frequency response.
    import control

    from admittance.builders import problem_from_statespace
    from admittance.examples import paper

    ref = paper()
    P = ref.plant
    B = np.hstack([P.B3, P.B1, P.B2])  # signals in another order than the paper's
    C = np.vstack([P.C3, P.Cd, P.C1])
    D = np.zeros((5, 4))
    D[0:1, 1:3] = P.D31
    D[2:5, 0:1] = P.D13
    G = control.ss(P.A, B, C, D, inputs=["u", "d", "n", "tau"], outputs=["y", "omega", "e1", "e2", "e3"])
    Y = control.ss(ref.desired.Ad, ref.desired.Bd, P.Cd, 0)
    problem = problem_from_statespace(G, Y, disturbance=["d", "n"], interaction="tau", control="u",
                                      performance=["e1", "e2", "e3"], measurement="y", passivity="omega",
                                      gamma=ref.gamma)  # the paper's 11, as ref (the default is "optimal")
    a, b = design(problem), design(ref)
    np.testing.assert_allclose(a.nominal.F, b.nominal.F, rtol=1e-12)
    assert abs(a.feedforward.hinf_z1w2 - b.feedforward.hinf_z1w2) <= 1e-9 * b.feedforward.hinf_z1w2
    systems = a.statespace()
    assert all(isinstance(s, control.StateSpace) for s in systems.values())
    K = systems["controller"]
    assert K.input_labels == ["y[0]", "w2[0]"] and K.output_labels == ["u[0]"]
    for w in (0.1, 3.0, 50.0):
        np.testing.assert_allclose(K(1j * w), a.controller(1j * w), rtol=1e-12)
