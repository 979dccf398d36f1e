"""The deployed loop's analysis (issue #23, item 2): rebuilt independently of admittance.envelope.

The coupled loop is rebuilt here from the paper joint's physical parameters (README: m = 1.2,
b = 7.232, k = 10; the environment's mass simply adds to the robot's), discretized with
``scipy.signal.cont2discrete``, and interconnected step by step with the controller, the held
input and the delay; the port's energy is integrated as ``sum w * (q(t+h) - q(t))`` over fine
steps, with no use of the library's lifting.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from scipy import signal

from admittance._lti import SS, Sampled
from admittance.envelope import (
    Deployment,
    EnvironmentBox,
    box_stability,
    lifted_port,
    port_passivity,
    spectral_radius,
    stability_limit,
    zwidth_map,
)
from admittance.examples import paper
from admittance.exceptions import InvalidInputError

M_ROBOT, B_ROBOT, K_ROBOT = 1.2, 7.232, 10.0  # the paper's joint (reference README)
RATE = 1000.0
T = 1.0 / RATE


# --------------------------------------------------------------------------------------------
# The independent rebuild.
# --------------------------------------------------------------------------------------------

def rebuild(K: SS, mh: float = 0.0, dh: float = 0.0, kh: float = 0.0, delay: int = 0,
            cutoff: float | None = None, order: int = 2, period: float = T) -> np.ndarray:
    """Transition matrix of the sampled loop: joint + environment in continuous time, ZOH, delay, controller."""
    mt = M_ROBOT + mh
    Ac = np.array([[0.0, 1.0], [-(K_ROBOT + kh) / mt, -(B_ROBOT + dh) / mt]])
    Bc = np.array([[0.0], [1.0 / mt]])
    # force on the robot w2 = -(mh q'' + dh q' + kh q), q'' = Ac[1] x + u / mt
    Cw = -(mh * Ac[1] + np.array([kh, dh]))[None, :]
    Dw = np.array([[-mh / mt]])
    if cutoff is not None:
        b, a = signal.butter(order, 2 * math.pi * cutoff, analog=True)
        Af, Bf, Cf, _ = signal.tf2ss(b, a)
        nf = Af.shape[0]
        A = np.block([[Ac, np.zeros((2, nf))], [Bf @ Cw, Af]])
        B = np.vstack([Bc, Bf @ Dw])
        C = np.block([[np.array([[1.0, 0.0]]), np.zeros((1, nf))], [np.zeros((1, 2)), Cf]])
        D = np.zeros((2, 1))
    else:
        A, B = Ac, Bc
        C = np.vstack([[1.0, 0.0], Cw])
        D = np.vstack([[0.0], Dw])
    Ad, Bd, *_ = signal.cont2discrete((A, B, C, D), period, method="zoh")
    Ak, Bk, Ck, Dk = K
    nx, ns = Ad.shape[0], Ak.shape[0]
    # state [x; s; a; up]: a = input applied now (delay 1), up = input applied over the last sample
    nz = nx + ns + 2

    def step(z: np.ndarray) -> np.ndarray:
        x, s, a, up = z[:nx], z[nx:nx + ns], z[nx + ns:nx + ns + 1], z[nx + ns + 1:]
        meas = C @ x + D @ up  # sampled just before the new input
        u = Ck @ s + Dk @ meas
        applied = u if delay == 0 else a
        return np.concatenate([Ad @ x + Bd @ applied, Ak @ s + Bk @ meas, u, applied])

    return np.column_stack([step(e) for e in np.eye(nz)])


def rho(A: np.ndarray) -> float:
    return float(np.abs(np.linalg.eigvals(A)).max())


def random_controller(seed: int) -> SS:
    rng = np.random.default_rng(seed)
    return SS(0.9 * np.eye(2) + 0.05 * rng.standard_normal((2, 2)), rng.standard_normal((2, 2)),
              rng.standard_normal((1, 2)), np.array([[-50.0 * rng.random(), 3.0 * rng.random()]]))


def wall(stiffness: float, damping: float) -> SS:
    """Colgate's virtual wall u = -K q[k] - B (q[k] - q[k-1]) / T (position only, no force)."""
    return SS(np.zeros((1, 1)), np.array([[1.0, 0.0]]), np.array([[damping / T]]),
              np.array([[-stiffness - damping / T, 0.0]]))


