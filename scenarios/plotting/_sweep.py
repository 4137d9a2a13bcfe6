"""Figures of a sweep: learning curves over seeds, claim figures against an axis, pass counts.

The inputs are the sweep's tidy table (:func:`scenarios.sweep_table`) and its claims
summary (:func:`scenarios.sweep_claims`), so the figures can be re-drawn from the files
of a sweep folder alone.
"""
from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np

from ._study import PHASE_LINE, PHASE_SHADE, _figure

__all__ = [
    "plot_sweep_learning_curves",
    "plot_sweep_claims_vs_axis",
    "plot_sweep_pass_counts",
    "save_sweep_figures",
]

CURVE_MEASURES = (("oracle_gap_m", "gap to the oracle [mm]"),
                  ("deviation_m", "signed deviation [mm]"),
                  ("endpoint_error_m", "endpoint error [mm]"))
FIGURE_FORMATS = ("png", "pdf", "svg")
FIGURE_PREFIXES = ("sweep_learning_curves", "sweep_claims_vs_", "sweep_pass_counts")


def _condition_label(axes: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in axes.items()) or "all points"


def _ci95(values: np.ndarray) -> tuple[float, float]:
    """Mean and half-width of its 95 % confidence interval (Student t; NaN for n < 2)."""
    from scipy import stats

    v = values[np.isfinite(values)]
    if v.size == 0:
        return math.nan, math.nan
    if v.size < 2:
        return float(v.mean()), math.nan
    half = stats.t.ppf(0.975, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size)
    return float(v.mean()), float(half)


def plot_sweep_learning_curves(table, condition_axes, *, fig=None):
    """Mean ± 95 % confidence interval over the points of each condition, per trial.

    Parameters
    ----------
    table : pandas.DataFrame
        The sweep table (:func:`scenarios.sweep_table`); only adaptation rows are drawn.
    condition_axes : sequence of str
        Axis columns that define a condition (the points of one condition, e.g. its
        seeds, are pooled).
    fig : matplotlib.figure.Figure, optional

    Returns
    -------
    matplotlib.figure.Figure
        One panel per measure (oracle gap, signed deviation, endpoint error, in mm);
        the band is the Student-t 95 % interval of the mean over the condition's points
        (none where a condition has one point); phases shaded.
    """
    fig = _figure(fig, (13, 4.2))
    axs = fig.subplots(1, len(CURVE_MEASURES))
    rows = table[table["kind"] == "adaptation"] if "kind" in table else table.iloc[0:0]
    rows = rows[rows["trial"].notna()] if "trial" in rows else rows.iloc[0:0]
    cond_axes = list(condition_axes)
    groups = list(rows.groupby(cond_axes, sort=False)) if cond_axes and len(rows) else \
        ([((), rows)] if len(rows) else [])
    colors = _colors(len(groups))
    for ax, (col, label) in zip(axs, CURVE_MEASURES):
        ax.set_xlabel("trial")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    if groups:
        first = groups[0][1]
        per_trial = first.groupby("trial")["phase"].first()
        trials = per_trial.index.to_numpy(dtype=float)
        for ax in axs:
            _shade(ax, trials, per_trial.to_numpy())
    for (key, g), color in zip(groups, colors):
        key = key if isinstance(key, tuple) else (key,)
        label = _condition_label(dict(zip(cond_axes, key)))
        n_points = g["point"].nunique()
        for ax, (col, _) in zip(axs, CURVE_MEASURES):
            if col not in g:
                continue
            stats = [(t, *_ci95(1e3 * sub[col].to_numpy(dtype=float)))
                     for t, sub in g.groupby("trial")]
            t, mean, half = (np.array(v, dtype=float) for v in zip(*stats))
            ax.plot(t, mean, color=color, lw=1.6, label=f"{label} (n={n_points})")
            ax.fill_between(t, mean - half, mean + half, color=color, alpha=0.2, lw=0)
    if groups:
        axs[0].legend(fontsize=7, loc="best")
    else:
        axs[1].text(0.5, 0.5, "no finished adaptation points", ha="center",
                    transform=axs[1].transAxes)
    fig.suptitle("Learning curves: mean and 95 % confidence interval over each condition's "
                 "points")
    return fig


def _shade(ax, trials, phases) -> None:
    start = 0
    for i in range(1, len(phases) + 1):
        if i == len(phases) or phases[i] != phases[start]:
            ph = phases[start]
            ax.axvspan(trials[start] - 0.5, trials[i - 1] + 0.5, lw=0, zorder=0,
                       color=PHASE_SHADE.get(ph, "#f4f4f4"))
            ax.text((trials[start] + trials[i - 1]) / 2, 1.01, str(ph), ha="center",
                    va="bottom", fontsize=8, transform=ax.get_xaxis_transform(),
                    color=PHASE_LINE.get(ph, "black"))
            start = i


