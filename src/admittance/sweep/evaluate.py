"""One fixed design against a perturbed plant, and the loop coupled with a person.

:class:`FixedDesign` holds the gains of a design (``F, L, F_d, F_w2, Q`` and ``gamma``), from a
:class:`~admittance.synthesis.Design` or from the JSON that ``admittance design --save`` writes,
with the nominal problem it was made for: the controller (11) is rebuilt from them exactly as
:func:`~admittance.controller.assemble_controller` builds it, so its observer keeps the *nominal*
model while the plant it runs on is perturbed.

:func:`evaluate_case` measures, on the loop actually built with the perturbed plant
(:func:`~admittance.closedloop.closed_loop`):

* ``stable``, ``stability_margin`` — the continuous closed loop and ``-max Re(lambda)``;
* ``passive``, ``passivity_margin`` — the exact passivity test of the perturbed ``T_z2w2``;
* ``sampled_*`` — stability and exact sampled-data passivity at the case's rate with the
  controller as deployed (:func:`~admittance.sampled.sampled_passivity`);
* ``hinf_z1w1``, ``hinf_z1w2`` — exact H-infinity norms (``inf`` for an unstable loop) and
  ``robust`` (stable and ``||T_z1w1||_inf < gamma``);
* ``coupled_*`` — the loop closed by the case's environment ``w2 = -Z_h(s) z2``
  (:func:`coupled_loop`, :func:`sampled_coupled_loop`): stability and the slowest pole,
  continuous and sampled at the rate;
* optionally the time-domain metrics of :func:`~admittance.simulation.simulate`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Mapping

import numpy as np

from .._lti import SS, restrict_states, unstable_pole
from ..builders import state_space_problem
from ..closedloop import LoopStates
from ..exceptions import InvalidInputError
from ..problem import AdmittanceProblem
from ..validation import as_matrix
from .plant import Environment, PlantFamily

__all__ = ["FixedDesign", "evaluate_case", "coupled_loop", "sampled_coupled_loop", "CoupledPoles",
           "coupled_poles", "hurwitz", "port_position", "EVALUATE_COLUMNS", "SIMULATION_COLUMNS"]

#: The figures of :func:`evaluate_case`, in column order.
EVALUATE_COLUMNS = (
    "stable", "stability_margin", "passive", "passivity_margin", "passivity_frequency",
    "sampled_stable", "sampled_spectral_radius", "sampled_passive", "sampled_margin", "sampled_frequency",
    "hinf_z1w1", "robust", "hinf_z1w2",
    "coupled_stable", "coupled_slowest_pole", "sampled_coupled_stable", "sampled_coupled_slowest_pole",
)
#: Time-domain columns (with ``simulate=True``): ``sim_`` + :data:`admittance.simulation.METRIC_KEYS`.
SIMULATION_COLUMNS = ("sim_rms_position_before", "sim_rms_position_after", "sim_rms_velocity_before",
                      "sim_rms_velocity_after", "sim_peak_u")


@dataclass(frozen=True)
class FixedDesign:
    """The gains of one design and the nominal problem they were made for.

    Attributes
    ----------
    problem
        The nominal problem (its plant and desired model are the observer's and the reference's).
    F, L, Fd, Fw2
        Gains of (13) and (14).
    Q
        Robustification (18), ``f -> u_f``.
    gamma
        The bound ``||T_z1w1||_inf < gamma`` the design guarantees on the nominal plant.
    """

    problem: AdmittanceProblem
    F: np.ndarray
    L: np.ndarray
    Fd: np.ndarray
    Fw2: np.ndarray
    Q: SS
    gamma: float

    @classmethod
    def from_design(cls, design: Any) -> "FixedDesign":
        """From a :class:`~admittance.synthesis.Design`.

        Parameters
        ----------
        design
            The design.
        """
        R = design.robust
        return cls(design.problem, design.nominal.F, design.nominal.L, design.feedforward.Fd,
                   design.feedforward.Fw2, SS(*(np.asarray(M, dtype=float) for M in R.Q)), float(R.gamma))

    @classmethod
    def from_dict(cls, report: Mapping[str, Any], source: str = "design") -> "FixedDesign":
        """From the JSON report of ``admittance design --save`` (:meth:`Design.to_dict`).

        Parameters
        ----------
        report
            The parsed JSON object.
        source
            Name for messages.

        Raises
        ------
        InvalidInputError
            Missing keys or matrices of the wrong shape, naming them.
        """
        try:
            P, Dm, N, FF, R = (report[k] for k in ("plant", "desired", "nominal", "feedforward", "robust"))
            mats = {k: P[k] for k in ("A", "B1", "B2", "B3", "C1", "D13", "C3", "D31", "Cd")}
            problem = state_space_problem(**mats, Ad=Dm["Ad"], Bd=Dm["Bd"], description=f"saved design {source}")
            pl = problem.plant
            F = as_matrix("nominal.F", N["F"], (pl.m, pl.n))
            L = as_matrix("nominal.L", N["L"], (pl.n, pl.p))
            Fd = as_matrix("feedforward.Fd", FF["Fd"], (pl.m, pl.n))
            Fw2 = as_matrix("feedforward.Fw2", FF["Fw2"], (pl.m, pl.q2))
            Aq = np.array(R["Aq"], dtype=float).reshape(-1, len(R["Aq"][0]) if R["Aq"] and R["Aq"][0] else 0)
            nq = Aq.shape[0]
            Q = SS(as_matrix("robust.Aq", R["Aq"], (nq, nq)) if nq else np.zeros((0, 0)),
                   as_matrix("robust.Bq", R["Bq"], (nq, pl.p)) if nq else np.zeros((0, pl.p)),
                   as_matrix("robust.Cq", R["Cq"], (pl.m, nq)) if nq else np.zeros((pl.m, 0)),
                   as_matrix("robust.Dq", R["Dq"], (pl.m, pl.p)))
            gamma = float(R["gamma"])
        except KeyError as exc:
            raise InvalidInputError(f"{source}: not a design report (missing key {exc.args[0]!r}); "
                                    "write one with `admittance design --save FILE`") from None
        except (TypeError, ValueError, IndexError) as exc:
            raise InvalidInputError(f"{source}: malformed design report: {exc}") from None
        return cls(problem, F, L, Fd, Fw2, Q, gamma)

    def matches(self, problem: AdmittanceProblem) -> bool:
        """Whether ``problem`` has the same plant and desired matrices (the design was made for it).

        Parameters
        ----------
        problem
            The problem to compare with.
        """
        a, b = self.problem, problem
        return all(x.shape == y.shape and np.allclose(x, y, rtol=1e-12, atol=0)
                   for x, y in zip([*a.plant.matrices().values(), a.desired.Ad, a.desired.Bd],
                                   [*b.plant.matrices().values(), b.desired.Ad, b.desired.Bd]))

    def controller(self) -> SS:
        """The continuous controller (11), inputs ``[y; w2]``, output ``u``."""
        from ..controller import assemble_controller

        return assemble_controller(self.problem, self.F, self.L, self.Fd, self.Fw2, self.Q)

    def sampled(self, rate: float) -> SS:
        """The controller as deployed at ``rate`` Hz (:func:`~admittance.controller.sampled_controller`).

        Parameters
        ----------
        rate
            Sampling rate [Hz].
        """
        from ..controller import sampled_controller

        return sampled_controller(self.problem, self.F, self.L, self.Fd, self.Fw2, self.Q, 1.0 / rate)

    def to_dict(self) -> dict[str, Any]:
        """The gains as nested lists (what a gain schedule stores per case)."""
        lst = lambda M: np.atleast_2d(np.asarray(M, dtype=float)).tolist()  # noqa: E731
        return {"F": lst(self.F), "L": lst(self.L), "Fd": lst(self.Fd), "Fw2": lst(self.Fw2),
                "Aq": lst(self.Q.A) if self.Q.A.size else [], "Bq": lst(self.Q.B) if self.Q.B.size else [],
                "Cq": lst(self.Q.C) if self.Q.C.size else [], "Dq": lst(self.Q.D), "gamma": self.gamma}


def hurwitz(poles: np.ndarray, A: np.ndarray) -> bool:
    """All ``poles`` (of ``A``) safely in the open left half-plane, by the package's one stability rule.

    :func:`admittance._lti.unstable_pole` (``Re p < -(STABILITY_RTOL |p| + 100 eps ||A||_1)``), so that a
    loop called stable here has a finite H-infinity norm there.

    Parameters
    ----------
    poles
        Eigenvalues of ``A``.
    A
        The state matrix (its norm sets the rounding level).
    """

    return unstable_pole(A, np.asarray(poles, dtype=complex)) is None


def _drop_desired(problem: AdmittanceProblem, G: SS) -> SS:
    """Remove the reference model's states ``x_d`` (driven by ``w2`` only, seen only by ``z1``)."""
    n, nd = problem.plant.n, problem.nd
    S = LoopStates(n, nd, G.A.shape[0] - n - nd)
    return restrict_states(G, np.r_[S.plant, S.controller])