@pytest.fixture(scope="module")
def deployed() -> SS:
    """The paper's design exported at 1 kHz: the deployed controller (what issue #23 measured)."""
    import admittance
    from admittance.export import deploy

    d = deploy(admittance.design(paper()), RATE)
    return SS(d.A, d.B, d.C, d.D)


def test_the_rebuild_is_the_paper_joint():
    P = paper().plant
    np.testing.assert_allclose(P.A, [[0, 1], [-K_ROBOT / M_ROBOT, -B_ROBOT / M_ROBOT]], rtol=1e-12)
    np.testing.assert_allclose(P.B2, [[0], [1 / M_ROBOT]], rtol=1e-12)
    np.testing.assert_allclose(P.B3, P.B2, rtol=1e-12)


@pytest.mark.parametrize("delay", [0, 1])
@pytest.mark.parametrize("cutoff", [None, 80.0])
@pytest.mark.parametrize("env", [(0.0, 0.0, 0.0), (0.3, 0.0, 0.0), (0.0, 2.0, 500.0), (0.7, 4.0, 3e3)])
def test_spectral_radius_matches_an_independent_rebuild(delay, cutoff, env):
    dep = Deployment(RATE, delay, cutoff, 2)
    for seed in (0, 1):
        K = random_controller(seed)
        mine = spectral_radius(paper(), K, dep, *env)
        assert mine == pytest.approx(rho(rebuild(K, *env, delay=delay, cutoff=cutoff)), rel=1e-9)


def test_a_sampled_controller_at_another_rate_is_refused():
    K = random_controller(0)
    with pytest.raises(InvalidInputError, match="sampled at 500 Hz"):
        spectral_radius(paper(), Sampled(K, 1 / 500.0), Deployment(RATE), mass=0.1)
    assert spectral_radius(paper(), Sampled(K, T), Deployment(RATE), mass=0.1) == pytest.approx(
        rho(rebuild(K, 0.1)), rel=1e-9)


def test_the_sweep_uses_the_same_loop():
    from admittance.sweep.evaluate import sampled_coupled_loop
    from admittance.sweep.plant import Environment

    K = random_controller(2)
    env = Environment.from_params({"env_mass": 0.4, "env_damping": 1.0, "env_stiffness": 200.0}, 1)
    assert rho(sampled_coupled_loop(paper(), K, env, RATE)) == pytest.approx(rho(rebuild(K, 0.4, 1.0, 200.0)), rel=1e-9)


@pytest.mark.slow
def test_issue_23_spectral_radii(deployed):
    # Reference values: issue #23 ("A limb on the sensor", "Stiff contact"), measured by an independent rebuild of
    # the exported paper controller at 1 kHz, no delay, no filter; rtol half a unit of the last printed digit.
    dep = Deployment(RATE)
    for mh, ref, rtol in ((0.39, 0.99885, 5e-6 / 0.99885), (0.41, 1.034, 5e-4), (0.5, 1.19, 5e-3 / 1.19),
                          (1.0, 1.85, 5e-3 / 1.85)):
        assert spectral_radius(paper(), deployed, dep, mass=mh) == pytest.approx(ref, rel=rtol)
        assert rho(rebuild(deployed, mh)) == pytest.approx(ref, rel=rtol)
    assert spectral_radius(paper(), deployed, dep, stiffness=1e4) == pytest.approx(1.005, rel=5e-4)


# --------------------------------------------------------------------------------------------
# The declared envelope.
# --------------------------------------------------------------------------------------------

def test_bad_envelopes_are_refused():
    with pytest.raises(InvalidInputError, match="0 <= low <= high"):
        EnvironmentBox(mass=(1.0, 0.5), damping=(0, 1), stiffness=(0, 1))
    with pytest.raises(InvalidInputError, match="one per port"):
        EnvironmentBox(mass=[(0, 1), (0, 1)], damping=(0, 1), stiffness=(0, 1))
    with pytest.raises(InvalidInputError, match="delay_samples"):
        Deployment(RATE, delay_samples=2)
    with pytest.raises(InvalidInputError, match="rate"):
        Deployment(-1.0)
    with pytest.raises(InvalidInputError, match="hold"):
        Deployment(RATE, hold="foh")
    with pytest.raises(InvalidInputError, match="ports"):
        box_stability(paper(), random_controller(0), Deployment(RATE),
                      EnvironmentBox.uniform(2, mass=(0, 1)))


# --------------------------------------------------------------------------------------------
# Coverage of the box, against a dense grid.
# --------------------------------------------------------------------------------------------