def _colors(n: int):
    from matplotlib import colormaps

    cmap = colormaps["tab10" if n <= 10 else "viridis"]
    return [cmap(i if n <= 10 else i / max(n - 1, 1)) for i in range(n)]


def _axis_values(claims, axis) -> list:
    seen = []
    for c in claims["conditions"]:
        v = c["axes"][axis]
        if v not in seen:
            seen.append(v)
    return seen


def plot_sweep_claims_vs_axis(claims, axis, *, fig=None):
    """Every claim figure's median and inter-quartile range against one condition axis.

    Parameters
    ----------
    claims : dict
        The claims summary (:func:`scenarios.sweep_claims`).
    axis : str
        One of ``claims["condition_axes"]``; its values are placed in sweep order.
    fig : matplotlib.figure.Figure, optional

    Returns
    -------
    matplotlib.figure.Figure
        One panel per claim figure (as :func:`scenarios.claim_figures` names them), one
        line per combination of the other condition axes.
    """
    if axis not in claims["condition_axes"]:
        raise ValueError(f"axis must be one of the condition axes "
                         f"{claims['condition_axes']}, got {axis!r}")
    conds = claims["conditions"]
    names = list(conds[0]["figures"]) if conds else []
    ncol = min(5, max(len(names), 1))
    nrow = max(1, math.ceil(len(names) / ncol))
    fig = _figure(fig, (3.1 * ncol, 2.6 * nrow + 0.6))
    axs = np.atleast_1d(fig.subplots(nrow, ncol)).ravel()
    values = _axis_values(claims, axis)
    xpos = {json.dumps(v): i for i, v in enumerate(values)}
    others = [a for a in claims["condition_axes"] if a != axis]
    lines: dict[str, list] = {}
    for c in conds:
        key = _condition_label({a: c["axes"][a] for a in others})
        lines.setdefault(key, []).append(c)
    colors = _colors(len(lines))
    for ax, name in zip(axs, names):
        for (key, cs), color in zip(lines.items(), colors):
            cs = sorted(cs, key=lambda c: xpos[json.dumps(c["axes"][axis])])
            x, med, lo, hi = [], [], [], []
            for c in cs:
                s = c["figures"][name]
                if s["median"] is None:
                    continue
                x.append(xpos[json.dumps(c["axes"][axis])])
                med.append(s["median"])
                lo.append(s["median"] - s["q25"])
                hi.append(s["q75"] - s["median"])
            if x:
                ax.errorbar(x, med, yerr=[lo, hi], color=color, marker="o", ms=4, capsize=3,
                            lw=1.2, label=key if others else None)
        ax.set_title(name, fontsize=9)
        ax.set_xticks(range(len(values)), [str(v) for v in values], fontsize=7,
                      rotation=30 if len(values) > 3 else 0)
        ax.grid(alpha=0.3)
    for ax in axs[len(names):]:
        ax.set_visible(False)
    if others and names:
        axs[0].legend(fontsize=7)
    fig.suptitle(f"Claim figures against {axis}: median, bars = inter-quartile range "
                 f"over each condition's points")
    return fig


def _varying_axes(claims) -> list[str]:
    """The condition axes that take more than one value among the conditions."""
    return [a for a in claims["condition_axes"] if len(_axis_values(claims, a)) > 1]


def _pass_matrix(claims, criterion, row_axis, col_axis):
    rows = _axis_values(claims, row_axis) if row_axis else [None]
    cols = _axis_values(claims, col_axis) if col_axis else [None]
    k = np.zeros((len(rows), len(cols)))
    n = np.zeros((len(rows), len(cols)))
    for c in claims["conditions"]:
        i = rows.index(c["axes"][row_axis]) if row_axis else 0
        j = cols.index(c["axes"][col_axis]) if col_axis else 0
        k[i, j] += c["all_pass"] if criterion is None else c["passes"].get(criterion, 0)
        n[i, j] += c["n_points"]
    return rows, cols, k, n