@dataclass(frozen=True)
class _Finite:
    """The admittance loop without the free-drive drift, and how far the drift shows in each output."""

    loop: SS
    leak: np.ndarray  # per output row, relative (rounding when the drift is unobservable there)


def _merge_copy(problem: AdmittanceProblem, G: SS) -> SS | None:
    """``G`` of :func:`~admittance.closedloop.closed_loop` on ``[x; x_d; x_hat; x_q]``: the controller's copy merged.

    With ``x_dK = x_d + delta``, ``delta' = Ad delta`` is reached by no input (the copy is exact),
    so dropping it leaves the transfer matrix unchanged. ``None`` if the copy is not exact.
    """
    n, nd = problem.plant.n, problem.nd
    A, B, C, D = (np.asarray(M, dtype=float) for M in G)
    N = A.shape[0]
    idd, ik = np.arange(n, n + nd), np.arange(2 * n + nd, 2 * (n + nd))
    keep = np.r_[np.arange(0, n + nd), np.arange(n + nd, 2 * n + nd), np.arange(2 * (n + nd), N)]
    others = np.setdiff1d(np.arange(N), np.r_[idd, ik])
    exact = (np.array_equal(A[np.ix_(ik, ik)], A[np.ix_(idd, idd)]) and np.array_equal(B[ik], B[idd])
             and not A[np.ix_(ik, others)].any() and not A[np.ix_(idd, others)].any()
             and not A[np.ix_(ik, idd)].any() and not A[np.ix_(idd, ik)].any())
    if not exact:
        return None
    Am = A[np.ix_(keep, keep)].copy()
    Am[:, n:n + nd] += A[np.ix_(keep, ik)]  # x_dK = x_d + delta: its columns act through x_d
    Cm = C[:, keep].copy()
    Cm[:, n:n + nd] += C[:, ik]
    return SS(Am, B[keep].copy(), Cm, D.copy())


