"""The figures of the studies (one point or box per many runs): robustness boxes, sensitivity
curves, the control-energy trade-off and the long-horizon panels; drawn in the paper figures' style
(:mod:`nhmr_exp.report.plots`)."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from nhmr_exp.report.common import controller_label, controller_sort_key
from nhmr_exp.report.plots import (
    _LEGEND_ROW,
    _RC,
    FONT_SIZE,
    PANEL_SIZE,
    _last_finite,
    _legend,
    _new_figure,
    _note,
    _plot,
    _save,
    _series,
    check_formats,
    controller_colors,
    controller_styles,
)
from nhmr_exp.report.quantities import QUANTITIES

if TYPE_CHECKING:
    pass


#: Figures of robustness and sensitivity sweeps (drawn only for such sweeps): stem -> caption.
STUDY_FIGURES: dict[str, str] = {
    "robustness_box": "distribution of L²[η1], L²[η2] and peak |τ| over the completed runs, per variant "
    "(boxes: quartiles, whiskers: 1.5 IQR, dots: outliers), grouped by disturbance amplitude "
    "when it is swept and pooled over every other condition and seed.",
    "l2_vs_disturbance_scale": "L²[η1], L²[η2] and peak |τ| against the disturbance amplitude "
    "(mean over the completed runs, pooled over seeds and the other conditions; bars: 95 % t-interval).",
    "sensitivity_alpha": "L²[η1], L²[η2] and peak |τ| against the fractional order α (mean over seeds, bars: 95 % "
    "t-interval); smc_rbf has no α: its line is the integer-order surface S = η̇ + λη at every α.",
    "sensitivity_nodes": "L²[η1], L²[η2] and peak |τ| against the number N of RBF nodes (mean over seeds, bars: 95 % t-interval).",
    "tradeoff": "L²[η1], L²[η2] against control energy and chattering, one point per controller (and adaptation law), "
    "mean over the completed runs; hollow markers are dominated in that plane.",
    "long_w_hat": "norm ‖Ŵ‖_F of the network weights (eq. 19) over the long horizon, one panel per adaptation law, "
    "one curve per controller (× = divergence).",
    "long_mu_hat": "adaptive bound μ̂(t) = Hᵀφ̂ (eq. 15) over the long horizon, one panel per adaptation law "
    "(× = divergence).",
    "long_rms_eta1": "RMS of η1 per 300 s window over the long horizon, one panel per adaptation law.",
    "long_peak_tau": "peak wheel torque |τ| per 10 s window over the long horizon, one panel per adaptation law "
    "(× = divergence).",
}


# --------------------------------------------------------------------------
# Robustness and sensitivity figures (one point or box per many runs)
# --------------------------------------------------------------------------

#: the quantities of the box and parameter figures (one panel each) and their axis labels
_QUANTITY_AXES = {q: QUANTITIES[q].axis for q in ("L2_eta1", "L2_eta2", "peak_tau")}


def _maybe_log_y(ax, arrays: Sequence[np.ndarray]) -> None:
    """Log y-axis when the positive values span more than a factor 30."""
    vals = [np.asarray(a, dtype=float) for a in arrays]
    vals = [v[np.isfinite(v) & (v > 0)] for v in vals]
    vals = [v for v in vals if v.size]
    if vals:
        both = np.concatenate(vals)
        if both.max() > 30.0 * both.min():
            ax.set_yscale("log")


def _num_sort(values) -> list:
    def key(v):
        try:
            return (0, float(v), "")
        except (TypeError, ValueError):
            return (1, 0.0, str(v))

    return sorted(values, key=key)


def box_figure(
    runs: pd.DataFrame,
    out_dir: str | os.PathLike,
    *,
    stem: str = "robustness_box",
    group_label: str = "disturbance amplitude (disturbance.scale)",
    formats: Sequence[str] = ("png", "pdf"),
) -> list[Path]:
    """Box plots of ``L2_eta1``, ``L2_eta2``, ``peak_tau`` (one panel each), one box per
    variant (``controller`` column); if ``runs`` has a ``group`` column, the boxes are
    grouped by its values (numeric order) along x.  Returns the written paths."""
    if not len(runs):
        raise ValueError("box_figure: no runs to plot")
    fmts = check_formats(formats)
    out = Path(out_dir)
    order = sorted(runs["controller"].astype(str).unique(), key=controller_sort_key)
    colors = controller_colors(order)
    grouped = "group" in runs.columns and runs["group"].nunique() > 1
    groups = _num_sort(runs["group"].unique()) if grouped else [None]
    n_boxes = len(groups) * len(order)
    width = max(PANEL_SIZE[0], 0.28 * n_boxes + 1.2)
    from matplotlib.patches import Patch

    written: list[Path] = []
    with matplotlib.rc_context(_RC):
        fig = _new_figure(len(_QUANTITY_AXES), len(order))
        fig.set_size_inches(width, fig.get_size_inches()[1])
        axes = fig.subplots(len(_QUANTITY_AXES), 1, sharex=True, squeeze=False)[:, 0]
        for ax, (q, ylabel) in zip(axes, _QUANTITY_AXES.items()):
            arrays = []
            for gi, g in enumerate(groups):
                for ci, ctrl in enumerate(order):
                    sel = runs["controller"].astype(str) == ctrl
                    if g is not None:
                        sel &= runs["group"] == g
                    v = pd.to_numeric(runs.loc[sel, q], errors="coerce").to_numpy(dtype=float)
                    v = v[np.isfinite(v)]
                    if not v.size:
                        continue
                    arrays.append(v)
                    pos = gi * (len(order) + 1) + ci
                    bp = ax.boxplot(
                        v,
                        positions=[pos],
                        widths=0.7,
                        patch_artist=True,
                        manage_ticks=False,
                        flierprops={"marker": ".", "markersize": 2.5, "markeredgecolor": colors[ctrl]},
                        medianprops={"color": "black", "linewidth": 0.9},
                    )
                    for box in bp["boxes"]:
                        box.set_facecolor(colors[ctrl])
                        box.set_alpha(0.75)
            ax.set_ylabel(ylabel)
            _maybe_log_y(ax, arrays)
        if grouped:
            centres = [gi * (len(order) + 1) + (len(order) - 1) / 2 for gi in range(len(groups))]
            axes[-1].set_xticks(centres, [str(g) for g in groups])
            axes[-1].set_xlabel(group_label)
        else:
            axes[-1].set_xticks(range(len(order)), order)
        axes[-1].set_xlim(-0.8, n_boxes + len(groups) - 1.2)
        handles = [Patch(facecolor=colors[c], alpha=0.75, label=controller_label(c)) for c in order]
        fig.legend(handles=handles, loc="outside upper center", ncols=1, frameon=False)
        try:
            written += _save(fig, out, stem, fmts)
        finally:
            fig.clear()
    return written


def param_figure(
    summary: pd.DataFrame,
    out_dir: str | os.PathLike,
    *,
    stem: str,
    xlabel: str,
    logx: bool = False,
    formats: Sequence[str] = ("png", "pdf"),
) -> list[Path]:
    """``L2_eta1``, ``L2_eta2`` and ``peak_tau`` (one panel each) against a swept parameter.

    ``summary`` has one row per (controller, value) with ``<q>_mean``, ``<q>_ci_low``,
    ``<q>_ci_high`` (as made by :func:`nhmr_exp.report.param_summary`): one line per
    variant through the means, with the confidence interval as error bars where it
    exists.  Values where every run diverged are marked × on the x-axis.
    """
    if not len(summary):
        raise ValueError("param_figure: nothing to plot")
    fmts = check_formats(formats)
    out = Path(out_dir)
    order = sorted(summary["controller"].astype(str).unique(), key=controller_sort_key)
    colors = controller_colors(order)
    written: list[Path] = []
    # dodge the variants a little along x so that their error bars do not hide each other
    values = np.unique(summary["value"].to_numpy(dtype=float))
    if logx and values.size > 1 and values.min() > 0:
        step = 0.012 * math.log10(values.max() / values.min())
        dodge = {c: 10.0 ** ((i - (len(order) - 1) / 2) * step) for i, c in enumerate(order)}
    else:
        step = 0.012 * (values.max() - values.min()) if values.size > 1 else 0.0
        dodge = {c: (i - (len(order) - 1) / 2) * step for i, c in enumerate(order)}
    with matplotlib.rc_context(_RC):
        fig = _new_figure(len(_QUANTITY_AXES), len(order))
        axes = fig.subplots(len(_QUANTITY_AXES), 1, sharex=True, squeeze=False)[:, 0]
        for ax, (q, ylabel) in zip(axes, _QUANTITY_AXES.items()):
            arrays = []
            for ctrl in order:
                sub = summary[summary["controller"].astype(str) == ctrl].sort_values("value")
                x = sub["value"].to_numpy(dtype=float)
                x = x * dodge[ctrl] if (logx and values.size > 1 and values.min() > 0) else x + dodge[ctrl]
                y = sub[f"{q}_mean"].to_numpy(dtype=float)
                lo = sub[f"{q}_ci_low"].to_numpy(dtype=float)
                hi = sub[f"{q}_ci_high"].to_numpy(dtype=float)
                ok = np.isfinite(y)
                arrays.append(y)
                err = np.vstack([np.where(np.isfinite(lo), y - lo, 0.0), np.where(np.isfinite(hi), hi - y, 0.0)])
                ax.errorbar(
                    x[ok],
                    y[ok],
                    yerr=err[:, ok],
                    color=colors[ctrl],
                    marker="o",
                    markersize=3,
                    capsize=2,
                    elinewidth=0.7,
                    label=controller_label(ctrl),
                )
                if (~ok).any():
                    ax.plot(
                        x[~ok],
                        np.zeros((~ok).sum()),
                        linestyle="none",
                        marker="x",
                        color=colors[ctrl],
                        markersize=5,
                        transform=ax.get_xaxis_transform(),
                    )
            ax.set_ylabel(ylabel)
            _maybe_log_y(ax, arrays)
        if logx:
            axes[-1].set_xscale("log")
            axes[-1].set_xticks(values, [f"{v:g}" for v in values])
            axes[-1].minorticks_off()
        axes[-1].set_xlabel(xlabel)
        if any(not np.isfinite(summary[f"{q}_mean"].to_numpy(dtype=float)).all() for q in _QUANTITY_AXES):
            from matplotlib.lines import Line2D

            axes[0].add_line(
                Line2D([], [], linestyle="none", marker="x", color="0.3", label="on the x-axis: every run diverged")
            )
        _legend(fig)
        try:
            written += _save(fig, out, stem, fmts)
        finally:
            fig.clear()
    return written


# --------------------------------------------------------------------------
# Trade-off and long-horizon figures
# --------------------------------------------------------------------------


def _point_label(row: Mapping) -> str:
    ad = str(row.get("adaptation") or "")
    return controller_label(row["controller"]) + (f" [{ad}]" if ad else "")


def tradeoff_figure(
    table: pd.DataFrame, out_dir: str | os.PathLike, *, stem: str = "tradeoff", formats: Sequence[str] = ("png", "pdf")
) -> list[Path]:
    """L²[η1] and L²[η2] (rows) against control energy and chattering (columns), one point per
    row of ``table`` (:func:`nhmr_exp.report.studies.tradeoff_table`): filled markers on the
    Pareto front of that plane, hollow markers for dominated points.  Returns the written paths."""
    fmts = check_formats(formats)
    rows = table.to_dict("records")
    order = sorted({str(r["controller"]) for r in rows}, key=controller_sort_key)
    styles = controller_styles(order)
    adaptations = sorted({str(r.get("adaptation") or "") for r in rows})
    fill = {a: k for k, a in enumerate(adaptations)}
    with matplotlib.rc_context(_RC):
        fig = Figure(
            figsize=(2 * PANEL_SIZE[0], 2 * PANEL_SIZE[1] + _LEGEND_ROW * (len(rows) + 1)), layout="constrained"
        )
        FigureCanvasAgg(fig)
        axes = fig.subplots(2, 2, squeeze=False)
        for i, comp in enumerate(("eta1", "eta2")):
            for j, cost in enumerate(("energy", "chattering")):
                ax = axes[i, j]
                for r in rows:
                    st = styles[str(r["controller"])]
                    dom = bool(r.get(f"dominated_{cost}_{comp}", False))
                    x, y = float(r[cost]), float(r[f"L2_{comp}"])
                    if not (math.isfinite(x) and math.isfinite(y)):
                        continue
                    ms = 6 + 1.5 * fill[str(r.get("adaptation") or "")]
                    ax.plot(
                        x,
                        y,
                        linestyle="none",
                        marker=st["marker"],
                        markersize=ms,
                        color=st["color"],
                        markerfacecolor="white" if dom else st["color"],
                        markeredgewidth=1.0,
                        label=_point_label(r) + (" (dominated)" if r.get("dominated") else ""),
                    )
                ax.set_xlabel(QUANTITIES[cost].axis)
                ax.set_ylabel(_QUANTITY_AXES[f"L2_{comp}"])
                _maybe_log_y(ax, [np.array([float(r[f"L2_{comp}"]) for r in rows])])
                xs = np.array([float(r[cost]) for r in rows])
                xs = xs[np.isfinite(xs) & (xs > 0)]
                if xs.size and xs.max() > 30 * xs.min():
                    ax.set_xscale("log")
        from matplotlib.lines import Line2D

        handles = [
            Line2D(
                [],
                [],
                linestyle="none",
                marker=styles[str(r["controller"])]["marker"],
                markersize=6 + 1.5 * fill[str(r.get("adaptation") or "")],
                color=styles[str(r["controller"])]["color"],
                label=_point_label(r) + (" (dominated on all four)" if r.get("dominated") else ""),
            )
            for r in rows
        ]
        handles.append(
            Line2D(
                [],
                [],
                linestyle="none",
                marker="o",
                markersize=6,
                color="0.4",
                markerfacecolor="white",
                label="hollow: dominated in that plane (another point is no worse on both axes)",
            )
        )
        fig.legend(handles=handles, loc="outside upper center", ncols=1, frameon=False)
        try:
            return _save(fig, Path(out_dir), stem, fmts)
        finally:
            fig.clear()


def _window_peaks(t: np.ndarray, y: np.ndarray, window: float) -> tuple[np.ndarray, np.ndarray]:
    """Peak |y| per window of ``window`` seconds: (window starts [s], peaks), shape (k,) each."""
    ok = np.isfinite(t) & np.isfinite(y)
    t, y = t[ok], np.abs(y[ok])
    if not t.size:
        return np.array([]), np.array([])
    idx = np.floor((t - t[0]) / window).astype(int)
    k = int(idx.max()) + 1
    peaks = np.full(k, np.nan)
    np.fmax.at(peaks, idx, y)
    return t[0] + window * np.arange(k), peaks


def _law_of(label: str) -> str:
    return label.split(" [", 1)[1].rstrip("]") if " [" in label else ""


def long_horizon_figures(
    runs: Mapping[str, pd.DataFrame],
    out_dir: str | os.PathLike,
    *,
    diverged: Mapping[str, float] | None = None,
    windows: Mapping[str, pd.DataFrame] | None = None,
    window: float = 10.0,
    formats: Sequence[str] = ("png", "pdf"),
) -> list[Path]:
    """Figures of a long-horizon study, one panel per adaptation law and one curve per controller
    (``runs`` keyed by ``controller [law]``): ``long_w_hat`` (‖Ŵ‖_F(t) of eq. 19), ``long_mu_hat``
    (the adaptive bound μ̂(t) of eq. 15), ``long_rms_eta1`` (RMS η1 per window of ``windows``, the
    frames of :func:`nhmr_exp.report.studies.window_stats`) and ``long_peak_tau`` (peak |τ| of both
    wheels per ``window`` s), log scales.  ``diverged`` maps the labels of diverged runs to their
    divergence time [s] (marked ×).  Returns the paths."""
    fmts = check_formats(formats)
    diverged = dict(diverged or {})
    windows = dict(windows or {})
    labels = list(runs)
    laws: list[str] = []
    for lab in labels:
        if _law_of(lab) not in laws:
            laws.append(_law_of(lab))
    ctrls = sorted({lab.split(" [")[0] for lab in labels}, key=controller_sort_key)
    styles_by_ctrl = controller_styles(ctrls)
    written: list[Path] = []
    ylabels = {
        "long_w_hat": r"$\|\hat W\|_F$ (eq. 19)",
        "long_mu_hat": r"$\hat\mu = H^\top\hat\phi$ (eq. 15)",
        "long_rms_eta1": r"RMS $\eta_1$ per window [m]",
        "long_peak_tau": rf"peak $|\tau|$ per {window:g} s [N$\cdot$m]",
    }

    def curve(stem: str, lab: str) -> tuple[np.ndarray, np.ndarray, dict] | None:
        frame = runs[lab]
        t = _series(frame, "time")
        if t is None:
            return None
        extra: dict = {}
        if stem in ("long_w_hat", "long_mu_hat"):
            y = _series(frame, "w_hat_norm" if stem == "long_w_hat" else "mu_hat")
            if y is None:
                return None
            return t, np.where(y > 0, y, np.nan), extra
        if stem == "long_rms_eta1":
            win = windows.get(lab)
            if win is None or not len(win):
                return None
            x = pd.to_numeric(win["t_start"], errors="coerce").to_numpy(dtype=float)
            y = pd.to_numeric(win["rms_eta1"], errors="coerce").to_numpy(dtype=float)
            return x, np.where(y > 0, y, np.nan), {"drawstyle": "steps-post", "markevery": 1}
        r, lft = _series(frame, "tau_right"), _series(frame, "tau_left")
        if r is None or lft is None:
            return None
        x, y = _window_peaks(t, np.fmax(np.abs(r), np.abs(lft)), window)
        return x, y, {"drawstyle": "steps-post", "markevery": 1}

    with matplotlib.rc_context(_RC):
        for stem in ("long_w_hat", "long_mu_hat", "long_rms_eta1", "long_peak_tau"):
            fig = _new_figure(len(laws), len(ctrls) + len(diverged))
            fig.set_size_inches(2 * PANEL_SIZE[0], fig.get_size_inches()[1])
            axes = fig.subplots(len(laws), 1, sharex=True, squeeze=False)[:, 0]
            for ax, law in zip(axes, laws):
                drawn = False
                for lab in labels:
                    if _law_of(lab) != law:
                        continue
                    got = curve(stem, lab)
                    if got is None or not np.isfinite(got[1]).any():
                        continue
                    x, y, extra = got
                    ctrl = lab.split(" [")[0]
                    base = styles_by_ctrl.get(ctrl, {"color": "0.3", "marker": "o"})
                    st = {"color": base["color"], "marker": base["marker"], "markersize": 3.0, "markevery": 0.12}
                    st.update(extra)
                    name = ctrl + (f" (diverged at t = {diverged[lab]:.4g} s)" if lab in diverged else "")
                    _plot(ax, x, y, label=name, **st)
                    drawn = True
                    if lab in diverged:
                        i = _last_finite(x, y)
                        if i is not None:
                            ax.plot(x[i], y[i], marker="x", color=st["color"], markersize=7, markeredgewidth=1.5)
                if drawn:
                    ax.set_yscale("log")
                else:
                    _note(ax, "not recorded", loc="upper left")
                ax.set_title(f"gains.adaptation = {law}" if law else "", fontsize=FONT_SIZE)
                ax.set_ylabel(ylabels[stem])
            axes[-1].set_xlabel("time $t$ [s]")
            _legend(fig)
            try:
                written += _save(fig, Path(out_dir), stem, fmts)
            finally:
                fig.clear()
    return written


__all__ = ["STUDY_FIGURES", "box_figure", "long_horizon_figures", "param_figure", "tradeoff_figure"]
