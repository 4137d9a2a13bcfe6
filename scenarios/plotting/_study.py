"""Figures of reaching and adaptation studies.

Every function takes a :class:`scenarios.StudyResult` -- what
``scenarios.run_adaptation`` / ``scenarios.run_reaching`` return, or
``scenarios.StudyResult.load(dir)`` -- and returns a
``matplotlib.figure.Figure``. Figures are built without pyplot (headless);
pass ``fig=plt.figure()`` to draw into a pyplot figure instead.

Units on the axes: hand positions in cm, lengths in mm, joint angles in deg,
time in s, commands u in [0, 1].
"""
from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from .._measures import reach_frame

__all__ = [
    "plot_hand_paths",
    "plot_learning_curves",
    "plot_activations",
    "plot_receptive_fields",
    "plot_reaching",
    "save_study_figures",
]

PHASES = ("baseline", "field", "washout")
PHASE_CMAPS = {"baseline": "Greys", "field": "Blues", "washout": "Oranges"}
PHASE_SHADE = {"baseline": "#eeeeee", "field": "#dde8f6", "washout": "#fbe6d4"}
PHASE_LINE = {"baseline": "#555555", "field": "#1f5fa8", "washout": "#d0600e"}
REF_STYLE = {
    "null": dict(color="black", ls="--", lw=1.6, label="null-field optimum"),
    "oracle": dict(color="#c2185b", ls="-.", lw=1.8, label="oracle (field in model)"),
    "field_ignoring": dict(color="#7b7b7b", ls=":", lw=1.8, label="field-ignoring plan"),
}
MUSCLES = ("SF", "SE", "EF", "EE", "BF", "BE")
MUSCLE_LONG = {"SF": "shoulder flexor", "SE": "shoulder extensor", "EF": "elbow flexor",
               "EE": "elbow extensor", "BF": "biarticular flexor", "BE": "biarticular extensor"}


# --------------------------------------------------------------------------- helpers
def _figure(fig, figsize):
    if fig is not None:
        return fig
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout="constrained")


def _traj(result, key, required=True):
    tr = result.trajectories
    if key not in tr:
        if required:
            raise KeyError(f"result.trajectories has no {key!r} (keys: {', '.join(sorted(tr))})")
        return None
    return np.asarray(tr[key], dtype=float)


def _phases(result) -> list[str]:
    return [r.phase or "baseline" for r in result.records]


def _phase_spans(phases):
    """[(phase, first_index, last_index)] of consecutive runs (0-based)."""
    spans = []
    for i, ph in enumerate(phases):
        if spans and spans[-1][0] == ph:
            spans[-1] = (ph, spans[-1][1], i)
        else:
            spans.append((ph, i, i))
    return spans


def _title(result, what: str) -> str:
    c = result.config
    name = c.get("name", "study")
    plant = c.get("plant", "")
    field = _field_text(c.get("field")) if c.get("kind") != "reaching" else ""
    return f"{what} - {name} ({plant}{', ' + field if field else ''})"


def _field_text(field) -> str:
    if not isinstance(field, dict):
        return str(field) if field else ""
    kind = field.get("kind")
    mag = field.get("magnitude", 0.0)
    if kind == "constant":
        return f"constant {mag:g} N field"
    if kind == "curl":
        return f"curl field {mag:g} x Shadmehr"
    if kind == "none":
        return "no field"
    return str(kind)


def _draw_target(ax, start, target, scale=100.0):
    ax.plot(*(np.asarray(start) * scale), "o", color="black", ms=7, zorder=5, label="start")
    ax.add_patch(_circle(np.asarray(target) * scale, 1.0, color="#2e7d32", alpha=0.25, zorder=1))
    ax.plot(*(np.asarray(target) * scale), "+", color="#2e7d32", ms=12, mew=2, zorder=5,
            label="target (1 cm radius)")


def _circle(center, radius, **kw):
    from matplotlib.patches import Circle

    return Circle(center, radius, **kw)


