"""Cases from peers' own test suites (issue 21, section 7), each with its source.

The Riccati cases of the same survey (CAREX 11 and 14) are in ``tests/test_riccati.py``.
"""

import warnings

import control
import numpy as np
import pytest
import slycot

from admittance import AssumptionError, InvalidInputError
from admittance._lti import SS
from admittance.analysis import h2_norm, hinf_norm, passivity
from admittance.builders import state_space_problem
from admittance.nominal import h2_design
from admittance.robust import (
    central_closed_loop,
    central_controller,
    gamma_optimal,
    hinf_feasible,
    hinf_riccati,
    robust_design,
)

# ----------------------------------------------------------------------------- active suspension
# RobustAndOptimalControl.jl, test/test_hinf_design.jl ("Active suspension model", commit 1b49d9e,
# 2025-01-10): the generalized plant Ghinf with inputs [do, u] and outputs
# [err_scaled, e_scaled, uw_scaled, y]; there partitioned with u = [:u], y = [:y].

SUSP_A = np.array([
    [-0.0002624650388438681, -0.0007086326853279555, -5.514860214838735e-6, 5.392822831615305e-6,
     -0.00021941859259636337, 5.7367174759374515e-5, 2.716271789984803e-6, -5.207362655859199e-8],
    [0.0007085461243516112, -0.0015661701446945551, -3.6743299740329606e-5, 4.446857259890745e-5,
     -0.0012415813360395955, 0.00031572689863442214, 1.4919863256506027e-5, 3.774700671281847e-7],
    [-2.6688550308198786e-5, 0.00011969041716615464, -0.005470740837813468, -3.312837378399592,
     -0.0006648000498561453, 7.736877960108244e-5, 8.048249950431425e-5, -0.0007036720083433111],
    [2.6780262946570124e-5, -0.00012072390764621185, 3.3128423564838365, -0.005488882784039457,
     -5.4875578252832274e-5, -8.643382344753049e-5, 7.21668048337983e-5, 0.0006989710246561228],
    [-0.00021786003811079174, 0.0012362483346265432, 0.000518056606377057, -0.0002817704182696309,
     -0.010171435814673755, 0.005284664019198872, 0.00025699262090504574, 0.00017835246885565745],
    [-5.714887667033384e-6, 2.4538056618037784e-5, -0.0023358039105166465, 0.0023437022418646533,
     -8.220448017148232e-5, -0.014400492240553908, 3.3120788303644457, -0.485883016448181],
    [-3.43900972024107e-7, 1.4955212699039632e-6, -0.0001372374389515997, 0.0001350438735793037,
     -3.1648355641875196e-6, -3.313608890780306, -4.876599282157503e-5, -0.025115291089941788],
    [-0.000606695465422999, 0.0026543480323023747, -0.24781110296757258, 0.24863240120600844,
     0.020904866034982067, -2.9780981841413716, -0.1738223493687497, -994.9864755102109]])
SUSP_B = np.array([
    [-2.6916440270002493, -0.2554009951371452], [2.92286785112518, 0.22008351310595206],
    [0.0001087824228703122, -1.4605771184212994], [0.0003553184094320467, 1.4605799810748008],
    [-1.1361512541642613, 0.04015266842029391], [7.351988871983848e-5, -0.31162757907120153],
    [-5.5192817054244374e-5, -0.018134024020639343], [-1.4581188719236578e-5, -33.08054048313464]])
SUSP_C = np.array([
    [-1.6662263861541294e-5, 7.489883766321597e-5, -1.0325586314158979, -1.0325495438963512,
     -0.00018999604391594334, -0.0003438875147835997, 0.0072442285059155925, -5.8212476684194005e-8],
    [-2.703733193978162, -2.931128701591983, -0.0295545993317383, 0.030476380583964593,
     -1.13522384486694, 0.29547249708088114, 0.013984829519988138, -0.00014480521475524215],
    [2.0171842012718553e-5, -8.82532858129867e-5, 0.008266731048337915, -0.008239080945429876,
     -0.0006950217342690853, 0.09903294293255775, 0.005449445704509105, 33.08054048282091],
    [-0.0020128336425470905, 0.008817549966645846, -1.032553335277771, -1.0325399529992152,
     -0.06097714335767885, -0.00033892067271467107, 0.007148084470341972, -6.909583102265332e-8]])
SUSP_D = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 1.1], [0.001, 0.0]])

#: gamma_opt of the suspension: ours (bisection, rtol 1e-6, returns the feasible end) and SLICOT's SB10AD
#: (slycot.sb10ad job=1 from gamma 100, slycot 0.7.1: 9.999982349), which agree to 4e-7.
SUSP_GAMMA_OPT = 9.99998629
SB10AD_SUSP_GAMMA = 9.999982349108905