def _without_drift(problem: AdmittanceProblem, Gr: SS, ik: np.ndarray, *, discrete: bool = False) -> _Finite | None:
    """Remove the drift ``eta = L x_dK`` of a free-drive desired model from ``Gr`` (``None``: none to remove).

    ``Gr`` (:func:`_drop_desired`) has the states ``[x; x_hat; x_dK; x_q]`` (``ik`` those of
    ``x_dK``; or :func:`_merge_copy` of the whole loop, ``[x; x_d; x_hat; x_q]``); the controller's copy
    of the desired model ``x_dK`` is driven by ``w2`` only, so its free directions (eigenvalues 0
    of ``Ad``, :func:`admittance.freedrive.axis_modes`) are modes of the loop whatever the plant.
    They are the drift of the desired pose that free drive asks for, not an instability. With
    ``r`` the other states, ``X_r`` their steady state under a drift (``A_rr X_r + A_rk W = 0``:
    the plant, observer and ``Q`` at rest in the drifted pose of *this* plant) and the coordinates
    ``r~ = r - X_r eta``, ``xi = Ls x_dK``, the drift decouples from ``[r~; xi]`` and reaches the
    outputs only through ``C_r X_r + C_k W`` (``leak``): zero in the velocity ``z2`` (a plant at rest),
    zero to rounding in ``z1`` for the nominal plant (the steady-state condition of
    :mod:`admittance.freedrive`), and not zero for a perturbed plant whose drifted pose needs another
    holding effort (``T_z1w2`` then has a pole at 0: infinite). ``w1`` never reaches the drift, so
    ``T_z1w1`` of the reduced loop is exact. Returns ``None`` also when ``A_rr`` is singular (the
    loop is not stable anyway). ``discrete``: a sampled loop (:func:`~admittance.sampled.sampled_admittance`,
    states ``[x; xi_h; xi_d; x_q]``), whose drift has the eigenvalue 1: ``X_r = A_rr X_r + A_rk W``.
    """
    from ..freedrive import axis_modes

    modes = axis_modes(problem.desired)
    if modes.r == 0:
        return None
    A, B, C, D = (np.asarray(M, dtype=float) for M in Gr)
    N = A.shape[0]
    ir = np.setdiff1d(np.arange(N), ik)
    if np.any(A[np.ix_(ik, ir)]):  # not the copy of (11): keep the loop as it is
        return None
    Arr, Ark, Akk = A[np.ix_(ir, ir)], A[np.ix_(ir, ik)], A[np.ix_(ik, ik)]
    W, Ws, L, Ls = modes.W, modes.Ws, modes.L, modes.Ls
    try:
        Xr = -np.linalg.solve(Arr - np.eye(ir.size) if discrete else Arr, Ark @ W)
    except np.linalg.LinAlgError:
        return None
    XL = Xr @ L
    An = np.block([[Arr, Ark @ Ws - XL @ Akk @ Ws], [np.zeros((Ws.shape[1], ir.size)), Ls @ Akk @ Ws]])
    Bn = np.vstack([B[ir] - XL @ B[ik], Ls @ B[ik]])
    Cn = np.hstack([C[:, ir], C[:, ik] @ Ws])
    xs = max(1.0, float(np.abs(Xr).max(initial=0.0)))
    tiny = np.finfo(float).tiny
    leak = np.abs(C[:, ir] @ Xr + C[:, ik] @ W).max(axis=1, initial=0.0) / max(float(np.abs(C).max()) * xs, tiny)
    return _Finite(SS(An, Bn, Cn, D.copy()), leak)