def grid_radii(K: SS, box: EnvironmentBox, points: int) -> np.ndarray:
    axes = [np.linspace(lo, hi, points if hi > lo else 1) for lo, hi in (box.mass[0], box.damping[0], box.stiffness[0])]
    return np.array([rho(rebuild(K, m, d, k)) for m in axes[0] for d in axes[1] for k in axes[2]])


def test_a_certified_box_has_no_unstable_grid_point_and_an_unstable_one_is_named():
    K = wall(3000.0, 1.0)
    box = EnvironmentBox(mass=(0.0, 0.5), damping=(0.0, 0.0), stiffness=(0.0, 50.0))
    res = box_stability(paper(), K, Deployment(RATE), box, max_cells=400)
    assert res.verdict == "stable", res.describe()
    assert grid_radii(K, box, 25).max() < 1.0
    # A spring this stiff makes the wall unstable: the box is not certified, and the named point is unstable.
    K2 = wall(15000.0, 0.0)
    box2 = EnvironmentBox(mass=(0.0, 0.0), damping=(0.0, 0.0), stiffness=(0.0, 2000.0))
    assert grid_radii(K2, box2, 41).max() > 1.0
    res2 = box_stability(paper(), K2, Deployment(RATE), box2, max_cells=400)
    assert res2.verdict == "unstable"
    m, d, k = res2.unstable_point
    assert rho(rebuild(K2, m[0], d[0], k[0])) == pytest.approx(res2.unstable_radius, rel=1e-9) and res2.unstable_radius > 1


def test_too_few_cells_is_undecided_not_stable():
    K = wall(3000.0, 1.0)
    box = EnvironmentBox(mass=(0.0, 0.5), damping=(0.0, 0.0), stiffness=(0.0, 50.0))
    res = box_stability(paper(), K, Deployment(RATE), box, max_cells=3)
    assert res.verdict == "undecided" and res.undecided and "undecided" in res.describe()


@pytest.mark.slow
def test_paper_limb_box_certified_against_a_dense_grid(deployed):
    dep = Deployment(RATE)
    ok = EnvironmentBox(mass=(0.0, 0.3), damping=(0.0, 0.0), stiffness=(0.0, 0.0))
    res = box_stability(paper(), deployed, dep, ok)
    assert res.verdict == "stable", res.describe()
    assert grid_radii(deployed, ok, 301).max() < 1.0
    stiff = EnvironmentBox(mass=(0.0, 0.0), damping=(0.0, 0.0), stiffness=(0.0, 100.0))
    assert box_stability(paper(), deployed, dep, stiff).verdict == "stable"
    assert grid_radii(deployed, stiff, 101).max() < 1.0
    bad = EnvironmentBox(mass=(0.0, 0.5), damping=(0.0, 5.0), stiffness=(0.0, 1e3))
    res = box_stability(paper(), deployed, dep, bad)
    assert res.verdict == "unstable" and res.unstable_radius > 1
    m, d, k = res.unstable_point
    assert rho(rebuild(deployed, m[0], d[0], k[0])) > 1


# --------------------------------------------------------------------------------------------
# Passivity of the physical port, against Colgate's virtual wall and a fine-step energy balance.
# --------------------------------------------------------------------------------------------

def port_energy(K: SS, forces: np.ndarray, substeps: int, force_sampled: bool = True) -> np.ndarray:
    """Cumulative port energy ``∫ w2 v dt`` from rest: the joint integrated exactly over ``substeps`` per sample.

    ``forces`` is ``(samples, substeps)``: the force over each sub-step; the controller samples ``q(t_k)``
    and the force of the first sub-step, and its ``u`` is held over the sample (no delay).
    """
    h = T / substeps
    Ac = np.array([[0.0, 1.0], [-K_ROBOT / M_ROBOT, -B_ROBOT / M_ROBOT]])
    Bc = np.array([[0.0, 0.0], [1 / M_ROBOT, 1 / M_ROBOT]])  # inputs [w2, u]
    Ad, Bd, *_ = signal.cont2discrete((Ac, Bc, np.eye(2), np.zeros((2, 2))), h, method="zoh")
    Ak, Bk, Ck, Dk = K
    x, s = np.zeros(2), np.zeros(Ak.shape[0])
    energy, out = 0.0, []
    for row in forces:
        meas = np.array([x[0], row[0] if force_sampled else 0.0])
        u = float((Ck @ s + Dk @ meas)[0])
        s = Ak @ s + Bk @ meas
        for w in row:
            x1 = Ad @ x + Bd @ np.array([w, u])
            energy += w * (x1[0] - x[0])  # ∫ w v dt = w (q(t+h) - q(t)) for a held w
            x = x1
            out.append(energy)
    return np.array(out)


