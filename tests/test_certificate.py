"""The certified lower bound of (14) is a valid bound: checked against an independent solve of its own program.

:func:`admittance.feedforward.certificate.certify` bounds (14) from below through weak duality on a
frequency-sampled relaxation, with the solver's multipliers purified and repaired
(:func:`~admittance.feedforward.certificate.dual_bound`). The bound is only worth something if it is
below the relaxation's optimal value whatever the multipliers: here the same program (the same
constraint blocks, after :func:`~admittance.feedforward.certificate.rounding_safe`) is solved again
by CVXOPT through cvxpy (another interior-point code, another modelling path), and the bound from
the toolkit's multipliers, and from deliberately spoiled ones, must not exceed that value. The
relaxation's value is in turn below the achieved exact norm (a relaxation of (14)).
"""

import numpy as np
import pytest

from admittance.feedforward.certificate import certify, dual_bound
from admittance.feedforward.channels import lift, whitening
from admittance.feedforward.design import feedforward_design
from admittance.feedforward.restoration import evaluate
from admittance.nominal import h2_design
from test_properties_wide import CASES, wide_robot

cp = pytest.importorskip("cvxpy")
pytest.importorskip("cvxopt")

_CASES = {c.values[0]: c.values for c in CASES}

#: Accuracy of CVXOPT's optimal value at its default tolerances (measured on these programs: its value and
#: Clarabel's primal differ by 1e-7 relative, and the toolkit's bound sits 2e-7 below CVXOPT's value).
CVX_RTOL = 1e-7


def _cvx_value(blocks, pphi):
    """min t over the blocks, by CVXOPT (cvxpy; its default tolerances, relative gap about 1e-7: tighter ones
    stall on these programs); and the solver's status."""
    x = cp.Variable(1 + pphi)
    cons = []
    for b in blocks:
        coef = np.concatenate([b.St[None], b.Sphi])
        S = b.S0 + sum(x[i] * coef[i] for i in range(1 + pphi))
        if b.kind == "psd":
            cons.append(0.5 * (S + S.T) >> 0)
        elif b.kind == "soc":
            cons.append(cp.SOC(S[0], S[1:]))
        elif b.kind == "nonneg":
            cons.append(S >= 0)
        else:  # the certificate's equalities hold to their allowance at the optimum of (14)
            cons += [S <= b.allowance, S >= -b.allowance]
    prob = cp.Problem(cp.Minimize(x[0]), cons)
    prob.solve(solver="CVXOPT")
    return prob.value, prob.status


def _certificate(seed):
    problem = wide_robot(*_CASES[seed])
    F = h2_design(problem).F
    d = feedforward_design(problem, F)
    ch1, ch2 = lift(problem, F)
    M = whitening(ch1, ch2)
    ch1, ch2 = ch1.reparametrize(M), ch2.reparametrize(M)
    theta = np.r_[d.Fd.ravel(order="F"), d.Fw2.ravel(order="F")]
    phi = np.linalg.lstsq(M, theta, rcond=None)[0]
    ev = evaluate(problem, F, M @ phi)
    # accept = 0: the sampled relaxation is solved even where model matching is tight.
    lb = certify(problem, F, ch1, ch2, phi, ev, (), (), accept=0.0)
    return lb, phi, ev, ch1


@pytest.mark.slow
@pytest.mark.parametrize("seed", [2037, 2058, 2060])
def test_dual_bound_is_below_an_independent_solve_of_its_relaxation(seed):
    """Seeds: two-joint robots where the solver stops early (Clarabel "AlmostSolved") and the bound needs
    the purified multipliers to reach the 1e-6 target."""
    lb, phi, ev, ch1 = _certificate(seed)
    rel = lb.relaxation
    assert rel is not None and rel.solution.phi is not None
    value, status = _cvx_value(rel.blocks, phi.size)
    assert status in ("optimal", "optimal_inaccurate"), status
    # The relaxation is one of (14): its value is at most the achieved exact norm (to the solvers' accuracy).
    assert value <= ev.hinf * (1 + 1e-8)
    bound = dual_bound(rel.blocks, rel.solution.duals, phi, ev.hinf, list(rel.norm_frequencies), ch1)
    # CVXOPT's value is accurate to about 1e-7 (relative): a bound above it by more is not a bound.
    assert bound <= value * (1 + CVX_RTOL), f"bound {bound:.12g} above the relaxation's value {value:.12g}"
    assert lb.value <= ev.hinf
    # The bound is tight: within the gap target of the relaxation's value.
    assert bound >= value - 1e-6 * abs(value)
    # Weak duality holds for any multipliers: spoiled ones (scaled, noisy, some dropped) give smaller bounds,
    # never larger than the optimum.
    rng = np.random.default_rng(seed)
    for _ in range(4):
        spoiled = []
        for Z in rel.solution.duals:
            Z = np.asarray(Z, dtype=float)
            noise = rng.standard_normal(Z.shape) * 1e-4 * float(np.abs(Z).max(initial=0.0))
            if Z.ndim == 2:
                noise = noise + noise.T
            spoiled.append(Z * rng.uniform(0.5, 1.5) + noise if rng.uniform() > 0.1 else 0 * Z)
        b = dual_bound(rel.blocks, spoiled, phi, ev.hinf, list(rel.norm_frequencies), ch1)
        assert b <= value * (1 + CVX_RTOL)


@pytest.mark.slow
def test_bound_from_the_cutting_plane_programs_multipliers_is_below_an_independent_solve():
    """The certificate's first try: the multipliers of the exchange method's last untightened program.

    A coupled 3-joint robot (``tests/_problems.random_robot(6, 3)``) whose model-matching bound is not
    tight, so that the bound comes from that program (made rounding-safe at the returned gains); it must
    lie below CVXOPT's value of the same (loosened) program and that value below the achieved norm.
    """
    from _problems import random_robot
    from admittance.feedforward.certificate import REUSED_SOURCE
    from admittance.feedforward.drivers import design_cutting_plane

    problem = random_robot(6, 3, False)
    F = h2_design(problem).F
    ch1, ch2 = lift(problem, F)
    M = whitening(ch1, ch2)
    ch1, ch2 = ch1.reparametrize(M), ch2.reparametrize(M)
    result = design_cutting_plane(problem, F, ch1, ch2, M, 1e-7, 60)
    assert result.relaxation is not None
    lb = certify(problem, F, ch1, ch2, result.phi, result.ev, result.norm_frequencies,
                 result.passivity_frequencies, accept=1e-7, previous=result.relaxation)
    assert lb.source == REUSED_SOURCE
    rel = lb.relaxation
    value, status = _cvx_value(rel.blocks, result.phi.size)
    assert status in ("optimal", "optimal_inaccurate"), status
    assert value <= result.ev.hinf * (1 + 1e-8)
    assert lb.value <= value * (1 + CVX_RTOL), f"bound {lb.value:.12g} above the relaxation's value {value:.12g}"
    assert lb.value >= result.ev.hinf * (1 - 1e-6)  # and it certifies the target gap