def plot_sweep_pass_counts(claims, *, axes=None, fig=None):
    """Pass counts of every criterion over two condition axes (or per condition).

    Parameters
    ----------
    claims : dict
        The claims summary (:func:`scenarios.sweep_claims`).
    axes : (str, str), optional
        Row and column axes (default: the first two condition axes with more than one
        value). Conditions that differ only in other axes are pooled.
    fig : matplotlib.figure.Figure, optional

    Returns
    -------
    matplotlib.figure.Figure
        With two axes: one heat map per criterion and one for "every criterion", each
        cell the share of points that pass, annotated ``passes/points``. With fewer
        condition axes: one heat map, criteria against the conditions.
    """
    import matplotlib.colors as mcolors

    cond_axes = list(claims["condition_axes"])
    criteria = list(claims["criteria"])
    conds = claims["conditions"]
    if conds:
        criteria = [c for c in conds[0]["passes"]] or criteria
    varying = _varying_axes(claims)
    if axes is None and len(varying) >= 2:
        axes = tuple(varying[:2])
    norm = mcolors.Normalize(0.0, 1.0)
    if axes is not None:
        for a in axes:
            if a not in cond_axes:
                raise ValueError(f"axes must name condition axes {cond_axes}, got {a!r}")
        panels = criteria + [None]
        ncol = min(3, len(panels))
        nrow = math.ceil(len(panels) / ncol)
        fig = _figure(fig, (4.2 * ncol, 3.0 * nrow + 0.6))
        axs = np.atleast_1d(fig.subplots(nrow, ncol)).ravel()
        for ax, crit in zip(axs, panels):
            rows, cols, k, n = _pass_matrix(claims, crit, axes[0], axes[1])
            _heat(ax, k, n, norm, [str(v) for v in rows], [str(v) for v in cols])
            ax.set_title(crit or "every criterion", fontsize=9)
            ax.set_ylabel(axes[0], fontsize=8)
            ax.set_xlabel(axes[1], fontsize=8)
        for ax in axs[len(panels):]:
            ax.set_visible(False)
        pooled = [a for a in cond_axes if a not in axes]
        extra = f" (pooled over {', '.join(pooled)})" if pooled else ""
        fig.suptitle(f"Points passing each criterion{extra}")
        return fig
    labels = [_condition_label(c["axes"]) for c in conds] or ["no conditions"]
    k = np.array([[c["passes"].get(cr, 0) for c in conds] for cr in criteria]
                 + [[c["all_pass"] for c in conds]], dtype=float).reshape(len(criteria) + 1, -1)
    n = np.array([[c["n_points"] for c in conds]] * (len(criteria) + 1),
                 dtype=float).reshape(k.shape)
    fig = _figure(fig, (2.0 + 1.3 * max(len(labels), 2), 0.45 * len(criteria) + 2.2))
    ax = fig.subplots()
    _heat(ax, k, n, norm, criteria + ["every criterion"], labels)
    fig.suptitle("Points passing each criterion, per condition")
    return fig


def _heat(ax, k, n, norm, row_labels, col_labels) -> None:
    share = np.divide(k, n, out=np.full_like(k, np.nan), where=n > 0)
    ax.imshow(np.ma.masked_invalid(share), cmap="RdYlGn", norm=norm, aspect="auto")
    for i in range(k.shape[0]):
        for j in range(k.shape[1]):
            text = f"{int(k[i, j])}/{int(n[i, j])}" if n[i, j] else "-"
            ax.text(j, i, text, ha="center", va="center", fontsize=8)
    ax.set_yticks(range(len(row_labels)), row_labels, fontsize=8)
    ax.set_xticks(range(len(col_labels)), col_labels, fontsize=7,
                  rotation=30 if len(col_labels) > 3 else 0)


def save_sweep_figures(table, claims, out_dir, *, formats=("png",), dpi: int = 150) -> dict:
    """Draw the sweep figures and save them in ``out_dir`` (each file atomically).

    ``sweep_learning_curves``, ``sweep_claims_vs_<axis>`` for every condition axis with
    more than one value (``.`` in the axis name written as ``_``) and
    ``sweep_pass_counts``; the claim
    figures only if some point has claims.

    Parameters
    ----------
    table : pandas.DataFrame
        :func:`scenarios.sweep_table`.
    claims : dict
        :func:`scenarios.sweep_claims`.
    out_dir : str or path-like
    formats : sequence of {"png", "pdf", "svg"}, default=("png",)
    dpi : int, default=150
        Resolution of PNG files [dots per inch], >= 10.

    Returns
    -------
    dict of str to Path
        ``<figure>.<format>`` -> file written. Sweep figures of an earlier report in
        ``out_dir`` are removed first.
    """
    from ilqg_ld.io import atomic_write_bytes

    formats = [formats] if isinstance(formats, str) else list(formats)
    for f in formats:
        if f not in FIGURE_FORMATS:
            raise ValueError(f"formats must be among {list(FIGURE_FORMATS)}, got {f!r}")
    if isinstance(dpi, bool) or not isinstance(dpi, int) or dpi < 10:
        raise ValueError(f"dpi must be a whole number >= 10, got {dpi!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("sweep_*.*"):  # figures of an earlier report (e.g. of another axis)
        if old.suffix[1:] in FIGURE_FORMATS and old.stem.startswith(FIGURE_PREFIXES):
            old.unlink()
    figs = {"sweep_learning_curves": plot_sweep_learning_curves(table, claims["condition_axes"])}
    if claims["conditions"]:
        for axis in _varying_axes(claims):
            figs[f"sweep_claims_vs_{axis.replace('.', '_')}"] = plot_sweep_claims_vs_axis(
                claims, axis)
        figs["sweep_pass_counts"] = plot_sweep_pass_counts(claims)
    written = {}
    for name, fig in figs.items():
        for f in formats:
            buf = io.BytesIO()
            fig.savefig(buf, format=f, dpi=dpi)
            written[f"{name}.{f}"] = atomic_write_bytes(out / f"{name}.{f}", buf.getvalue())
    return written