# Colgate & Schenkel (1997): the sampled virtual wall K + B (1 - 1/z)/T on a mass with physical damping b is
# passive (for continuous forces, ZOH on u) if and only if b > K T / 2 + |B|.
WALL_B = 3.0
WALL_K = 2 * (B_ROBOT - WALL_B) / T


def test_wall_port_passivity_matches_colgate_schenkel():
    dep = Deployment(RATE)
    inside = port_passivity(paper(), wall(0.9 * WALL_K, WALL_B), dep)
    assert inside.verdict == "passive", inside.describe()
    outside = port_passivity(paper(), wall(1.5 * WALL_K, WALL_B), dep)
    assert outside.stable and outside.verdict == "not passive", outside.describe()
    assert "extracts energy" in outside.describe()


def test_passive_wall_never_returns_energy():
    rng = np.random.default_rng(3)
    K = wall(0.9 * WALL_K, WALL_B)
    forces = np.repeat(rng.standard_normal((1500, 8)), 4, axis=1)  # held over T/8, integrated at T/32
    E = port_energy(K, forces, 32)
    assert E.min() >= -1e-12 * np.abs(E).max()


def lifted_worst_input(K: SS, N: int, periods: int, margin_freq: float) -> np.ndarray:
    G = lifted_port(paper(), K, Deployment(RATE), N)
    z = np.exp(1j * margin_freq * T)
    Gz = G.C @ np.linalg.solve(z * np.eye(G.A.shape[0]) - G.A, G.B) + G.D
    lam, V = np.linalg.eigh(Gz + Gz.conj().T)
    v = V[:, 0]
    k = np.arange(periods)
    return np.real(v[None, :] * np.exp(1j * margin_freq * T * k)[:, None]), float(lam[0])


def test_non_passive_wall_returns_energy():
    res = port_passivity(paper(), wall(1.5 * WALL_K, WALL_B), Deployment(RATE))
    N = res.subsamples[-1]
    forces, lam = lifted_worst_input(wall(1.5 * WALL_K, WALL_B), N, 6000, res.frequencies[-1])
    assert lam < 0
    E = port_energy(wall(1.5 * WALL_K, WALL_B), forces, N)
    assert E[-1] < 0 and E.min() < 0


@pytest.mark.slow
def test_paper_port_is_not_passive_and_a_force_extracts_energy(deployed):
    res = port_passivity(paper(), deployed, Deployment(RATE))
    assert res.verdict == "not passive" and res.stable
    N, w = res.subsamples[-1], res.frequencies[-1]
    forces, lam = lifted_worst_input(deployed, N, 12000, w)
    E = port_energy(deployed, forces, N)
    supplied = np.cumsum((forces ** 2).ravel()) * T / N  # ∫ w^2 dt
    assert E[-1] < 0
    # In steady state the energy falls at the rate the lifted margin predicts: E ~ (lam / 2) ∫ w^2 dt.
    half = E.size // 2
    slope = (E[-1] - E[half]) / (supplied[-1] - supplied[half])
    assert slope == pytest.approx(lam / 2, rel=0.05)


def test_the_force_sample_is_not_bounded_without_a_filter():
    # A controller that feeds the sampled force forward: without a filter the lifted margin falls as N grows.
    K = SS(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), np.array([[0.0, 0.5]]))
    m = [port_passivity(paper(), K, Deployment(RATE), subsamples=(N,)).margin for N in (2, 4, 8)]
    assert m[0] > m[1] > m[2] and m[2] < 0


# --------------------------------------------------------------------------------------------
# The Z-width map.
# --------------------------------------------------------------------------------------------