def port_position(problem: AdmittanceProblem) -> np.ndarray | None:
    """``Cp`` with ``Cp x`` the position of the interaction ports (``d/dt Cp x = z2 = Cd x``), if it exists.

    It exists when ``Cp A = Cd`` and ``Cp [B1 B2 B3] = 0`` have a solution (a mechanical plant
    with ``z2 = q'``: ``Cp = [I 0]``). The environment's spring then acts on ``Cp x``; without
    it, an integrator of ``z2`` would add a pole at ``s = 0`` that only carries the spring's
    anchor position (``xi - Cp x`` is constant).

    Parameters
    ----------
    problem
        The problem.
    """
    P = problem.plant
    Bs = np.hstack([P.B1, P.B2, P.B3])
    lhs = np.hstack([P.A, Bs])
    rhs = np.hstack([P.Cd, np.zeros((P.q2, Bs.shape[1]))])
    Cp = np.linalg.lstsq(lhs.T, rhs.T, rcond=None)[0].T
    scale = max(1.0, float(np.abs(lhs).max())) * max(1.0, float(np.abs(Cp).max()))
    return Cp if np.abs(Cp @ lhs - rhs).max() <= 1e-10 * scale else None


def _environment_feedback(problem: AdmittanceProblem, env: Environment) -> tuple[np.ndarray, ...]:
    """The plant closed by the environment: ``xe' = Ae xe + Be u`` and the measured force.

    ``w2 = -(M_h z2' + B_h z2 + K_h pos)`` with ``z2' = Cd (A x + B2 w2 + B3 u)`` gives
    ``E w2 = -(M_h Cd A + B_h Cd) x - M_h Cd B3 u - K_h pos`` with ``E = I + M_h Cd B2``. The port
    position ``pos`` is ``Cp x`` when the plant has it (:func:`port_position`, ``xe = x``);
    otherwise ``pos = xi`` with ``xi' = z2`` for the ports where ``K_h`` acts (``xe = [x; xi]``).

    Returns ``(Ae, Be, Cy, Cw, Dwu)``: measurement ``y = Cy xe``, force ``w2 = Cw xe + Dwu u``.
    """
    P = problem.plant
    q2 = P.q2
    E = np.eye(q2) + env.mass @ P.Cd @ P.B2
    if np.linalg.cond(E) > 1e12:
        raise InvalidInputError("the environment's mass makes the interaction loop ill-posed (I + M_h Cd B2 is singular)")
    Wx = -np.linalg.solve(E, env.mass @ P.Cd @ P.A + env.damping @ P.Cd)
    Wu = -np.linalg.solve(E, env.mass @ P.Cd @ P.B3)
    ports = np.flatnonzero(np.abs(env.stiffness).sum(axis=1) > 0)
    Cp = port_position(problem) if ports.size else None
    if ports.size == 0 or Cp is not None:
        if Cp is not None:
            Wx = Wx - np.linalg.solve(E, env.stiffness @ Cp)
        return P.A + P.B2 @ Wx, P.B3 + P.B2 @ Wu, P.C3, Wx, Wu
    S = np.eye(q2)[:, ports]  # xi = S' (position of the ports with a spring)
    Wxi = -np.linalg.solve(E, env.stiffness @ S)
    nx = ports.size
    Ae = np.block([[P.A + P.B2 @ Wx, P.B2 @ Wxi], [S.T @ P.Cd, np.zeros((nx, nx))]])
    Be = np.vstack([P.B3 + P.B2 @ Wu, np.zeros((nx, P.m))])
    Cy = np.hstack([P.C3, np.zeros((P.p, nx))])
    Cw = np.hstack([Wx, Wxi])
    return Ae, Be, Cy, Cw, Wu


