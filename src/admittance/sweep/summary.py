"""The summary of a sweep (terminal and JSON) and its figures.

:func:`summarize` counts, over the cases that ran without error, the fractions that are stable,
passive (continuous and sampled at their rate), robust (``||T_z1w1||_inf < gamma``) and stable
coupled with their environment; names the worst case (not passive first, then the smallest
sampled-data passivity margin, the margin the deployed controller has) with its parameters; and
for each parameter the range around its nominal value over which *every* case passes a criterion
(``ranges``: a run of grid values, or of sampled values, containing none that fails).

:func:`write_figures` draws the passivity margin over a 2-D slice of the grid (the other axes at
the values nearest their nominal ones) as heat maps, continuous and sampled, and histograms of
the figures; for a random or listed set of cases, a scatter plot instead of the heat map.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

__all__ = ["summarize", "write_summary", "write_figures", "figure_tasks", "render_figure", "draw_passivity_map",
           "draw_histograms",
           "print_summary", "NOMINAL", "CRITERIA"]

#: The value of each parameter that leaves the plant nominal (``None``: the configuration's own).
NOMINAL: dict[str, float | None] = {
    "inertia": None, "damping": None, "stiffness": None, "inertia_scale": 1.0, "damping_scale": 1.0,
    "stiffness_scale": 1.0, "payload": 0.0, "noise": None, "rate": None, "env_mass": 0.0, "env_damping": 0.0,
    "env_stiffness": 0.0,
}
#: Pass/fail columns summarized as fractions and ranges, in report order.
CRITERIA = ("stable", "passive", "sampled_passive", "robust", "coupled_stable", "sampled_coupled_stable")


def _ok(rows: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    return [r for r in rows if not r.get("error")]


def _num(v: Any) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


def _worst_key(r: Mapping[str, Any]) -> tuple:
    sm = _num(r.get("sampled_margin"))
    pm = _num(r.get("passivity_margin"))
    return (r.get("passive") is True, r.get("sampled_passive") is True, pm if r.get("passive") is not True else 0.0,
            sm if not math.isnan(sm) else -math.inf)


def _nominal_value(name: str, values: Sequence[float], default_rate: float | None,
                   nominal: Mapping[str, float] | None = None) -> float:
    if nominal and name in nominal:
        return float(nominal[name])
    nom = NOMINAL.get(name)
    if nom is None:
        nom = default_rate if name == "rate" and default_rate else float(np.median(values))
    return nom


def _ranges(rows: Sequence[Mapping[str, Any]], params: Sequence[str], criterion: str,
            default_rate: float | None, nominal: Mapping[str, float] | None = None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for p in params:
        vals = sorted({float(r[p]) for r in rows if isinstance(r.get(p), float)})
        if not vals:
            continue
        failing = {float(r[p]) for r in rows if isinstance(r.get(p), float) and r.get(criterion) is not True}
        nom = _nominal_value(p, vals, default_rate, nominal)
        start = int(np.argmin([abs(v - nom) for v in vals]))
        if vals[start] in failing:
            note = (f"some case fails at every value of {p}" if failing >= set(vals) else
                    f"some case fails at {p} = {vals[start]:g}, the value nearest nominal")
            out[p] = {"lo": None, "hi": None, "all": False, "nominal": nom, "note": note}
            continue
        lo = hi = start
        while lo > 0 and vals[lo - 1] not in failing:
            lo -= 1
        while hi < len(vals) - 1 and vals[hi + 1] not in failing:
            hi += 1
        out[p] = {"lo": vals[lo], "hi": vals[hi], "all": not failing, "nominal": nom}
    return out


def _nearest_nominal(cases: Any, axis: str, default_rate: float | None,
                     nominal: Mapping[str, float] | None = None) -> float:
    vs = cases.axes[axis]
    nom = _nominal_value(axis, vs, default_rate, nominal)
    return vs[int(np.argmin([abs(v - nom) for v in vs]))]


def _ranges_alone(rows: Sequence[Mapping[str, Any]], cases: Any, criterion: str,
                  default_rate: float | None, nominal: Mapping[str, float] | None = None) -> dict[str, Any]:
    """Per grid axis, the range where the criterion holds with the other axes at (nearest) nominal values."""
    out: dict[str, Any] = {}
    for p in cases.axes:
        fixed = {a: _nearest_nominal(cases, a, default_rate, nominal) for a in cases.axes if a != p}
        sub = [r for r in rows if all(r.get(a) == v for a, v in fixed.items())]
        res = _ranges(sub, [p], criterion, default_rate, nominal).get(p)
        if res is not None:
            res["others"] = fixed
            out[p] = res
    return out


def summarize(rows: Sequence[Mapping[str, Any]], cases: Any, mode: str, *, gamma: float | None = None,
              regions: Sequence[Mapping[str, Any]] | None = None, default_rate: float | None = None,
              nominal: Mapping[str, float] | None = None) -> dict[str, Any]:
    """The summary of a sweep's rows.

    Parameters
    ----------
    rows
        One row per case (values parsed, :func:`admittance.sweep.run.read_rows`).
    cases
        The :class:`~admittance.sweep.cases.CaseSet`.
    mode
        ``"evaluate"`` or ``"design"``.
    gamma
        The fixed design's bound (evaluate mode), for the report.
    regions
        Design mode: the cross-check regions (:func:`admittance.sweep.schedule.regions`).
    default_rate
        Sampling rate of cases that set none.
    nominal
        Nominal values of parameters that :data:`NOMINAL` leaves to the configuration (a URDF
        model's pose ``q1 ... qN``); without one, the median of the values swept.

    Returns
    -------
    dict
        ``cases``, ``failed``, ``errors`` (first 20), ``fractions`` and ``counts`` per criterion,
        ``worst`` (case id, parameters, figures), ``extremes`` per figure, ``ranges`` per criterion
        and parameter, and in design mode ``designs`` and ``regions``.
    """
    ok = _ok(rows)
    params = list(cases.parameters)
    summary: dict[str, Any] = {"mode": mode, "cases": len(rows), "failed": len(rows) - len(ok),
                               "errors": [{"case_id": r["case_id"], "error": r["error"]}
                                          for r in rows if r.get("error")][:20]}
    if gamma is not None:
        summary["gamma"] = gamma
    summary["counts"] = {c: sum(1 for r in ok if r.get(c) is True) for c in CRITERIA}
    summary["fractions"] = {c: (summary["counts"][c] / len(ok) if ok else math.nan) for c in CRITERIA}
    if ok:
        w = min(ok, key=_worst_key)
        summary["worst"] = {"case_id": w["case_id"], "params": {p: w.get(p) for p in params},
                            **{k: w.get(k) for k in ("passive", "passivity_margin", "passivity_frequency",
                                                     "sampled_passive", "sampled_margin", "sampled_frequency",
                                                     "hinf_z1w1", "hinf_z1w2", "coupled_stable",
                                                     "sampled_coupled_stable", "sampled_coupled_slowest_pole")}}
        ext: dict[str, Any] = {}
        for col, pick in (("passivity_margin", min), ("sampled_margin", min), ("stability_margin", min),
                          ("hinf_z1w1", max), ("hinf_z1w2", max), ("coupled_slowest_pole", max),
                          ("sampled_coupled_slowest_pole", max)):
            vals = [(r[col], r["case_id"]) for r in ok if isinstance(r.get(col), float) and not math.isnan(r[col])]
            if vals:
                v, cid = pick(vals)
                ext[col] = {"value": v, "case_id": cid}
        summary["extremes"] = ext
        summary["ranges"] = {c: _ranges(ok, params, c, default_rate, nominal)
                             for c in ("passive", "sampled_passive", "sampled_coupled_stable")}
        if cases.kind == "grid" and len(cases.axes) > 1:
            summary["ranges_alone"] = {c: _ranges_alone(ok, cases, c, default_rate, nominal)
                                       for c in ("passive", "sampled_passive", "sampled_coupled_stable")}
    if mode == "design":
        times = [r["design_time"] for r in ok if isinstance(r.get("design_time"), float)]
        summary["designs"] = {
            "designed": len(ok),
            "gamma_opt_max": max((r["gamma_opt"] for r in ok if isinstance(r.get("gamma_opt"), float)), default=None),
            "theorem2_max": max((max(r.get("theorem2_i") or 0.0, r.get("theorem2_ii") or 0.0) for r in ok), default=None),
            "design_time_total": float(sum(times)), "design_time_max": max(times, default=None),
        }
        if regions is not None:
            checked = [g for g in regions if g["neighbours"]]
            summary["regions"] = {
                "designs_checked": len(checked),
                "passive_at_every_neighbour": sum(1 for g in checked if g["neighbours_passive"] == g["neighbours"]),
                "neighbour_checks": sum(g["neighbours"] for g in checked),
                "neighbour_checks_passive": sum(g["neighbours_passive"] for g in checked),
                "neighbour_checks_sampled_passive": sum(g["neighbours_sampled_passive"] for g in checked),
            }
    return summary


def write_summary(summary: Mapping[str, Any], out: Path) -> Path:
    """Write ``summary.json`` atomically (non-finite numbers as the strings ``"inf"``, ``"-inf"``, ``"nan"``).

    Parameters
    ----------
    summary
        From :func:`summarize`.
    out
        Output directory.
    """
    from ..frontend import json_text
    from ..output import write_atomic

    path = Path(out) / "summary.json"
    write_atomic(path, json_text(dict(summary)) + "\n")
    return path


def print_summary(summary: Mapping[str, Any], console: Any = None) -> None:
    """Print the summary as tables (rich).

    Parameters
    ----------
    summary
        From :func:`summarize`.
    console
        A :class:`rich.console.Console` (default: stdout).
    """
    from rich.console import Console
    from rich.table import Table

    console = console or Console()
    n, failed = summary["cases"], summary["failed"]
    console.print(f"[bold]admittance sweep[/bold] ({summary['mode']}): {n} cases, {failed} failed"
                  + (f", fixed design gamma = {summary['gamma']:g}" if "gamma" in summary else ""))
    t = Table(title="Fraction of cases (without error)")
    t.add_column("criterion")
    t.add_column("cases", justify="right")
    t.add_column("fraction", justify="right")
    labels = {"stable": "closed loop stable", "passive": "T_z2w2 passive (continuous, exact)",
              "sampled_passive": "passive sampled at the rate", "robust": "||T_z1w1||_inf < gamma",
              "coupled_stable": "stable with the environment", "sampled_coupled_stable": "… and sampled at the rate"}
    for c in CRITERIA:
        frac = summary["fractions"][c]
        t.add_row(labels[c], str(summary["counts"][c]), "-" if math.isnan(frac) else f"{frac:.1%}")
    console.print(t)
    w = summary.get("worst")
    if w:
        ps = ", ".join(f"{k} = {v:g}" for k, v in w["params"].items() if isinstance(v, float))
        console.print(f"worst case {w['case_id']} ({ps}): passive {w['passive']}, margin {_g(w['passivity_margin'])}; "
                      f"sampled passive {w['sampled_passive']}, margin {_g(w['sampled_margin'])}; "
                      f"||T_z1w1|| {_g(w['hinf_z1w1'])}, ||T_z1w2|| {_g(w['hinf_z1w2'])}")
    for key, title in (("ranges", "Range around nominal where every case passes (any value of the other parameters)"),
                       ("ranges_alone", "Range around nominal where it passes (the other grid axes at nominal)")):
        _print_ranges(console, summary.get(key, {}), title)
    _print_regions(console, summary)


def _print_ranges(console: Any, ranges: Mapping[str, Any], title: str) -> None:
    from rich.table import Table

    if ranges:
        r = Table(title=title)
        r.add_column("parameter")
        for c in ranges:
            r.add_column(c)
        params = list(next(iter(ranges.values())))
        for p in params:
            cells = []
            for c in ranges:
                e = ranges[c].get(p, {})
                cells.append(("fails at every value" if "every" in e.get("note", "") else "fails at nominal")
                             if e.get("lo") is None else
                             f"[{e['lo']:g}, {e['hi']:g}]" + (" (all)" if e.get("all") else ""))
            r.add_row(p, *cells)
        console.print(r)


def _print_regions(console: Any, summary: Mapping[str, Any]) -> None:
    if "regions" in summary and summary["regions"]:
        g = summary["regions"]
        console.print(f"cross-check: {g['passive_at_every_neighbour']} of {g['designs_checked']} designs stay passive "
                      f"at every grid neighbour ({g['neighbour_checks_passive']} of {g['neighbour_checks']} checks; "
                      f"{g['neighbour_checks_sampled_passive']} sampled-passive)")
    for e in summary.get("errors", [])[:5]:
        console.print(f"failed {e['case_id']}: {e['error']}")


def _g(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _axes_for(cases: Any, heatmap: Sequence[str] | None) -> list[str]:
    from ..exceptions import InvalidInputError

    if heatmap:
        axes = list(heatmap)
        if len(axes) != 2 or any(a not in cases.parameters for a in axes) or axes[0] == axes[1]:
            raise InvalidInputError(f"the heat map needs two different swept parameters (of {list(cases.parameters)}); "
                                    f"found {axes}")
        return axes
    if cases.kind == "grid":
        return [a for a, v in cases.axes.items() if len(v) > 1][:2]
    return list(cases.parameters)[:2]


def _finite(values: Sequence[Any]) -> np.ndarray:
    arr = np.array([_num(v) for v in values])
    return arr[np.isfinite(arr)]


def figure_tasks(rows: Sequence[Mapping[str, Any]], cases: Any, out: Path,
                 heatmap: Sequence[str] | None = None) -> list[tuple[Callable[..., list[Path]], tuple[Any, ...]]]:
    """The figures to draw, as independent tasks ``(function, args)`` (each returns the files it wrote).

    :func:`write_figures` runs them in turn; a local sweep runs them side by side on its workers.

    Parameters
    ----------
    rows
        The rows.
    cases
        The cases.
    out
        Output directory.
    heatmap
        The two parameters of the map (default: the first two grid axes with several values).
    """
    figdir = Path(out) / "figures"
    try:
        figdir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        from ..exceptions import OutputError

        raise OutputError(f"cannot create {figdir}: {exc.strerror or exc}") from None
    keep = ("case_id", *cases.parameters, "passivity_margin", "sampled_margin", "hinf_z1w1", "hinf_z1w2",
            "sampled_coupled_slowest_pole")
    ok = [{k: r[k] for k in keep if k in r} for r in _ok(rows)]  # what the figures read, nothing more to send
    axes = _axes_for(cases, heatmap)
    return [(draw_passivity_map, (ok, cases, figdir, axes)), (draw_histograms, (ok, figdir))]


def write_figures(rows: Sequence[Mapping[str, Any]], cases: Any, out: Path,
                  heatmap: Sequence[str] | None = None) -> list[Path]:
    """Write ``figures/passivity_map.png`` (heat map or scatter) and ``figures/histograms.png``.

    Parameters
    ----------
    rows
        The rows.
    cases
        The cases.
    out
        Output directory.
    heatmap
        The two parameters of the map (default: the first two grid axes with several values).

    Returns
    -------
    list of Path
        The files written (none for the map if fewer than two parameters vary).
    """
    written: list[Path] = []
    for fn, args in figure_tasks(rows, cases, out, heatmap):
        written += fn(*args)
    return written


def prepare_figures() -> None:
    """Import and warm up what the figures need (a worker does it while the last rows are computed).

    Draws a small figure with text into memory: the imports, the font loading and the glyph
    cache then are done when the real figures come.
    """
    import io

    fig, axs = _subplots(1, (1.0, 1.0))
    axs[0, 0].set_title("warm-up 0123456789", fontsize=9)
    fig.savefig(io.BytesIO(), format="png", dpi=20)


def _subplots(n: int, figsize: tuple[float, float]) -> tuple[Any, Any]:
    """A figure with ``n`` axes in a row, drawn by Agg (no pyplot: no global state, a lighter import)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(1, n, squeeze=False)


_RENDERED: list[tuple[Path, bytes]] | None = None  # set by render_figure: _save hands the PNG back


def _save(fig: Any, figdir: Path, name: str) -> Path:
    """Write the figure as ``figdir/name.png`` atomically (or hand it to :func:`render_figure`)."""
    import io

    from ..output import write_atomic

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    path = figdir / f"{name}.png"
    if _RENDERED is not None:
        _RENDERED.append((path, buf.getvalue()))
    else:
        write_atomic(path, buf.getvalue())
    return path


def render_figure(fn: Callable[..., list[Path]], args: tuple[Any, ...]) -> list[tuple[Path, bytes]]:
    """Run a figure task of :func:`figure_tasks` without writing: the ``(path, PNG bytes)`` it would write.

    A local sweep draws on its workers and writes in the parent (:func:`admittance.output.write_atomic`), so
    that a worker ended by an interrupt leaves no temporary file and a full disk is one error.

    Parameters
    ----------
    fn, args
        One task of :func:`figure_tasks`.
    """
    global _RENDERED
    _RENDERED = []
    try:
        fn(*args)
        return _RENDERED
    finally:
        _RENDERED = None


def draw_passivity_map(ok: Sequence[Mapping[str, Any]], cases: Any, figdir: Path, axes: Sequence[str]) -> list[Path]:
    """``figdir/passivity_map.png``: the margins over the two parameters ``axes`` (none if fewer vary).

    Parameters
    ----------
    ok
        The rows without error.
    cases
        The cases.
    figdir
        The figures' directory.
    axes
        The two parameters of the map.
    """
    metrics = [m for m in ("passivity_margin", "sampled_margin") if any(m in r for r in ok)]
    if not (len(axes) == 2 and ok and metrics):
        return []
    import matplotlib
    from matplotlib.colors import SymLogNorm

    x, y = axes
    fig, axs = _subplots(len(metrics), (6 * len(metrics), 4.6))
    for ax, m in zip(axs[0], metrics):
        vals = _finite([r.get(m) for r in ok])
        lin = max(1e-12, float(np.abs(vals).max()) * 1e-6) if vals.size else 1e-12
        norm = SymLogNorm(linthresh=lin, vmin=min(-lin, float(vals.min()) if vals.size else -1.0),
                          vmax=max(lin, float(vals.max()) if vals.size else 1.0))
        if cases.kind == "grid":
            others = [a for a in cases.axes if a not in axes]
            fixed = {}
            for a in others:
                vs = cases.axes[a]
                nom = _nominal_value(a, vs, None)
                fixed[a] = vs[int(np.argmin([abs(v - nom) for v in vs]))]
            xs, ys = cases.axes[x], cases.axes[y]
            Z = np.full((len(ys), len(xs)), np.nan)
            for r in ok:
                if all(r.get(a) == v for a, v in fixed.items()):
                    Z[ys.index(r[y]), xs.index(r[x])] = _num(r.get(m))
            cmap = matplotlib.colormaps["RdYlGn"].with_extremes(bad="black")
            Zm = np.ma.masked_invalid(np.where(np.isneginf(Z), np.nan, Z))
            im = ax.pcolormesh(_edges(xs), _edges(ys), Zm, cmap=cmap, norm=norm, shading="flat")
            where = ", ".join(f"{a} = {v:g}" for a, v in fixed.items())
            ax.set_title(f"{m}" + (f" ({where})" if where else "") + "\nblack: unstable or no value", fontsize=9)
        else:
            xv = [r[x] for r in ok]
            yv = [r[y] for r in ok]
            cv = [_num(r.get(m)) for r in ok]
            im = ax.scatter(xv, yv, c=np.where(np.isfinite(cv), cv, np.nan), cmap="RdYlGn", norm=norm, s=14)
            bad = [i for i, v in enumerate(cv) if not np.isfinite(v)]
            ax.scatter([xv[i] for i in bad], [yv[i] for i in bad], c="black", marker="x", s=14)
            ax.set_title(f"{m} (x: unstable)", fontsize=9)
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        fig.colorbar(im, ax=ax, label="min eig of G + G^H")
    # fixed margins for the fixed figure size (tight_layout would draw the figure once more to measure it)
    fig.subplots_adjust(left=0.06, right=0.97, bottom=0.11, top=0.86, wspace=0.28)
    return [_save(fig, figdir, "passivity_map")]


#: Relative spread (of the largest magnitude) at or below which a histogram would show rounding only: a note instead.
HISTOGRAM_ROUNDING = 1e-9
#: Relative spread below which values are plotted relative to their median (no offset on the tick labels).
HISTOGRAM_OFFSET = 1e-3


def draw_histograms(ok: Sequence[Mapping[str, Any]], figdir: Path) -> list[Path]:
    """``figdir/histograms.png``: histograms of the margins, norms and the slowest coupled pole.

    Parameters
    ----------
    ok
        The rows without error.
    figdir
        The figures' directory.
    """
    hist_cols = [c for c in ("passivity_margin", "sampled_margin", "hinf_z1w1", "hinf_z1w2",
                             "sampled_coupled_slowest_pole") if any(c in r for r in ok)]
    if not (ok and hist_cols):
        return []
    from matplotlib.ticker import MaxNLocator

    fig, axs = _subplots(len(hist_cols), (3.6 * len(hist_cols), 3.4))
    for ax, c in zip(axs[0], hist_cols):
        vals = _finite([r.get(c) for r in ok])
        nonfinite = len(ok) - vals.size
        note = ""
        if vals.size:
            med = float(np.median(vals))
            spread = float(vals.max() - vals.min())
            scale = max(abs(med), float(np.abs(vals).max()), 1e-300)
            if spread <= HISTOGRAM_ROUNDING * scale:  # every case the same value to rounding: no histogram of noise
                ax.text(0.5, 0.5, f"every case {med:.8g}\n(spread {spread:.2g}: rounding)", ha="center", va="center",
                        transform=ax.transAxes, fontsize=9)
                ax.set_xticks([])
                ax.set_yticks([])
            elif spread <= HISTOGRAM_OFFSET * scale:  # a narrow spread around an offset: shown relative to the median
                ax.hist(vals - med, bins=30, color="tab:blue")
                note = f"\nminus its median {med:.8g}"
            else:
                ax.hist(vals, bins=30, color="tab:blue")
        ax.xaxis.set_major_locator(MaxNLocator(nbins=4))
        ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4), useOffset=False)
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.tick_params(axis="x", labelsize=8)
        ax.set_title(c + note + (f"\n({nonfinite} not finite)" if nonfinite else ""), fontsize=9)
        ax.set_ylabel("cases")
    fig.subplots_adjust(left=0.045, right=0.99, bottom=0.14, top=0.80, wspace=0.3)
    return [_save(fig, figdir, "histograms")]


def _edges(v: Sequence[float]) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])
