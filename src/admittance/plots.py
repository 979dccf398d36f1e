"""Figures: the time response of Fig. 6, the Bode plot of Fig. 7 and a passivity plot.

Each function writes PNG and SVG files and returns their paths. matplotlib is
imported here only (with the non-interactive Agg backend), so that the rest of
the package starts without it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ._lti import SS, frequency_response

__all__ = ["plot_time_response", "plot_bode", "plot_passivity", "plot_robot_motion", "frequency_grid", "write_all"]

_COLORS = {"complementary": "C0", "nominal": "C1", "pd_position": "C2", "force_feedforward": "C3"}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, out: Path, stem: str) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext in ("png", "svg"):
        path = out / f"{stem}.{ext}"
        fig.savefig(path, dpi=150 if ext == "png" else None, bbox_inches="tight")
        paths.append(path)
    _pyplot().close(fig)
    return paths


def frequency_grid(*systems: SS, points: int = 2000) -> np.ndarray:
    """Log-spaced frequencies [rad/s] covering the poles of ``systems`` with two decades to spare.

    Parameters
    ----------
    *systems : SS
        The systems whose poles set the range.
    points : int
        Number of frequencies.
    """
    mags = np.concatenate([np.abs(np.linalg.eigvals(G.A)) for G in systems if G.A.size] or [np.array([1.0])])
    mags = mags[mags > 0]
    lo = np.log10(mags.min()) - 2 if mags.size else -2
    hi = np.log10(mags.max()) + 2 if mags.size else 2
    return np.logspace(lo, hi, points)


def plot_time_response(result: Any, out: Path, stem: str = "fig6_time_response") -> list[Path]:
    """Fig. 6: joint angle and desired angle, admittance error and control input over time.

    Parameters
    ----------
    result
        A :class:`~admittance.simulation.SimulationResult`.
    out
        Directory for the files.
    stem
        File name without extension.
    """
    plt = _pyplot()
    t = result.time
    k = result.q_desired.shape[1]
    fig, axes = plt.subplots(3, k, figsize=(9 * k, 8), sharex=True, squeeze=False)
    onset = result.scenario.onset
    for j in range(k):
        ax_q, ax_e, ax_u = axes[:, j]
        ax_q.plot(t, result.q_desired[:, j], "k--", lw=1.2, label="desired θ_d")
        for name in result.q:
            c = _COLORS.get(name)
            ax_q.plot(t, result.q[name][:, j], color=c, lw=0.9, label=name)
            ax_e.plot(t, result.q[name][:, j] - result.q_desired[:, j], color=c, lw=0.9, label=name)
            ax_u.plot(t, result.u[name][:, j], color=c, lw=0.7, label=name)
        suffix = f" (joint {j})" if k > 1 else ""
        ax_q.set_ylabel(f"angle θ [rad]{suffix}")
        ax_e.set_ylabel(f"admittance error θ − θ_d [rad]{suffix}")
        ax_u.set_ylabel(f"control input u [N·m]{suffix}")
        ax_u.set_xlabel("time t [s]")
        for ax in (ax_q, ax_e, ax_u):
            if onset < t[-1]:
                ax.axvline(onset, color="0.4", ls=":", lw=1)
            ax.grid(alpha=0.3)
        if onset < t[-1]:
            ax_q.annotate("disturbance onset", (onset, 1), xycoords=("data", "axes fraction"),
                          xytext=(4, -12), textcoords="offset points", fontsize=8, color="0.3")
        ax_q.legend(loc="upper left", fontsize=8, ncol=2)
    fig.suptitle("Admittance tracking under interaction force and disturbance (cf. Fig. 6)")
    return _save(fig, out, stem)


def _channel_names(k: int, channels: Sequence[str] | None) -> list[str]:
    if channels is not None and len(channels) == k:
        return list(channels)
    return [f"w2[{i}]" for i in range(k)] if k > 1 else [""]


def plot_bode(closed: SS, desired: SS, out: Path, stem: str = "fig7_bode", *, channels: Sequence[str] | None = None,
              unit: str = "") -> list[Path]:
    """Fig. 7: Bode plot of the closed-loop admittance ``T_z2w2`` against the desired one, per channel.

    The band of phases in [-90°, 90°] (where a SISO positive-real function's
    phase must lie) is shaded. For several channels the diagonal entries are shown, one
    colour per channel (the closed loop solid, the desired model dashed in the same colour).

    Parameters
    ----------
    closed : SS
        The closed-loop admittance ``T_z2w2``.
    desired : SS
        The desired admittance (7).
    out : Path
        Output directory.
    stem : str
        File name without extension.
    channels
        The channels' names (axes ``x``, ``z`` or joint names); ``w2[i]`` by default.
    unit
        The admittance's unit (``"m/s per N"``, ``"rad/s per N·m"``); ``""``: unspecified.
    """
    plt = _pyplot()
    w = frequency_grid(closed, desired)
    Hc, Hd = frequency_response(closed, w), frequency_response(desired, w)
    k = Hc.shape[1]
    names = _channel_names(k, channels)
    fig, (ax_m, ax_p) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for i in range(k):
        c = f"C{i % 10}"
        lab = f" {names[i]}" if names[i] else ""
        ax_m.semilogx(w, 20 * np.log10(np.abs(Hd[:, i, i]) + 1e-300), color=c, ls="--", lw=1.6, alpha=0.7,
                      label=f"desired{lab}")
        ax_m.semilogx(w, 20 * np.log10(np.abs(Hc[:, i, i]) + 1e-300), color=c, lw=1.0, label=f"closed loop{lab}")
        ax_p.semilogx(w, np.degrees(np.angle(Hd[:, i, i])), color=c, ls="--", lw=1.6, alpha=0.7)
        ax_p.semilogx(w, np.degrees(np.angle(Hc[:, i, i])), color=c, lw=1.0)
    ax_p.axhspan(-90, 90, color="0.5", alpha=0.12, label="passivity band ±90°")
    ax_p.set_ylim(-180, 180)
    ax_p.set_yticks([-180, -90, 0, 90, 180])
    ax_m.set_ylabel(f"magnitude [dB] ({unit or 'unspecified units'})")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency ω [rad/s]")
    ax_m.legend(fontsize=8, ncol=2 if k > 1 else 1)
    ax_p.legend(fontsize=8, loc="lower left")
    for ax in (ax_m, ax_p):
        ax.grid(alpha=0.3, which="both")
    fig.suptitle("Closed-loop admittance T_z2w2 against the desired admittance (cf. Fig. 7)")
    return _save(fig, out, stem)


def plot_passivity(T: SS, verdict: Any, out: Path, stem: str = "passivity", *, unit: str = "") -> list[Path]:
    """Smallest eigenvalue of ``T(jω) + T(jω)^H`` over frequency, with the exact test's verdict.

    Parameters
    ----------
    T
        The closed-loop admittance ``T_z2w2``.
    verdict
        A :class:`~admittance.analysis.PassivityResult` of ``T``.
    out : Path
        Output directory.
    stem : str
        File name without extension.
    unit
        The admittance's unit (``"m/s per N"``); ``""``: unspecified.
    """
    plt = _pyplot()
    w = frequency_grid(T)
    H = frequency_response(T, w)
    lam = np.array([np.linalg.eigvalsh(Hi + Hi.conj().T).min() for Hi in H])
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.semilogx(w, lam, "C0", label="λ_min(T(jω) + T(jω)ᴴ)")
    ax.axhline(0, color="k", lw=0.8)
    ax.fill_between(w, lam, 0, where=lam < 0, color="C3", alpha=0.3, label="not passive")
    ax.set_xlabel("frequency ω [rad/s]")
    ax.set_ylabel(f"λ_min of the Hermitian part [{unit or 'unspecified units'}]")
    status = verdict.verdict if verdict.passive else "NOT passive"
    ax.set_title(f"T_z2w2: {status} (exact test); margin {verdict.margin:.3g} at ω = {verdict.frequency:.3g} rad/s")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return _save(fig, out, stem)


def plot_robot_motion(sim: Any, out: Path, stem: str = "robot_motion") -> list[Path]:
    """The tool's motion on the nonlinear robot against the desired model's, per selected axis.

    Parameters
    ----------
    sim
        A :class:`~admittance.robots.simulate.RobotSimulation`.
    out
        Directory for the files.
    stem
        File name without extension.
    """
    plt = _pyplot()
    t = sim.time
    na = len(sim.axes)
    fig, axes = plt.subplots(na + 1, 1, figsize=(10, 2.2 * (na + 1)), sharex=True, squeeze=False)
    units = getattr(sim, "units", ()) or tuple(("", "rad" if a.startswith("r") else "m", "") for a in sim.axes)
    # Drawn last and on top: the complementary controller; the others dashed, so that none hides another.
    order = sorted(sim.motion, key=lambda nm: nm == "complementary")
    for j, name in enumerate(sim.axes):
        ax = axes[j, 0]
        ax.plot(t, sim.desired[:, j], color="k", ls=":", lw=1.6, label="desired model", zorder=2)
        for nm in order:
            top = nm == "complementary"
            ax.plot(t, sim.motion[nm][:, j], color=_COLORS.get(nm), lw=1.0 if top else 1.4, ls="-" if top else "--",
                    label=nm, zorder=4 if top else 3)
        ax.set_ylabel(f"{name} [{units[j][1] or 'unspecified'}]")
    axf = axes[na, 0]
    for j, name in enumerate(sim.axes):
        f_unit = units[j][0] or "unspecified"
        axf.plot(t, sim.force[:, j], color=f"C{(j + 4) % 10}", lw=0.9, label=f"w2 {name} [{f_unit}]")
    f_units = sorted({u[0] for u in units if u[0]})
    axf.set_ylabel(f"measured force [{', '.join(f_units) or 'unspecified'}]")
    axf.set_xlabel("time t [s]")
    for ax in axes[:, 0]:
        if sim.onset < t[-1]:
            ax.axvline(sim.onset, color="0.4", ls=":", lw=1)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8, ncol=3)
    axf.legend(loc="upper right", fontsize=8, ncol=min(na, 6))
    fig.suptitle("Nonlinear robot (pinocchio ABA): frame displacement against the desired model; "
                 "payload from the vertical line")
    return _save(fig, out, stem)


def write_all(result: Any, closed: SS, desired: SS, verdict: Any, out: Path, *, channels: Sequence[str] | None = None,
              unit: str = "") -> Mapping[str, list[Path]]:
    """All three figures into ``out``.

    Parameters
    ----------
    result : SimulationResult
        The time-domain simulation (Fig. 6).
    closed : SS
        The closed-loop admittance ``T_z2w2``.
    desired : SS
        The desired admittance (7).
    verdict : PassivityResult
        The exact passivity test of ``closed``.
    out : Path
        Output directory.
    channels, unit
        The channels' names and the admittance's unit (:func:`plot_bode`).
    """
    return {
        "fig6": plot_time_response(result, out),
        "fig7": plot_bode(closed, desired, out, channels=channels, unit=unit),
        "passivity": plot_passivity(closed, verdict, out, unit=unit),
    }