def _field_arrow_geometry(result, start, target):
    """(base, vector, label) in cm of an arrow showing a constant field's push, or None.

    The arrow lies beside the start-target line on the side opposite to the
    push and points along it (e_perp times the sign of the force); its length
    is fixed (4 cm) for legibility, not scaled with the force.
    """
    field = result.config.get("field") or {}
    if not isinstance(field, dict) or field.get("kind") != "constant":
        return None
    mag = float(field.get("magnitude", 0.0))
    if mag == 0:
        return None
    _, ep = reach_frame(start, target)
    mid = (np.asarray(start) + np.asarray(target)) / 2 * 100.0
    vec = np.sign(mag) * ep * 4.0
    return mid - vec * 1.8, vec, f"{mag:g} N"


def _draw_field_arrow(ax, geometry):
    base, vec, label = geometry
    ax.annotate("", xy=base + vec, xytext=base,
                arrowprops=dict(arrowstyle="-|>", color="#1f5fa8", lw=2))
    ax.text(*(base - 0.3 * vec), f"field {label}", color="#1f5fa8",
            ha="center", va="center", fontsize=9)


def _set_limits(ax, pts, margin=0.12):
    """Equal-scale limits around ``pts`` (n, 2), with a relative margin."""
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if not len(pts):
        return
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    c, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1.0) * (1 + margin)
    ax.set_xlim(c[0] - half, c[0] + half)
    ax.set_ylim(c[1] - half, c[1] + half)