def coupled_loop(problem: AdmittanceProblem, controller: SS, env: Environment) -> np.ndarray:
    """State matrix of the continuous loop: plant, environment ``w2 = -Z_h(s) z2`` and controller.

    Parameters
    ----------
    problem
        The (perturbed) problem: its plant is the robot.
    controller
        Continuous controller, inputs ``[y; w2]`` (the measured force is the environment's), output ``u``.
    env
        The environment.

    Returns
    -------
    ndarray
        ``A`` of the autonomous loop on ``[x; x_k]`` (``[x; xi; x_k]`` without :func:`port_position`).
    """
    Ae, Be, Cy, Cw, Dwu = _environment_feedback(problem, env)
    Ak, Bk, Ck, Dk = controller
    p = Cy.shape[0]
    Bky, Bkw, Dky, Dkw = Bk[:, :p], Bk[:, p:], Dk[:, :p], Dk[:, p:]
    # u = Ck s + Dky Cy xe + Dkw (Cw xe + Dwu u)  =>  H u = Ck s + (Dky Cy + Dkw Cw) xe
    H = np.eye(Dk.shape[0]) - Dkw @ Dwu
    Ux = np.linalg.solve(H, Dky @ Cy + Dkw @ Cw)
    Us = np.linalg.solve(H, Ck)
    return np.block([[Ae + Be @ Ux, Be @ Us], [Bky @ Cy + Bkw @ (Cw + Dwu @ Ux), Ak + Bkw @ Dwu @ Us]])