def suspension():
    n = SUSP_A.shape[0]
    return state_space_problem(SUSP_A, SUSP_B[:, :1], np.zeros((n, 1)), SUSP_B[:, 1:], SUSP_C[:3], SUSP_D[:3, 1:],
                               SUSP_C[3:], SUSP_D[3:, :1], np.zeros((1, n)), Ad=-np.eye(n), Bd=np.zeros((n, 1)))


@pytest.fixture(scope="module")
def susp():
    p = suspension()
    return p, gamma_optimal(p), h2_design(p)


def test_suspension_gamma_opt_agrees_with_sb10ad_and_the_peer_test_bound_is_wrong(susp):
    p, g, _ = susp
    np.testing.assert_allclose(g, SUSP_GAMMA_OPT, rtol=1e-6)
    np.testing.assert_allclose(g, SB10AD_SUSP_GAMMA, rtol=1e-6)
    # RobustAndOptimalControl.jl's test designs at gamma_rel = 1.02 and asserts gamma < 10.000042479470356 * 1.01,
    # i.e. gamma_opt < 10.1000429 / 1.02 = 9.90200: below the true optimum, where no controller exists.
    peer_bound = 10.000042479470356 * 1.01 / 1.02
    np.testing.assert_allclose(peer_bound, 9.902, rtol=1e-4)
    assert not hinf_feasible(p, peer_bound)
    assert not hinf_feasible(p, g * (1 - 1e-5)) and hinf_feasible(p, g * (1 + 1e-5))


# The relative gammas where hinf_riccati raised RiccatiError in the filter equation (17) before the fix
# (scipy: "eigenvalues too close to the imaginary axis"): the exact P2 is 0 (D31 square, so the filter's
# weight B1 (I - D31' R3^-1 D31) B1' vanishes), which the cross-term form leaves as rounding noise.
FAILED_BEFORE = (1.001, 1.002, 1.02, 1.1, 1.2, 1.5, 3.0, 4.0)