# --------------------------------------------------------------------------- hand paths
def plot_hand_paths(result, *, fig=None):
    """Hand paths of every trial, one panel per phase, coloured by trial.

    Each panel shows the executed hand paths of that phase's trials (light =
    early, dark = late, with a trial colour bar), the start and target, the
    null-field analytic optimum, and in the field phase the oracle's path and
    the field-ignoring plan's path; washout panels repeat the oracle path
    (the ideal aftereffect mirrors it about the null-field path).

    Parameters
    ----------
    result : scenarios.StudyResult
        Needs trajectories ``hand`` (n_trials, N+1, 2) [m], ``null_hand``,
        ``start_hand``, ``target_hand``; uses ``oracle_hand`` and
        ``field_ignoring_hand`` (N+1, 2) if present.
    fig : matplotlib.figure.Figure, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import ListedColormap, Normalize
    from matplotlib.ticker import MaxNLocator

    hand = _traj(result, "hand") * 100.0
    start, target = _traj(result, "start_hand"), _traj(result, "target_hand")
    refs = {k: _traj(result, f"{k}_hand", required=False) for k in REF_STYLE}
    phases = _phases(result)
    present = [p for p in PHASES if p in phases] + sorted({p for p in phases} - set(PHASES))
    fig = _figure(fig, (4.6 * len(present) + 0.6, 5.0))
    axes = fig.subplots(1, len(present), sharex=True, sharey=True, squeeze=False)[0]
    trial_no = _trial_numbers(result)
    arrow = _field_arrow_geometry(result, start, target) if "field" in present else None
    for ax, phase in zip(axes, present):
        idx = [i for i, p in enumerate(phases) if p == phase]
        # drop the near-white end of the sequential map so early trials stay visible
        cmap = ListedColormap(colormaps[PHASE_CMAPS.get(phase, "viridis")](np.linspace(0.35, 1, 256)))
        lo, hi = trial_no[idx[0]], trial_no[idx[-1]]
        norm = Normalize(vmin=lo, vmax=hi if hi > lo else lo + 1)
        for i in idx:
            colour = cmap(norm(trial_no[i])) if hi > lo else cmap(1.0)
            ax.plot(hand[i, :, 0], hand[i, :, 1], color=colour, lw=1.2)
        show = ["null"] + (["oracle", "field_ignoring"] if phase == "field" else
                           ["oracle"] if phase == "washout" else [])
        for key in show:
            if refs[key] is not None:
                style = dict(REF_STYLE[key])
                if key == "oracle" and phase == "washout":
                    style.update(alpha=0.5, label="oracle in the field")
                ax.plot(refs[key][:, 0] * 100, refs[key][:, 1] * 100, **style, zorder=4)
        _draw_target(ax, start, target)
        if phase == "field" and arrow is not None:
            _draw_field_arrow(ax, arrow)
        n = len(idx)
        ax.set_title(f"{phase} ({n} trial{'s' if n != 1 else ''}: {lo}-{hi})"
                     if n > 1 else f"{phase} (trial {lo})")
        ax.set_xlabel("hand x [cm]")
        ax.set_aspect("equal", adjustable="box")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best", framealpha=0.85)
        sm = ScalarMappable(norm=norm, cmap=cmap)
        cb = fig.colorbar(sm, ax=ax, orientation="horizontal", fraction=0.05, pad=0.02,
                          aspect=30)
        cb.set_label("trial")
        if hi - lo < 8:
            cb.set_ticks(list(range(lo, hi + 1)) if hi > lo else [lo])
        else:
            cb.locator = MaxNLocator(integer=True)
            cb.update_ticks()
    pts = [hand.reshape(-1, 2), start[None] * 100, target[None] * 100]
    pts += [r * 100 for r in refs.values() if r is not None]
    if arrow is not None:
        pts += [np.array([arrow[0] - 0.5 * arrow[1], arrow[0] + arrow[1]])]
    _set_limits(axes[0], np.concatenate(pts))
    axes[0].set_ylabel("hand y [cm]")
    fig.suptitle(_title(result, "Hand paths"))
    return fig


# --------------------------------------------------------------------------- learning curves
CURVES = (
    ("oracle_gap_m", "oracle gap [mm]", "largest distance to the oracle's path"),
    ("deviation_m", "deviation [mm]", "signed max deviation from null-field path (+ = left)"),
    ("mpd_m", "MPD [mm]", "signed max perpendicular deviation from the start-target line"),
    ("endpoint_error_m", "endpoint error [mm]", "distance of the final hand position to the target"),
)


def _shade_phases(ax, spans, trials, label=False):
    for phase, a, b in spans:
        x0, x1 = trials[a] - 0.5, trials[b] + 0.5
        ax.axvspan(x0, x1, color=PHASE_SHADE.get(phase, "#f4f4f4"), zorder=0, lw=0)
        if label:
            ax.text((x0 + x1) / 2, 1.02, phase, transform=ax.get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=9, color=PHASE_LINE.get(phase, "black"))


REF_CURVE_LABELS = {
    "oracle": "oracle (analytic, knows the trial's field)",
    "field_ignoring": "field-ignoring plan (the null-field plan executed in the field)",
}


def _reference_segments(ax, result, key, spans, trials):
    """Dashed per-phase levels of the reference planners' records; returns
    [(name, value [mm], x0, x1)] of the segments drawn."""
    ref = result.references
    drawn = []
    for name in ("oracle", "field_ignoring"):
        style = dict(REF_STYLE[name], label=REF_CURVE_LABELS[name])
        per_phase = ref.get(name)
        if not isinstance(per_phase, dict):
            continue
        for phase, a, b in spans:
            rec = per_phase.get(phase)
            v = _num(getattr(rec, key)) if rec is not None else math.nan
            if math.isfinite(v):
                lab = style["label"] if name not in [d[0] for d in drawn] else None
                x0, x1 = trials[a] - 0.5, trials[b] + 0.5
                ax.hlines(1000 * v, x0, x1, colors=style["color"],
                          linestyles=style["ls"], lw=1.4, label=lab, zorder=2)
                drawn.append((name, 1000 * v, x0, x1))
    return drawn


def _keep_trials_in_scale(ax, y, segments) -> None:
    """Scale the axis to the trials and the oracle when a field-ignoring level lies more
    than the trials' range beyond them; it is marked at the edge with its value instead
    of squashing the trials."""
    vals = [v for v in y if math.isfinite(v)]
    vals += [v for name, v, _, _ in segments if name == "oracle"]
    if not vals:
        return
    lo, hi = min(vals), max(vals)
    span = max(hi - lo, 1e-6)
    # off scale: drawing it would leave the trials less than half of the axis
    off = [(v, x0, x1) for name, v, x0, x1 in segments
           if name == "field_ignoring" and not lo - span <= v <= hi + span]
    lo, hi = lo - 0.08 * span, hi + 0.08 * span
    if not off:
        return
    ax.set_ylim(lo, hi)
    for v, x0, x1 in off:
        edge, va, arrow = (hi, "top", "\u2191") if v > hi else (lo, "bottom", "\u2193")
        ax.annotate(f"field-ignoring {v:.0f} mm {arrow} (off scale)",
                    ((x0 + x1) / 2, edge), ha="center", va=va, fontsize=7,
                    color=REF_STYLE["field_ignoring"]["color"])


def _exponential_fits(ax, result, trials, spans):
    """Overlay each phase's accepted fit a + b exp(-j/tau) of the oracle gap
    (``result.learning_fits()``); a refused fit is named with its reason."""
    from matplotlib.lines import Line2D

    fits = result.learning_fits()
    handles = []
    for ph, a, b in spans:
        fit = fits.get(ph)
        if ph == "baseline" or fit is None:
            continue
        if not fit["accepted"]:
            handles.append(Line2D([], [], color="none",
                                  label=f"{ph}: no exp. fit ({fit['reason']})"))
            continue
        j = np.linspace(0, b - a, 100)
        (line,) = ax.plot(np.asarray(trials[a]) + j,
                          1000 * (fit["a"] + fit["b"] * np.exp(-j / fit["tau_trials"])),
                          color="black", lw=1.0, ls=(0, (4, 2)), zorder=3,
                          label=f"{ph}: exp. fit tau = {fit['tau_trials']:.1f} trials, "
                                f"R\u00b2 = {fit['r2']:.2f}")
        handles.append(line)
    if handles:
        ax.legend(handles=handles, fontsize=7, loc="upper right", framealpha=0.85)


def plot_learning_curves(result, *, fig=None):
    """Oracle gap, deviation, MPD and endpoint error versus trial, phases shaded.

    The reference planners' values per phase (oracle, field-ignoring plan,
    from ``result.references``) are drawn as horizontal segments; a
    field-ignoring level far outside the trials' range is marked at the axis edge
    with its value instead of setting the scale. The
    exponentials ``a + b exp(-j / tau)`` of :meth:`scenarios.StudyResult.learning_fits`
    (the oracle gap of the field and of the washout trials, the same measure so
    the two tau compare) are drawn with tau and R^2 where accepted; a refused
    fit is named in the legend with its reason.

    Parameters
    ----------
    result : scenarios.StudyResult
        Records need ``trial``, ``phase`` and the measures ``oracle_gap_m``,
        ``deviation_m``, ``mpd_m``, ``endpoint_error_m`` [m].
    fig : matplotlib.figure.Figure, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    recs = result.records
    trials = _trial_numbers(result)
    phases = _phases(result)
    spans = _phase_spans(phases)
    fig = _figure(fig, (8.0, 9.0))
    axes = fig.subplots(len(CURVES), 1, sharex=True)
    for j, (ax, (key, ylabel, desc)) in enumerate(zip(axes, CURVES)):
        _shade_phases(ax, spans, trials, label=(j == 0))
        y = np.array([_num(getattr(r, key)) for r in recs]) * 1000.0
        for phase, a, b in spans:
            ax.plot(trials[a:b + 1], y[a:b + 1], "o-", ms=4, lw=1.4,
                    color=PHASE_LINE.get(phase, "black"))
        segments = _reference_segments(ax, result, key, spans, trials)
        _keep_trials_in_scale(ax, y, segments)
        if key == "oracle_gap_m":
            _exponential_fits(ax, result, trials, spans)
        if key in ("deviation_m", "mpd_m"):
            ax.axhline(0, color="black", lw=0.6)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    handles, labels = [], []
    for ax in axes:  # one figure legend for the reference planners
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels and "exp. fit" not in lab:
                handles.append(h)
                labels.append(lab)
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=len(handles), fontsize=8,
                   frameon=False)
    axes[-1].set_xlabel("trial")
    from matplotlib.ticker import MaxNLocator

    axes[-1].xaxis.set_major_locator(MaxNLocator(integer=True))
    if trials:
        axes[-1].set_xlim(trials[0] - 0.5, trials[-1] + 0.5)
    fig.suptitle(_title(result, "Learning curves"))
    return fig