def sampled_coupled_loop(problem: AdmittanceProblem, controller: SS, env: Environment, rate: float) -> np.ndarray:
    """Transition matrix of the sampled loop with the environment, the controller running at ``rate``.

    :class:`admittance.envelope.SampledCoupledLoop` with no delay and no force filter. The robot and the environment evolve in continuous time under the held ``u`` (zero-order
    hold, exact matrix exponential); at ``t_k`` the controller samples the angle and the force,
    taken just before its new output (with an environment mass the force depends on ``u``: the
    sample sees ``u[k-1]``, kept as a state), and applies ``u[k]``.

    Parameters
    ----------
    problem
        The (perturbed) problem.
    controller
        Discrete controller at ``rate`` (``s[k+1] = A s + B [y; w2]``, ``u = C s + D [y; w2]``).
    env
        The environment.
    rate
        Sampling rate [Hz].

    Returns
    -------
    ndarray
        Transition matrix on ``[x; xi; s]`` (and ``u[k-1]`` when the environment has mass).
    """
    from ..envelope import Deployment, SampledCoupledLoop  # the one construction (issue #23)

    loop = SampledCoupledLoop(problem, controller, Deployment(rate), stiffness=bool(env.stiffness.any()),
                              mass=bool(env.mass.any()))
    return loop.transition(env.mass, env.damping, env.stiffness)


@dataclass(frozen=True)
class CoupledPoles:
    """Stability of the loop with the environment.

    Attributes
    ----------
    stable, slowest_pole
        Continuous loop: all poles in the open left half-plane; the largest real part [1/s].
    sampled_stable, sampled_slowest_pole
        Sampled loop: spectral radius below 1; ``ln(radius) * rate`` [1/s] (the continuous
        equivalent of the slowest discrete pole).
    """

    stable: bool
    slowest_pole: float
    sampled_stable: bool
    sampled_slowest_pole: float


def coupled_poles(problem: AdmittanceProblem, controller: SS, sampled: SS, env: Environment,
                  rate: float) -> CoupledPoles:
    """Stability and slowest pole of the loop with ``env``, continuous and sampled at ``rate``.

    Parameters
    ----------
    problem
        The (perturbed) problem.
    controller
        The continuous controller (11).
    sampled
        The same as deployed at ``rate``.
    env
        The environment.
    rate
        Sampling rate [Hz].
    """
    A = coupled_loop(problem, controller, env)
    lam = np.linalg.eigvals(A)
    slow = float(lam.real.max())
    rho = float(np.abs(np.linalg.eigvals(sampled_coupled_loop(problem, sampled, env, rate))).max())
    return CoupledPoles(hurwitz(lam, A), slow, rho < 1.0, math.log(rho) * rate if rho > 0 else -math.inf)


