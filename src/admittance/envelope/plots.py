"""The Z-width map's figure: stable region per damping level, with the declared box drawn."""

from __future__ import annotations

from typing import Any

import numpy as np

from .zwidth import ZWidthMap

__all__ = ["plot_zwidth", "plot_zwidth_comparison"]


def plot_zwidth(zmap: ZWidthMap, *, mass_unit: str = "", stiffness_unit: str = "", axes: Any = None) -> Any:
    """One panel per damping level: stable (spectral radius < 1) region in (mass, stiffness), the box drawn.

    Parameters
    ----------
    zmap
        The map (:func:`~admittance.envelope.zwidth.zwidth_map`).
    mass_unit, stiffness_unit
        Units for the axis labels (e.g. ``"kg m^2"``, ``"N m/rad"``); empty for none.
    axes
        Matplotlib axes, one per damping level, or ``None`` for a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    matplotlib.use("Agg")  # files only, as admittance.plots
    import matplotlib.pyplot as plt

    nd = zmap.damping.size
    if axes is None:
        fig, axes = plt.subplots(1, nd, figsize=(4.2 * nd, 3.6), squeeze=False)
        axes = axes[0]
    else:
        axes = np.atleast_1d(axes)
        fig = axes[0].figure
    for ax, d, rho in zip(axes, zmap.damping, zmap.spectral_radius):
        X, Y = np.meshgrid(zmap.stiffness, zmap.mass)
        ax.contourf(X, Y, (rho < 1.0).astype(float), levels=[-0.5, 0.5, 1.5], colors=["#f4c7c3", "#c8e6c9"])
        if rho.min() < 1.0 < rho.max():
            ax.contour(X, Y, rho, levels=[1.0], colors="k", linewidths=1.0)
        b = zmap.box
        if b is not None:
            (m0, m1), (k0, k1) = b.mass[0], b.stiffness[0]
            ax.add_patch(plt.Rectangle((k0, m0), k1 - k0, m1 - m0, fill=False, ec="tab:blue", lw=1.5, ls="--",
                                       label="declared box"))
            ax.legend(loc="upper right", fontsize=8)
        ax.set_xlabel("environment stiffness" + (f" [{stiffness_unit}]" if stiffness_unit else ""))
        ax.set_ylabel("environment mass" + (f" [{mass_unit}]" if mass_unit else ""))
        ax.set_title(f"damping {d:g}; green: stable at {zmap.deployment.rate:g} Hz", fontsize=9)
    fig.tight_layout()
    return fig


def plot_zwidth_comparison(maps: list[tuple[str, ZWidthMap]], *, mass_unit: str = "", stiffness_unit: str = "") -> Any:
    """The Z-width maps of several designs on the same grid, one row each (titled), one column per damping level.

    Parameters
    ----------
    maps
        ``(label, map)`` per design, e.g. the nominal and the envelope design; the same grid for all.
    mass_unit, stiffness_unit
        Units for the axis labels.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    nd = max(m.damping.size for _, m in maps)
    fig, axes = plt.subplots(len(maps), nd, figsize=(4.2 * nd, 3.6 * len(maps)), squeeze=False)
    for row, (label, zmap) in zip(axes, maps):
        plot_zwidth(zmap, mass_unit=mass_unit, stiffness_unit=stiffness_unit, axes=row[:zmap.damping.size])
        for ax in row[:zmap.damping.size]:
            ax.set_title(f"{label}\n{ax.get_title()}", fontsize=9)
    fig.tight_layout()
    return fig