def _num(v) -> float:
    return float(v) if isinstance(v, (int, float)) else float("nan")


def _trial_numbers(result) -> list[int]:
    """1-based trial number of each record (its position if it has none)."""
    return [r.trial if r.trial is not None else i + 1 for i, r in enumerate(result.records)]


# --------------------------------------------------------------------------- activations
def _selected_trials(phases) -> list[int]:
    sel = []
    for _, a, b in _phase_spans(phases):
        sel.extend([a] if a == b else [a, b])
    return sel


def plot_activations(result, *, trials=None, fig=None):
    """Muscle commands u(t) (and activations a(t)) of selected trials, one panel per muscle.

    For plants with activation states (Todorov-Li, MuJoCo: ``X`` holds
    ``(q, qdot, a)``) the activations are drawn as thin lines over the
    commands (steps); for the Kawato arm u is the activation.

    Parameters
    ----------
    result : scenarios.StudyResult
        Needs trajectories ``U`` (n_trials, N, 6) and ``t`` (N+1,) [s];
        uses ``X`` (n_trials, N+1, 4 + 6) if present.
    trials : sequence of int, optional
        0-based trial indices; default: first and last trial of each phase.
    fig : matplotlib.figure.Figure, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    U = _traj(result, "U")
    t = _traj(result, "t", required=False)
    n_steps = U.shape[1]
    if t is None or t.shape[0] < n_steps:
        t = np.arange(n_steps + 1) * float(result.config.get("dt", 0.01))
    phases = _phases(result)
    trial_no = _trial_numbers(result)
    sel = list(trials) if trials is not None else _selected_trials(phases)
    fig = _figure(fig, (10.0, 7.5))
    n_u = U.shape[2]
    cols = 2
    rows = int(math.ceil(n_u / cols))
    axes = fig.subplots(rows, cols, sharex=True, sharey=True, squeeze=False)
    styles = ["-", "--"]
    X = _traj(result, "X", required=False)
    act = X[..., 4:4 + n_u] if X is not None and X.ndim == 3 and X.shape[2] == 4 + n_u else None
    for m in range(n_u):
        ax = axes[m // cols][m % cols]
        for n, i in enumerate(sel):
            ph = phases[i]
            first = i == min(j for j in sel if phases[j] == ph)
            ax.stairs(U[i, :, m], t[:n_steps + 1], lw=1.4, baseline=None,
                      color=PHASE_LINE.get(ph, "black"), ls=styles[0 if first else 1],
                      label=f"trial {trial_no[i]} ({ph})")
            if act is not None:
                ax.plot(t[:act.shape[1]], act[i, :, m], lw=0.9, alpha=0.7,
                        color=PHASE_LINE.get(ph, "black"), ls=styles[0 if first else 1])
        name = MUSCLES[m] if m < len(MUSCLES) and n_u == 6 else f"u{m + 1}"
        ax.set_title(f"{name}: {MUSCLE_LONG.get(name, 'muscle')}", fontsize=10)
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
        if m % cols == 0:
            ax.set_ylabel("command u (steps)\nactivation a (lines)" if act is not None else "command u")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes[0][0].legend(fontsize=7, loc="upper right", framealpha=0.85)
    coact = [_num(result.records[i].coactivation) for i in sel]
    txt = ", ".join(f"{trial_no[i]}: {c:.3g}" for i, c in zip(sel, coact) if math.isfinite(c))
    what = "Muscle commands and activations" if act is not None else "Muscle commands"
    fig.suptitle(_title(result, what) + (f"\nco-activation index [s]  {txt}" if txt else ""))
    return fig


# --------------------------------------------------------------------------- receptive fields
def _rf_keys(result) -> list[str]:
    keys = [k for k in result.trajectories if k.startswith("rf_centers_")]
    return sorted(keys, key=lambda k: int(k.rsplit("_", 1)[1]) if k.rsplit("_", 1)[1].isdigit() else 0)


def _joint_input_indices(result) -> tuple[int, int]:
    names = result.config.get("rf_input_names")
    if isinstance(names, (list, tuple)):
        low = [str(n).lower() for n in names]
        for a, b in (("q1", "q2"), ("q_1", "q_2"), ("shoulder", "elbow")):
            if a in low and b in low:
                return low.index(a), low.index(b)
    return 0, 1


def _joint_path_groups(result):
    """[(label, colour, [X_i (N+1, n_x)])]: adaptation trials by phase, or reaching planners."""
    tr = result.trajectories
    if "X" in tr:
        X = np.asarray(tr["X"], dtype=float)
        phases = _phases(result)
        groups = []
        for ph in dict.fromkeys(phases):
            paths = [X[i] for i, p in enumerate(phases) if p == ph and i < len(X)]
            groups.append((f"{ph} trials", PHASE_LINE.get(ph, "black"), paths))
        return groups
    groups = []
    for planner, colour in (("analytic", "#4a7fbf"), ("learned", "#e08a3c")):
        if f"{planner}_X" in tr:
            groups.append((f"{planner}-model reaches", colour,
                           list(np.asarray(tr[f"{planner}_X"], dtype=float))))
    return groups


def plot_receptive_fields(result, *, fig=None):
    """Receptive-field centres of each learned output, projected on (q1, q2).

    The executed joint paths of all trials (coloured by phase) are drawn on
    top, to show which RFs the reaches visit. Outputs whose centres are all the
    same share one panel; a base model without receptive fields (the GP base, the
    plant's own model) is named in the title, not drawn.

    Parameters
    ----------
    result : scenarios.StudyResult
        Needs trajectories ``rf_centers_<k>`` (n_rf_k, n_in) in raw input
        units (rad for joint angles) and ``X`` (n_trials, N+1, n_x) (or, for
        reaching, ``analytic_X`` / ``learned_X``);
        ``config["rf_input_names"]`` locates q1, q2 (default: inputs 0, 1).
    fig : matplotlib.figure.Figure, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    keys = _rf_keys(result)
    if not keys:
        raise KeyError("result.trajectories has no rf_centers_<k> arrays")
    groups = _joint_path_groups(result)
    i1, i2 = _joint_input_indices(result)
    out_names = result.config.get("rf_output_names")

    def output_name(k):
        return (out_names[int(k)] if isinstance(out_names, (list, tuple)) and k.isdigit()
                and int(k) < len(out_names) else f"output {k}")

    def centres(key):
        k = key.rsplit("_", 1)[1]
        return (np.asarray(result.trajectories[key], dtype=float),
                np.asarray(result.trajectories.get(f"fast_rf_centers_{k}", np.empty((0, 2))),
                           dtype=float))

    first = centres(keys[0])
    same = len(keys) > 1 and all(
        all(a.shape == b.shape and np.array_equal(a, b) for a, b in zip(first, centres(key)))
        for key in keys[1:])
    names = {key: output_name(key.rsplit("_", 1)[1]) for key in keys}
    if same:  # one panel instead of identical copies
        names = {keys[0]: ", ".join(names.values()) + " (the same centres)"}
        keys = keys[:1]
    fig = _figure(fig, (5.2 * len(keys), 5.0))
    axes = fig.subplots(1, len(keys), sharex=True, sharey=True, squeeze=False)[0]
    model = result.config.get("model") or {}
    # a base model without receptive fields is named (not drawn) instead of counted
    base = {"gp-lwpr": f"a GP base of {model.get('gp_points', '?')} centres",
            "prior-lwpr": "the plant's own model"}.get(model.get("learner"))
    for ax, key in zip(axes, keys):
        c, cf = centres(key)
        if c.size:
            ax.scatter(np.degrees(c[:, i1]), np.degrees(c[:, i2]), s=10, color="#8e8e8e",
                       alpha=0.55, label=f"RF centres ({c.shape[0]})", zorder=2)
        if cf.size:
            ax.scatter(np.degrees(cf[:, i1]), np.degrees(cf[:, i2]), s=12, marker="x",
                       color="#c0392b", alpha=0.6, label=f"fast-model RF centres ({cf.shape[0]})",
                       zorder=2)
        for label, colour, paths in groups:
            for i, Xi in enumerate(paths):
                ax.plot(np.degrees(Xi[:, 0]), np.degrees(Xi[:, 1]), lw=1.0, alpha=0.8,
                        color=colour, label=label if i == 0 else None, zorder=3)
        start = result.config.get("start_deg")
        targets = result.config.get("targets_deg") or []
        if start:
            ax.plot(*start, "o", color="black", ms=7, zorder=5, label="start")
        for j, tq in enumerate(targets):
            ax.plot(*tq, "+", color="#2e7d32", ms=12, mew=2, zorder=5,
                    label="target" if j == 0 else None)
        name = names[key]
        if base is not None:
            title = f"{name}: {cf.shape[0]} fast RFs on {base} (not drawn)"
        else:
            title = f"{name}: {c.shape[0]} RFs" + (f" + {cf.shape[0]} fast RFs" if cf.size else "")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("shoulder q1 [deg]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best", framealpha=0.85)
    axes[0].set_ylabel("elbow q2 [deg]")
    fig.suptitle(_title(result, "LWPR receptive fields (centres projected on q1, q2)"))
    return fig


# --------------------------------------------------------------------------- reaching
def _reaching_paths(result):
    """{planner: (n_targets, N+1, 2)} hand paths of a reaching result."""
    out = {p: _traj(result, f"{p}_hand", required=False) for p in ("analytic", "learned")}
    out = {p: v for p, v in out.items() if v is not None}
    if not out:
        raise KeyError("reaching result has no 'analytic_hand' or 'learned_hand' trajectories")
    return out


def plot_reaching(result, *, fig=None):
    """Analytic-model vs learned-model iLQG reaches, per target.

    Left: hand paths (solid = analytic model, dashed = learned model), one
    colour per target. Right: executed cost and endpoint error per target and
    planner.

    Parameters
    ----------
    result : scenarios.StudyResult
        Of kind ``"reaching"``.
    fig : matplotlib.figure.Figure, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib import colormaps

    paths = _reaching_paths(result)
    start = _traj(result, "start_hand")
    targets = _traj(result, "target_hand").reshape(-1, 2)
    fig = _figure(fig, (12.0, 5.2))
    gs = fig.add_gridspec(2, 2, width_ratios=(1.3, 1.0))
    ax = fig.add_subplot(gs[:, 0])
    cmap = colormaps["tab10"]
    n_t = max(len(v) for v in paths.values())
    for j in range(n_t):
        col = cmap(j % 10)
        for planner, ls in (("analytic", "-"), ("learned", "--")):
            if planner in paths and j < len(paths[planner]):
                p = paths[planner][j] * 100
                ax.plot(p[:, 0], p[:, 1], ls=ls, color=col, lw=1.6,
                        label=f"{planner} model" if j == 0 else None)
        if j < len(targets):
            ax.add_patch(_circle(targets[j] * 100, 1.0, color=col, alpha=0.25))
            ax.plot(*(targets[j] * 100), "+", color=col, ms=11, mew=2)
            ax.annotate(f"T{j + 1}", targets[j] * 100, textcoords="offset points",
                        xytext=(6, 6), fontsize=8, color=col)
    ax.plot(*(start.reshape(-1, 2)[0] * 100), "o", color="black", ms=7, label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("hand x [cm]")
    ax.set_ylabel("hand y [cm]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title("hand paths (solid: analytic iLQG, dashed: iLQG-LD)")
    for row, (key, label, scale) in enumerate((("cost", "executed cost J", 1.0),
                                               ("endpoint_error_m", "endpoint error [mm]", 1000.0))):
        bx = fig.add_subplot(gs[row, 1])
        width = 0.38
        for k, planner in enumerate(("analytic", "learned")):
            recs = [r for r in result.records if r.planner == planner]
            vals = [_num(getattr(r, key)) * scale for r in recs]
            x = np.arange(len(vals)) + (k - 0.5) * width
            bx.bar(x, vals, width, label=f"{planner} model",
                   color="#4a7fbf" if planner == "analytic" else "#e08a3c")
        bx.set_xticks(np.arange(n_t), [f"T{j + 1}" for j in range(n_t)])
        finite = [v for v in (_num(getattr(r, key)) * scale for r in result.records)
                  if math.isfinite(v) and v > 0]
        if key == "cost" and finite and max(finite) > 30 * min(finite):
            bx.set_yscale("log")  # learned costs can be orders of magnitude above analytic
            label += " (log)"
        bx.set_ylabel(label)
        bx.grid(alpha=0.3, axis="y")
        if row == 0:
            bx.legend(fontsize=8)
    fig.suptitle(_title(result, "Reaching: analytic model vs learned model"))
    return fig


# --------------------------------------------------------------------------- saving
ADAPTATION_FIGURES = (
    ("hand_paths", plot_hand_paths),
    ("learning_curves", plot_learning_curves),
    ("activations", plot_activations),
    ("receptive_fields", plot_receptive_fields),
)
REACHING_FIGURES = (("reaching", plot_reaching), ("receptive_fields", plot_receptive_fields))


def save_study_figures(result, out_dir, *, dpi: int = 130, formats=("png",)) -> dict[str, Path]:
    """Draw the standard figures of ``result`` and save them in ``out_dir``.

    Adaptation: ``hand_paths``, ``learning_curves``, ``activations``,
    ``receptive_fields``. Reaching: ``reaching``, ``receptive_fields``.
    ``receptive_fields`` is drawn only if the result holds RF centres. Each
    file is written atomically.

    Parameters
    ----------
    result : scenarios.StudyResult
        Its ``kind`` picks the figures.
    out_dir : str or path-like
        Existing or new folder.
    dpi : int, default=130
        Resolution of PNG files [dots per inch], >= 10.
    formats : sequence of {"png", "pdf", "svg"}, default=("png",)
        File formats; every figure is written in each.

    Returns
    -------
    dict of str to Path
        Figure name -> file written in the first format; ``<name>.<format>`` -> file
        for the other formats.
    """
    from ilqg_ld.io import atomic_write_bytes

    formats = [formats] if isinstance(formats, str) else list(formats)
    if not formats or any(f not in ("png", "pdf", "svg") for f in formats):
        raise ValueError(f"formats must be among ['png', 'pdf', 'svg'], got {formats!r}")
    if isinstance(dpi, bool) or not isinstance(dpi, int) or dpi < 10:
        raise ValueError(f"dpi must be a whole number >= 10, got {dpi!r}")
    specs = REACHING_FIGURES if result.kind == "reaching" else ADAPTATION_FIGURES
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = {}
    for name, func in specs:
        if name == "receptive_fields" and not _rf_keys(result):
            continue
        fig = func(result)
        for i, fmt in enumerate(formats):
            buf = io.BytesIO()
            fig.savefig(buf, format=fmt, dpi=dpi)
            key = name if i == 0 else f"{name}.{fmt}"
            written[key] = atomic_write_bytes(out / f"{name}.{fmt}", buf.getvalue())
    return written