def evaluate_case(fixed: FixedDesign, family: PlantFamily, params: Mapping[str, float], *, rate: float,
                  controller: SS | None = None, sampled: SS | None = None,
                  scenario: Any = None) -> dict[str, float | bool]:
    """Every figure of one fixed design on the plant of one case.

    Parameters
    ----------
    fixed
        The design.
    family
        The plant family.
    params
        The case's parameters.
    rate
        Sampling rate [Hz] of the sampled-data figures.
    controller, sampled
        ``fixed.controller()`` and ``fixed.sampled(rate)`` if already built (a worker caches them).
    scenario
        A :class:`~admittance.simulation.Scenario` to add the time-domain metrics (``sim_*``), or ``None``.

    Returns
    -------
    dict
        :data:`EVALUATE_COLUMNS` (and :data:`SIMULATION_COLUMNS`) -> value.
    """
    from .._lti import Sampled
    from ..analysis import hinf_norm, passivity
    from ..closedloop import closed_loop, subsystem
    from ..sampled import sampled_passivity

    problem = family.problem(params)
    P = problem.plant
    q1, q2, q3 = P.q1, P.q2, P.q3
    K = controller if controller is not None else fixed.controller()
    Kd = sampled if sampled is not None else fixed.sampled(rate)
    G = closed_loop(problem, K)
    Gr = _drop_desired(problem, G)
    n, nd = P.n, problem.nd
    finite = _without_drift(problem, Gr, np.arange(2 * n, 2 * n + nd))  # free drive: the pose drift is no instability
    Gs = finite.loop if finite is not None else Gr
    lam = np.linalg.eigvals(Gs.A)
    stable = hurwitz(lam, Gs.A)
    row: dict[str, float | bool] = {"stable": stable, "stability_margin": float(-lam.real.max())}
    if stable:
        from ..freedrive import LEAK_TOL

        def drift_free(rows: slice) -> bool:  # the drift unobservable in these outputs (always without free drive)
            return finite is None or float(finite.leak[rows].max(initial=0.0)) <= LEAK_TOL

        if drift_free(slice(q3, q3 + q2)):
            pas = passivity(subsystem(Gs, slice(q3, q3 + q2), slice(q1, q1 + q2)), indices=False)
            row.update(passive=bool(pas.passive), passivity_margin=float(pas.margin),
                       passivity_frequency=float(pas.frequency))
        else:  # the admittance integrates the force: a pose error grows under a constant push
            row.update(passive=False, passivity_margin=-math.inf, passivity_frequency=0.0)
        row["hinf_z1w1"] = hinf_norm(subsystem(Gs, slice(0, q3), slice(0, q1)), unstable="inf")[0]
        # z1 sees the reference model: T_z1w2 needs the whole loop, with the copy merged and the drift removed
        merged = _merge_copy(problem, G) if finite is not None else None
        whole = _without_drift(problem, merged, np.arange(n, n + nd)) if merged is not None else None
        if finite is None:
            row["hinf_z1w2"] = hinf_norm(subsystem(G, slice(0, q3), slice(q1, q1 + q2)), unstable="inf")[0]
        elif whole is not None and float(whole.leak[:q3].max(initial=0.0)) <= LEAK_TOL:
            row["hinf_z1w2"] = hinf_norm(subsystem(whole.loop, slice(0, q3), slice(q1, q1 + q2)), unstable="inf")[0]
        else:  # the drifted pose of this plant needs another holding effort: the tracking error grows
            row["hinf_z1w2"] = math.inf
    else:
        row.update(passive=False, passivity_margin=-math.inf, passivity_frequency=math.nan,
                   hinf_z1w1=math.inf, hinf_z1w2=math.inf)
    row["robust"] = bool(stable and row["hinf_z1w1"] < fixed.gamma)
    if finite is None:
        sp = sampled_passivity(problem, Sampled(Kd, 1.0 / rate), rate)
    else:  # free drive: the drift removed with this plant's steady state, as for the continuous loop
        from ..freedrive import LEAK_TOL
        from ..sampled import sampled_admittance, sampled_loop_passivity

        Gd = sampled_admittance(problem, Sampled(Kd, 1.0 / rate), rate)
        fd = _without_drift(problem, Gd, np.arange(2 * n, 2 * n + nd), discrete=True)
        sp = sampled_loop_passivity(fd.loop if fd is not None and float(fd.leak.max()) <= LEAK_TOL else Gd, rate)
    row.update(sampled_stable=sp.stable, sampled_spectral_radius=sp.spectral_radius, sampled_passive=sp.passive,
               sampled_margin=sp.margin, sampled_frequency=sp.frequency)
    cp = coupled_poles(problem, K, Kd, Environment.from_params(params, q2), rate)
    row.update(coupled_stable=cp.stable, coupled_slowest_pole=cp.slowest_pole,
               sampled_coupled_stable=cp.sampled_stable, sampled_coupled_slowest_pole=cp.sampled_slowest_pole)
    if scenario is not None:
        from ..simulation import simulate

        sim = simulate(problem, {"complementary": Sampled(Kd, 1.0 / rate)}, replace(scenario, rate=rate))
        for key, value in sim.metrics["complementary"].items():
            row[f"sim_{key}"] = float(value)
    return row
