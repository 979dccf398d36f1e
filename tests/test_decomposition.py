"""Decoupled problems: (14) block by block (admittance.decomposition), against the undivided solution."""

import numpy as np
import pytest

from _problems import random_robot
from admittance.builders import joints_problem
from admittance.decomposition import split_feedforward
from admittance.examples import chain, paper
from admittance.feedforward import feedforward_design
from admittance.nominal import h2_design


def _rotated_chain(k, seed):
    """``chain(k)`` in random orthogonal joint coordinates: no block structure visible in the matrices."""
    p = chain(k)
    mech = p.metadata["mechanics"]
    Q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((k, k)))
    rot = {name: Q.T @ np.asarray(mech[name]) @ Q for name in
           ("inertia", "damping", "stiffness", "desired_inertia", "desired_damping", "desired_stiffness")}
    return joints_problem(rot["inertia"], rot["damping"], rot["stiffness"], rot["desired_inertia"],
                          rot["desired_damping"], rot["desired_stiffness"], noise=0.01, position_weight=1000.0,
                          velocity_weight=10.0, effort_weight=1.0)


@pytest.mark.parametrize("k", [2, 4, 7])
def test_chain_splits_into_joints(k):
    p = chain(k)
    s = split_feedforward(p, h2_design(p).F)
    assert s is not None and len(s.blocks) == k
    assert all(b.x.size == 2 and b.u.size == 1 and b.w.size == 1 and b.z.size == 3 for b in s.blocks)
    assert s.coupling < 1e-9
    for V in (s.Vx, s.Vu, s.Vw, s.Vz):
        np.testing.assert_allclose(V.T @ V, np.eye(V.shape[0]), atol=1e-12)


def test_detection_does_not_depend_on_coordinates():
    # The same chain seen in rotated joint coordinates (dense matrices) splits the same way.
    p = _rotated_chain(3, seed=2)
    assert np.abs(p.plant.A[3:, :3]).min() > 1e-3  # dense: nothing visible
    s = split_feedforward(p, h2_design(p).F)
    assert s is not None and len(s.blocks) == 3


def test_coupled_problems_do_not_split():
    assert split_feedforward(paper(), h2_design(paper()).F) is None
    p = random_robot(3, 2, False)
    assert split_feedforward(p, h2_design(p).F) is None


@pytest.mark.slow
@pytest.mark.parametrize("k", [2, 3])
def test_split_design_equals_the_undivided_optimum(k):
    # The blocks' optima assemble into the optimum of the whole problem: same exact norm as the
    # undivided program, passive by the exact test, and certified by the largest block lower bound.
    p = _rotated_chain(k, seed=k)
    F = h2_design(p).F
    whole = feedforward_design(p, F, split=False)
    parts = feedforward_design(p, F)
    assert "independent blocks" in parts.note and "decoupled blocks" in parts.solver
    assert parts.passive and whole.passive
    assert abs(parts.hinf_z1w2 - whole.hinf_z1w2) <= 1e-6 * whole.hinf_z1w2
    assert parts.lower_bound <= parts.hinf_z1w2 * (1 + 1e-8)
    assert parts.gap < 1e-5
    # The lower bound of the split design is also below the undivided optimum (it bounds any gains).
    assert parts.lower_bound <= whole.hinf_z1w2 * (1 + 1e-8)


@pytest.mark.slow
def test_assembled_gains_are_block_diagonal_in_the_split_coordinates():
    p = chain(3)
    F = h2_design(p).F
    s = split_feedforward(p, F)
    d = feedforward_design(p, F)
    Fd = s.Vu.T @ d.Fd @ s.Vx
    for b in s.blocks:
        others = np.setdiff1d(np.arange(p.plant.n), b.x)
        assert np.abs(Fd[np.ix_(b.u, others)]).max() <= 1e-9 * np.abs(Fd).max()