def test_zwidth_map_agrees_with_the_rebuild_and_draws(tmp_path):
    K = wall(3000.0, 1.0)
    box = EnvironmentBox(mass=(0.0, 0.5), damping=(0.0, 1.0), stiffness=(0.0, 500.0))
    z = zwidth_map(paper(), K, Deployment(RATE), np.linspace(0, 1, 4), np.linspace(0, 3e4, 5), (0.0, 1.0), box)
    assert z.spectral_radius.shape == (2, 4, 5)
    for a, i, j in ((0, 0, 0), (1, 3, 4), (0, 2, 1)):
        assert z.spectral_radius[a, i, j] == pytest.approx(
            rho(rebuild(K, z.mass[i], z.damping[a], z.stiffness[j])), rel=1e-9)
    from admittance.envelope.plots import plot_zwidth

    fig = plot_zwidth(z, mass_unit="kg m^2", stiffness_unit="N m/rad")
    fig.savefig(tmp_path / "z.png")
    assert (tmp_path / "z.png").stat().st_size > 0


@pytest.mark.slow
def test_paper_limb_and_contact_limits(deployed):
    dep = Deployment(RATE)
    mlim = stability_limit(paper(), deployed, dep, "mass", 2.0)
    assert 0.39 < mlim < 0.41  # issue #23: stable at 0.39, unstable at 0.41
    assert rho(rebuild(deployed, mlim * 0.999)) < 1 < rho(rebuild(deployed, mlim * 1.001))
    klim = stability_limit(paper(), deployed, dep, "stiffness", 2e4)
    assert rho(rebuild(deployed, kh=klim * 0.999)) < 1 < rho(rebuild(deployed, kh=klim * 1.001))
    t = time.perf_counter()
    zwidth_map(paper(), deployed, dep, np.linspace(0, 1, 50), np.linspace(0, 2e4, 50))
    assert time.perf_counter() - t < 10.0  # issue #23's target for a 50 x 50 map


# --------------------------------------------------------------------------------------------
# The coordinates in which the force map is linear (coverage.py) and the physical ones give one verdict.
# --------------------------------------------------------------------------------------------

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=200, deadline=None)
@given(st.floats(0.0, 3.0), st.floats(0.0, 2.0), st.floats(0.0, 10.0), st.floats(0.0, 5.0), st.floats(0.0, 1e3),
       st.floats(0.0, 1e3), st.floats(0.1, 5.0), st.tuples(st.floats(0, 1), st.floats(0, 1), st.floats(0, 1)))
def test_the_image_box_contains_every_environment_of_the_cell(m, hm, d, hd, k, hk, g, t):
    from admittance.envelope.coverage import _image, _physical

    c, h, gg = np.array([m + hm, d + hd, k + hk]), np.array([hm, hd, hk]), np.array([g])
    cl, hl = _image(c, h, gg)
    p = c - h + 2 * h * np.array(t)  # a point of the cell
    nu = 1 / (1 + g * p[0])
    x = np.array([p[0] * nu, p[1] * nu, p[2] * nu])  # its coordinates (a, e, f)
    assert np.all(x >= cl - hl - 1e-12 * (1 + abs(x))) and np.all(x <= cl + hl + 1e-12 * (1 + abs(x)))
    np.testing.assert_allclose(_physical(x, gg), p, rtol=1e-9, atol=1e-9)


def test_linear_coordinates_give_the_force_map_and_the_physical_verdict(monkeypatch, deployed):
    """The force map at (a, e, f) is the physical one; both coverings certify the same box (and the grid agrees)."""
    from admittance.envelope import coverage
    from admittance.envelope.loop import SampledCoupledLoop

    loop = SampledCoupledLoop(paper(), deployed, Deployment(RATE), stiffness=True, mass=True)
    g = coverage._linear_gains(loop)
    assert g is not None and g[0] == pytest.approx(1 / M_ROBOT)
    m, d, k = 0.7, 2.0, 300.0
    nu = 1 / (1 + g[0] * m)
    pc = loop.pieces
    np.testing.assert_allclose(-(m * nu * pc.Va + d * nu * pc.Vv + k * nu * pc.Vp), loop.force_map(m, d, k),
                               rtol=1e-12, atol=1e-12)
    box = EnvironmentBox(mass=(0.0, 0.3), damping=(0.0, 0.0), stiffness=(0.0, 50.0))
    lin = box_stability(paper(), deployed, Deployment(RATE), box, max_cells=3000)  # measured: 557 cells
    monkeypatch.setattr(coverage, "_linear_gains", lambda loop: None)
    phys = box_stability(paper(), deployed, Deployment(RATE), box, max_cells=3000)  # 847 cells
    assert lin.verdict == phys.verdict == "stable", (lin.describe(), phys.describe())
    assert lin.evaluated < phys.evaluated  # the linear coordinates' remainder is second order in the exponential only
    assert grid_radii(deployed, box, 21).max() < 1.0