@pytest.mark.parametrize("rel", [1.02, 1.1, 3.0])
def test_suspension_central_controller_is_verified(susp, rel):
    p, g, nom = susp
    gamma = rel * g
    ric = hinf_riccati(p, gamma)
    assert ric.rho < gamma**2
    T = central_closed_loop(p, central_controller(p, ric))
    assert np.linalg.eigvals(T.A).real.max() < 0
    norm_cl = control.norm(control.ss(*T), "inf")  # SLICOT AB13DD, independent of our norm
    assert g * (1 - 1e-5) <= norm_cl < gamma
    rd = robust_design(p, nom, gamma)  # the complete controller (11), verified on its loop
    assert rd.hinf_z1w1 < gamma
    np.testing.assert_allclose(rd.hinf_z1w1, norm_cl, rtol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("rel", FAILED_BEFORE + (1.005, 1.01, 1.05, 2.0, 5.0))
def test_suspension_every_gamma_of_the_survey_designs(susp, rel):
    p, g, nom = susp
    rd = robust_design(p, nom, rel * g)
    assert rd.hinf_z1w1 < rd.gamma and np.all(rd.closed_loop_poles.real < 0)
    assert rd.hinf_z1w1 >= g * (1 - 1e-5)  # nothing beats the optimum


# ----------------------------------------------------------------------------- D21 = 0
# Slycot, slycot/tests/test_sb.py::test_sb10fd_2 (from python-control issue #367): SB10FD refuses it
# (SlycotArithmeticError); D21 = 0, so R3 = D31 D31' = 0 and the filter equations have no solution.


def sb10fd_example_2():
    A = np.array([[-1.0, 0.0, 0.0], [0.0, -12.0, -5.0], [0.0, 4.0, 0.0]])
    B = np.array([[2.0, 0.0], [0.0, 0.5], [0.0, 0.0]])
    C = np.array([[-0.5, 0.0, -0.5], [0.0, 0.0, 0.0], [-0.5, 0.0, -0.5]])
    D = np.array([[0.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    return state_space_problem(A, B[:, :1], np.zeros((3, 1)), B[:, 1:], C[:2], D[:2, 1:], C[2:], D[2:, :1],
                               np.zeros((1, 3)), Ad=-np.eye(3), Bd=np.zeros((3, 1)))


@pytest.mark.parametrize("call", [lambda p: gamma_optimal(p), lambda p: hinf_feasible(p, 100.0),
                                  lambda p: hinf_riccati(p, 100.0), lambda p: robust_design(p, None, 100.0)],
                         ids=["gamma_optimal", "hinf_feasible", "hinf_riccati", "robust_design"])
def test_d21_zero_is_refused_as_r3_singular(call):
    p = sb10fd_example_2()
    with pytest.raises(AssumptionError, match=r"R3 > 0 fails.*D31 needs full row rank") as info:
        call(p)
    assert info.value.assumption == "R3 > 0"
    with pytest.raises(InvalidInputError):  # the nominal design refuses it too
        h2_design(p)


def test_d21_zero_is_refused_by_sb10fd_too():
    p = sb10fd_example_2().plant
    B = np.hstack([p.B1, p.B3])
    C = np.vstack([p.C1, p.C3])
    D = np.block([[np.zeros((2, 1)), p.D13], [p.D31, np.zeros((1, 1))]])
    with pytest.raises(slycot.exceptions.SlycotArithmeticError):
        slycot.sb10fd(3, 2, 3, 1, 1, 100.0, p.A, B, C, D, 1e-7, None)


# ----------------------------------------------------------------------------- complex data


@pytest.mark.parametrize("sys", [
    (np.array([[-1.0 + 1.0j]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[0.0]])),
    SS(np.array([[-1.0]]), np.array([[1.0j]]), np.array([[1.0]]), np.array([[0.0]])),
], ids=["A", "B"])
@pytest.mark.parametrize("analysis", [hinf_norm, h2_norm, passivity])
def test_complex_systems_are_refused(sys, analysis):
    # ss(-1 + 1j): 1/(s + 1 - j) peaks at w = 1 with gain 1; cast to real it became 1/(s + 1), "norm 1 at w = 0".
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no ComplexWarning either
        with pytest.raises(InvalidInputError, match="complex state-space data are not supported"):
            analysis(sys)


def test_complex_problem_data_are_refused():
    with pytest.raises(InvalidInputError, match=r"A has complex entries \(A\[0, 0\] = \(-1\+1j\)\)"):
        state_space_problem(A=[[-1.0 + 1.0j]], B1=[[1.0, 0.0]], B2=[[1.0]], B3=[[1.0]], C1=[[1.0], [0.0]],
                            D13=[[0.0], [1.0]], C3=[[1.0]], D31=[[0.0, 0.1]], Cd=[[1.0]], Ad=[[-2.0]], Bd=[[1.0]])
    # A complex dtype with zero imaginary parts is real data.
    r = hinf_norm((np.array([[-1.0 + 0j]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[0.0]])))
    np.testing.assert_allclose(r[0], 1.0, rtol=1e-12)


# ----------------------------------------------------------------------------- passivity of a non-minimal realization
# python-control, control/tests/passivity_test.py (the edge case ss(zeros((2, 2)), [[0], [1]], [[-1, 2]], 1.5)):
# 2/s + 1.5 with an uncontrollable integrator beside the controllable one.


def test_passivity_indices_do_not_depend_on_the_realization():
    nonminimal = (np.zeros((2, 2)), [[0.0], [1.0]], [[-1.0, 2.0]], [[1.5]])
    minimal = ([[0.0]], [[1.0]], [[2.0]], [[1.5]])
    a, b = passivity(nonminimal), passivity(minimal)
    assert a.passive and b.passive
    # (1 - G)/(1 + G) with G = 1.5 - 2j/w tends to -1 at w = 0 and to -0.2 at infinity: R = 1 (supremum at w = 0).
    w = np.logspace(-6, 4, 4001)
    G = 1.5 - 2j / w
    grid = float(np.abs((1 - G) / (1 + G)).max())
    np.testing.assert_allclose(grid, 1.0, rtol=1e-5)
    np.testing.assert_allclose(a.relative_index, b.relative_index, rtol=1e-12)
    np.testing.assert_allclose(a.relative_index, 1.0, rtol=1e-9)
    assert a.relative_index >= grid * (1 - 1e-12)
    for field in ("margin", "input_index", "output_index"):
        np.testing.assert_allclose(getattr(a, field), getattr(b, field), rtol=1e-12, atol=1e-15)


def test_passivity_relative_index_with_a_hidden_oscillator_mode():
    # s/(s^2 + 4) + 0.5 with an unobservable copy of the oscillator (states 3, 4): the lossless cluster at
    # w = 2 has twice the states its residue needs.
    A = np.zeros((4, 4))
    A[:2, :2] = A[2:, 2:] = [[0.0, 1.0], [-4.0, 0.0]]
    B = np.array([[0.0], [1.0], [0.0], [1.0]])
    C = np.array([[0.0, 1.0, 0.0, 0.0]])
    a = passivity((A, B, C, [[0.5]]))
    b = passivity((A[:2, :2], B[:2], C[:, :2], [[0.5]]))
    assert a.passive and b.passive
    np.testing.assert_allclose(a.relative_index, b.relative_index, rtol=1e-9)
    assert np.isfinite(a.relative_index)
