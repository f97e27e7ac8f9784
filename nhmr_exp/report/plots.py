"""The paper's figures, overlaying the variants of a sweep.

This is the only module that uses matplotlib.  It draws on the Agg canvas
through the object-oriented :class:`matplotlib.figure.Figure` API, so it
neither touches pyplot's global figure registry nor needs a display, and no
figure outlives :func:`make_figures`.

Each figure is sized for a paper column (about 3.5 × 2.6 in per panel, 8 pt
text, 200 dpi PNG) and saved atomically in every requested format.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from nhmr_exp.report.common import DISPLAYS, ReportIOError, atomic_write, controller_label, controller_sort_key

if TYPE_CHECKING:
    from matplotlib.typing import RcKeyType

__all__ = [
    "ENVELOPE_BUCKETS",
    "FIGURES",
    "check_formats",
    "controller_colors",
    "controller_styles",
    "envelope_indices",
    "make_figures",
    "reference_path",
]

#: File stem → one-line caption, in figure order.
FIGURES: dict[str, str] = {
    "fig1_position_errors": "position tracking errors η1(t), η2(t) (η = v_d − v); insets: zoom on the second half.",
    "fig2_velocity_errors": "velocity tracking errors η̇1(t), η̇2(t); insets: zoom on the second half.",
    "fig3_v1_tracking": "tracking of the first reduced coordinate v1 (y-direction position for the y–θ reduction) and its reference; below, the error v1 − v_d1 (inset: second half).",
    "fig4_v2_tracking": "tracking of the orientation θ (v2) and its reference; below, the error v2 − v_d2 (inset: second half).",
    "fig5_nu1_tracking": "tracking of the first reduced velocity ν1 (y-direction velocity for the y–θ reduction) and its reference.",
    "fig6_nu2_tracking": "tracking of the angular velocity θ̇ (ν2) and its reference.",
    "fig7_xy_path": "x–y path of the robot and the reference path (o = start); below, the distance from the reference point at the same time (log scale).",
    "fig8_wheel_torques": "wheel torques τ_right(t) (solid) and τ_left(t) (dashed), one panel per controller, each on its own scale.",
}


PANEL_SIZE = (3.5, 2.6)  # inches per panel
FONT_SIZE = 8
PNG_DPI = 200
_LEGEND_ROW = 0.17  # inches per legend entry (outside, above the panels)

_RC: dict[RcKeyType, Any] = {
    "font.size": FONT_SIZE,
    "axes.titlesize": FONT_SIZE,
    "axes.labelsize": FONT_SIZE,
    "xtick.labelsize": FONT_SIZE,
    "ytick.labelsize": FONT_SIZE,
    "legend.fontsize": FONT_SIZE,
    "axes.linewidth": 0.6,
    "lines.linewidth": 1.1,
    "axes.grid": True,
    "grid.linewidth": 0.4,
    "grid.alpha": 0.4,
    "axes.formatter.limits": (-3, 4),
    # TrueType (Type 42) fonts in PDF/PS: publishers' checkers reject Type 3 fonts
    "pdf.fonttype": 42,
    "ps.fonttype": 42,
}

# Okabe–Ito colour-blind-safe palette: a controller's own colour from its display facts (its
# YAML's display: node), the rest cycle (in display order) through the remaining ones.
_OTHER_COLORS = ("#CC79A7", "#E69F00", "#882255", "#999933", "#44AA99", "#332288", "#AA4499")
_REF_STYLE: dict[str, Any] = {"color": "black", "linestyle": "--", "linewidth": 0.9}

# Symbol and unit of each reduced coordinate, per reduction (mathtext).
_REDUCTIONS: dict[str, dict[str, tuple[str, str]]] = {
    "y_theta": {
        "v1": ("y", "m"),
        "v2": (r"\theta", "rad"),
        "nu1": (r"\dot{y}", "m/s"),
        "nu2": (r"\dot{\theta}", "rad/s"),
    },
    "v_omega": {"v1": ("s", "m"), "v2": (r"\theta", "rad"), "nu1": ("u", "m/s"), "nu2": (r"\omega", "rad/s")},
}
# braced, so that "{v_1}_d" stays one subscript (an unknown reduction crashed mathtext with "v_1_d")
_GENERIC = {"v1": ("{v_1}", ""), "v2": ("{v_2}", ""), "nu1": (r"{\nu_1}", ""), "nu2": (r"{\nu_2}", "")}


# Grayscale-safe: every controller also gets its own line style and marker.
#: (line style: a name or matplotlib's (offset, on-off dash sequence), marker)
_OTHER_STYLES = (
    ("-.", "D"),
    ((0, (5, 1, 1, 1, 1, 1)), "v"),
    ((0, (1, 1)), "P"),
    ((0, (8, 2)), "X"),
    ((0, (3, 1, 3, 3)), "*"),
    ("-", "<"),
    ("--", ">"),
    (":", "h"),
)


def _linestyle(value: Any) -> Any:
    """A display node's line style for matplotlib: a name, or ``[offset, [on, off, ...]]`` as
    matplotlib's ``(offset, (on, off, ...))``."""
    if isinstance(value, list) and len(value) == 2 and isinstance(value[1], list):
        return (value[0], tuple(value[1]))
    return value


def controller_styles(names: Sequence[str]) -> dict[str, dict]:
    """Matplotlib line properties per controller: colour, line style and marker (with a spacing
    so that markers of different curves do not coincide), distinguishable in grayscale."""
    colors = controller_colors(names)
    styles: dict[str, dict] = {}
    claimed = {DISPLAYS[n]["marker"] for n in names if "marker" in DISPLAYS.get(n, {})}  # not handed out again
    free = [st for st in _OTHER_STYLES if st[1] not in claimed] or list(_OTHER_STYLES)
    k = 0
    for i, name in enumerate(sorted(names, key=controller_sort_key)):
        own = DISPLAYS.get(name, {})
        if "linestyle" in own and "marker" in own:
            ls, marker = _linestyle(own["linestyle"]), own["marker"]
        else:
            ls, marker = free[k % len(free)]
            k += 1
        styles[name] = {
            "color": colors[name],
            "linestyle": ls,
            "marker": marker,
            "markersize": 3.0,
            "markevery": (0.03 * (i % 4), 0.14),
        }
    return styles


def controller_colors(names: Sequence[str]) -> dict[str, str]:
    """A fixed colour per controller: the paper's variants always get the same one."""
    colors: dict[str, str] = {}
    claimed = {str(DISPLAYS[n]["color"]).lower() for n in names if "color" in DISPLAYS.get(n, {})}  # not again
    free = [c for c in _OTHER_COLORS if c.lower() not in claimed] or list(_OTHER_COLORS)
    k = 0
    for name in sorted(names, key=controller_sort_key):
        if "color" in DISPLAYS.get(name, {}):
            colors[name] = DISPLAYS[name]["color"]
        else:
            colors[name] = free[k % len(free)]
            k += 1
    return colors


def _unit(u: str) -> str:
    return f" [{u}]" if u else ""


# --------------------------------------------------------------------------
# Figure specifications
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class _Panel:
    column: str  # signal plotted for every variant
    ylabel: str
    reference: str | None = None  # signal drawn once, black dashed
    ref_label: str = ""
    minus: str | None = None  # plot column - minus (an error panel under a tracking panel)
    inset: bool = False  # zoom on the second half of the horizon, where the curves overlap


def _specs(reduction: str) -> dict[str, list[_Panel]]:
    sym = _REDUCTIONS.get(reduction, _GENERIC)
    (v1, u1), (v2, u2) = sym["v1"], sym["v2"]
    (n1, w1), (n2, w2) = sym["nu1"], sym["nu2"]
    return {
        "fig1_position_errors": [
            _Panel("eta1", rf"$\eta_1 = {v1}_d - {v1}$" + _unit(u1), inset=True),
            _Panel("eta2", rf"$\eta_2 = {v2}_d - {v2}$" + _unit(u2), inset=True),
        ],
        "fig2_velocity_errors": [
            _Panel("eta_dot1", r"$\dot{\eta}_1$" + _unit(w1), inset=True),
            _Panel("eta_dot2", r"$\dot{\eta}_2$" + _unit(w2), inset=True),
        ],
        "fig3_v1_tracking": [
            _Panel("v1", f"${v1}$" + _unit(u1), "vd1", f"reference ${v1}_d$"),
            _Panel("v1", f"${v1} - {v1}_d$" + _unit(u1), minus="vd1", inset=True),
        ],
        "fig4_v2_tracking": [
            _Panel("v2", f"${v2}$" + _unit(u2), "vd2", f"reference ${v2}_d$"),
            _Panel("v2", f"${v2} - {v2}_d$" + _unit(u2), minus="vd2", inset=True),
        ],
        "fig5_nu1_tracking": [_Panel("nu1", f"${n1}$" + _unit(w1), "vd_dot1", f"reference ${n1}_d$")],
        "fig6_nu2_tracking": [_Panel("nu2", f"${n2}$" + _unit(w2), "vd_dot2", f"reference ${n2}_d$")],
        "fig8_wheel_torques": [
            _Panel("tau_right", r"$\tau_\mathrm{right}$ [N$\cdot$m]"),
            _Panel("tau_left", r"$\tau_\mathrm{left}$ [N$\cdot$m]"),
        ],
    }


# --------------------------------------------------------------------------
# Drawing helpers
# --------------------------------------------------------------------------


#: Time buckets per drawn curve (:func:`envelope_indices`): about two per pixel of a panel
#: (3.5 in at 200 dpi = 700 px), so a curve of any length is drawn from at most ~3000 samples.
ENVELOPE_BUCKETS = 1500


def envelope_indices(t: np.ndarray, *ys: np.ndarray, buckets: int = ENVELOPE_BUCKETS) -> np.ndarray:
    """Indices of the samples that draw ``ys`` against ``t`` as they look at the figure's resolution.

    The time range is cut into ``buckets`` equal buckets; in each bucket the samples where each
    of ``ys`` takes its minimum and its maximum are kept (so a chattering torque still reaches
    its true extremes and fills its band), with the first and last finite sample of every
    finite stretch.  A non-finite sample (in ``t`` or any of ``ys``) after a finite one is kept
    too, so the drawn line breaks where the data has a gap and never bridges it.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Non-decreasing sample times [s] (any other order: every index is returned).
    *ys : ndarray, shape (n,) each
        The signals drawn (both coordinates for an x–y path); none means ``t`` itself.
    buckets : int
        Number of time buckets (>= 1).

    Returns
    -------
    ndarray of int, shape (m,)
        Increasing indices into the samples, m <= n; every index when n is already small
        (n <= 2 · buckets · len(ys)).
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    ys = tuple(np.asarray(y, dtype=float).reshape(-1) for y in ys) or (t,)
    n = t.size
    if buckets < 1:
        raise ValueError(f"envelope_indices: buckets={buckets}: must be >= 1")
    if any(y.size != n for y in ys):
        raise ValueError("envelope_indices: every signal needs the length of t")
    everything = np.arange(n)
    if n <= 2 * buckets * len(ys):
        return everything
    finite = np.isfinite(t)
    for y in ys:
        finite &= np.isfinite(y)
    f = np.flatnonzero(finite)
    if f.size < 2 or np.any(np.diff(t[f]) < 0):
        return everything
    t0, t1 = t[f[0]], t[f[-1]]
    if not t1 > t0:
        return everything
    bucket = np.minimum(((t[f] - t0) * (buckets / (t1 - t0))).astype(np.int64), buckets - 1)
    stretch = np.cumsum(~finite)[f]  # +1 after every non-finite sample: buckets never cross a gap
    group = stretch * buckets + bucket  # non-decreasing along f
    new = np.empty(f.size, dtype=bool)
    new[0] = True
    np.not_equal(group[1:], group[:-1], out=new[1:])
    gid = np.cumsum(new) - 1
    first = np.flatnonzero(new)
    last = np.append(first[1:] - 1, f.size - 1)
    keep = [
        f[first[np.r_[True, stretch[first[1:]] != stretch[first[:-1]]]]],  # starts of stretches
        f[last[np.r_[stretch[last[1:]] != stretch[last[:-1]], True]]],
    ]  # ends of stretches
    for y in ys:
        order = np.lexsort((y[f], gid))  # by bucket, then by value (stable: first of equal values)
        keep += [f[order[first]], f[order[last]]]  # the bucket's min and max
    gaps = np.flatnonzero(~finite[1:] & finite[:-1]) + 1  # the first sample of each gap
    return np.unique(np.concatenate([*keep, gaps]))


def _plot(ax, x: np.ndarray, y: np.ndarray, *, t: np.ndarray | None = None, **style):
    """``ax.plot(x, y, **style)`` from the samples :func:`envelope_indices` keeps; ``t`` is the
    time of a parametric curve (x–y path), else x is the time."""
    idx = envelope_indices(x, y) if t is None else envelope_indices(t, x, y)
    return ax.plot(x[idx], y[idx], **style)


def _series(frame: pd.DataFrame, column: str) -> np.ndarray | None:
    if column not in frame.columns:
        return None
    a = pd.to_numeric(frame[column], errors="coerce").to_numpy(dtype=float, na_value=np.nan)
    return np.where(np.isfinite(a), a, np.nan)


def _finite_range(arrays: Sequence[np.ndarray]) -> tuple[float, float] | None:
    vals = [a[np.isfinite(a)] for a in arrays]
    vals = [v for v in vals if v.size]
    if not vals:
        return None
    both = np.concatenate(vals)
    return float(both.min()), float(both.max())


def _clip(set_lim, normal: Sequence[np.ndarray], wild: Sequence[np.ndarray]) -> bool:
    """Keep the axis range on the well-behaved curves when a diverging one
    leaves it far behind; return True if clipped."""
    rn, rw = _finite_range(normal), _finite_range(wild)
    if rn is None or rw is None:
        return False
    lo, hi = rn
    span = hi - lo if hi > lo else max(abs(hi), 1e-12)
    if rw[0] >= lo - 2.0 * span and rw[1] <= hi + 2.0 * span:
        return False
    pad = 0.1 * span
    set_lim(lo - pad, hi + pad)
    return True


def _last_finite(t: np.ndarray, y: np.ndarray) -> int | None:
    ok = np.flatnonzero(np.isfinite(t) & np.isfinite(y))
    return int(ok[-1]) if ok.size else None


def _note(ax, text: str, *, loc: str = "lower right") -> None:
    x, ha = (0.98, "right") if "right" in loc else (0.02, "left")
    y, va = (0.03, "bottom") if "lower" in loc else (0.97, "top")
    ax.text(x, y, text, transform=ax.transAxes, ha=ha, va=va, fontsize=FONT_SIZE, color="0.35")


class _Ctx:
    """What every panel needs: the runs in display order, labels, colours."""

    def __init__(self, runs: Mapping[str, pd.DataFrame], diverged: Collection[str], reduction: str = "y_theta"):
        self.runs = runs
        self.reduction = reduction
        self.order = sorted(runs, key=controller_sort_key)
        self.colors = controller_colors(self.order)
        self.styles = controller_styles(self.order)
        self.diverged = set(diverged)
        self.labels = {}
        for name in self.order:
            label = controller_label(name)
            if name in self.diverged:
                t = _series(runs[name], "time")
                t_end = np.nanmax(t) if t is not None and np.isfinite(t).any() else math.nan
                label += f" (diverged at t = {t_end:.3g} s)" if math.isfinite(t_end) else " (diverged)"
            self.labels[name] = label


def _panel_values(frame: pd.DataFrame, panel: _Panel) -> np.ndarray | None:
    y = _series(frame, panel.column)
    if y is None or panel.minus is None:
        return y
    r = _series(frame, panel.minus)
    return None if r is None else y - r


def _inset(ax, curves: Sequence[tuple[np.ndarray, np.ndarray, dict]]) -> None:
    """Zoom on the second half of the horizon (where the curves of a good run overlap at the
    panel's scale), in the upper right corner of ``ax``; nothing if there is nothing to show."""
    ends = [float(np.nanmax(t)) for t, _, _ in curves if np.isfinite(t).any()]
    if not ends:
        return
    t0, t1 = 0.5 * max(ends), max(ends)
    ins = ax.inset_axes([0.52, 0.55, 0.46, 0.42])
    shown = []
    for t, y, style in curves:
        keep = (t >= t0) & np.isfinite(y)
        if keep.sum() >= 2:
            _plot(ins, t[keep], y[keep], **{**style, "markevery": (0.05, 0.25)})
            shown.append(y[keep])
    rng = _finite_range(shown)  # None exactly when no curve was shown
    if rng is None:
        ins.remove()
        return
    lo, hi = rng
    pad = 0.08 * (hi - lo) if hi > lo else max(abs(hi), 1e-12) * 0.1
    ins.set_xlim(t0, t1)
    ins.set_ylim(lo - pad, hi + pad)
    ins.tick_params(labelsize=FONT_SIZE - 2, length=2, pad=1)
    ins.yaxis.get_offset_text().set_fontsize(FONT_SIZE - 2)
    ins.set_title(f"zoom: t ≥ {t0:.3g} s", fontsize=FONT_SIZE - 2, pad=2)
    ins.grid(True, linewidth=0.3, alpha=0.4)
    ins.set_facecolor("white")


def _time_panel(ax, ctx: _Ctx, panel: _Panel) -> None:
    normal: list[np.ndarray] = []
    wild: list[np.ndarray] = []
    t_all: list[np.ndarray] = []
    curves: list[tuple[np.ndarray, np.ndarray, dict]] = []
    for name in ctx.order:
        frame = ctx.runs[name]
        t, y = _series(frame, "time"), _panel_values(frame, panel)
        if t is None or y is None:
            continue
        style = ctx.styles[name]
        # an error panel carries no legend entries (the tracking panel above has them)
        _plot(ax, t, y, label=ctx.labels[name] if panel.minus is None else "_", **style)
        t_all.append(t)
        if name in ctx.diverged:
            wild.append(y)
            i = _last_finite(t, y)
            if i is not None:
                ax.plot(
                    t[i], y[i], marker="x", color=style["color"], markersize=5, markeredgewidth=1.2, linestyle="none"
                )
        else:
            normal.append(y)
            curves.append((t, y, style))
    if panel.reference:
        for name in ctx.order:
            frame = ctx.runs[name]
            t, r = _series(frame, "time"), _series(frame, panel.reference)
            if t is not None and r is not None:
                _plot(ax, t, r, label=panel.ref_label, zorder=3, **_REF_STYLE)
                normal.append(r)
                t_all.append(t)
                break
    if panel.minus is not None:
        ax.axhline(0.0, **{**_REF_STYLE, "linewidth": 0.6})
    ax.set_ylabel(panel.ylabel)
    rt = _finite_range(t_all)
    if rt is None:
        missing = panel.column if panel.minus is None else f"{panel.column}' or '{panel.minus}"
        _note(ax, f"'{missing}' not recorded", loc="upper left")
        return
    if rt[1] > rt[0]:
        ax.set_xlim(*rt)
    if _clip(ax.set_ylim, normal, wild):
        _note(ax, "y-range clipped (diverging run)")
    if panel.inset and len(curves) > 1:
        _inset(ax, curves)


def _torque_panels(fig: Figure, ctx: _Ctx) -> None:
    """One panel per controller (both wheels), so that one controller's chatter cannot hide
    the others; each panel keeps its own y-range."""
    axes = fig.subplots(len(ctx.order), 1, sharex=True, squeeze=False)[:, 0]
    t_all = []
    for ax, name in zip(axes, ctx.order):
        frame = ctx.runs[name]
        t = _series(frame, "time")
        color = ctx.colors[name]
        drawn = False
        for col, ls, lab in (("tau_right", "-", r"$\tau_\mathrm{right}$"), ("tau_left", "--", r"$\tau_\mathrm{left}$")):
            y = _series(frame, col)
            if t is None or y is None:
                continue
            _plot(ax, t, y, color=color if ls == "-" else "0.35", linestyle=ls, linewidth=0.8, label=lab)
            drawn = True
            t_all.append(t)
        ax.set_title(ctx.labels[name], fontsize=FONT_SIZE, loc="left", pad=2)
        ax.set_ylabel(r"$\tau$ [N$\cdot$m]")
        if not drawn:
            _note(ax, "'tau_right', 'tau_left' not recorded", loc="upper left")
    rt = _finite_range(t_all)
    if rt is not None and rt[1] > rt[0]:
        axes[-1].set_xlim(*rt)
    axes[-1].set_xlabel("time $t$ [s]")


def reference_path(frame: pd.DataFrame, reduction: str) -> tuple[np.ndarray, np.ndarray] | None:
    """The reference path (x_d, y_d) [m] of a run, shape (n,) each, or None if not recorded.

    Only v_d and its derivative are recorded; the path follows from the nonholonomic constraint
    −ẋ sinθ + ẏ cosθ = 0 (eq. 2): for ``y_theta`` (v = [y, θ]) y_d = v_d1 and ẋ_d = ẏ_d cot θ_d;
    for ``v_omega`` (v = [s, θ], s the arc length) ẋ_d = ṡ_d cos θ_d, ẏ_d = ṡ_d sin θ_d.  x_d
    (and y_d for ``v_omega``) is integrated by the trapezoid rule from the robot's start, less
    the initial error η(0) along the path (for ``y_theta`` y_d(0) is recorded, x_d(0) = x(0))."""
    t, vd1, vd2, vdd1 = (_series(frame, c) for c in ("time", "vd1", "vd2", "vd_dot1"))
    x, y = _series(frame, "x"), _series(frame, "y")
    if t is None or vd1 is None or vd2 is None or vdd1 is None or x is None or y is None or t.size < 2:
        return None

    def integrate(rate: np.ndarray, start: float) -> np.ndarray:
        rate = np.where(np.isfinite(rate), rate, 0.0)
        return start + np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))])

    if reduction == "v_omega":
        eta1 = _series(frame, "eta1")
        e0 = float(eta1[0]) if eta1 is not None and np.isfinite(eta1[0]) else 0.0
        th0 = float(vd2[0])
        x0, y0 = float(x[0]) + e0 * math.cos(th0), float(y[0]) + e0 * math.sin(th0)
        return integrate(vdd1 * np.cos(vd2), x0), integrate(vdd1 * np.sin(vd2), y0)
    with np.errstate(divide="ignore", invalid="ignore"):
        xdot = vdd1 * np.cos(vd2) / np.sin(vd2)
    return integrate(xdot, float(x[0])), vd1


def _xy_panel(ax, ctx: _Ctx) -> None:
    paths = {}
    for name in ctx.order:
        x, y = _series(ctx.runs[name], "x"), _series(ctx.runs[name], "y")
        if x is not None and y is not None:
            paths[name] = (x, y)
    # Region of the well-behaved paths: a diverging path is cut where it leaves
    # it (widened by half its size), so that autoscaling keeps the others readable.
    rx = _finite_range([x for n, (x, _) in paths.items() if n not in ctx.diverged])
    ry = _finite_range([y for n, (_, y) in paths.items() if n not in ctx.diverged])
    cut = False
    for name, (x, y) in paths.items():
        color = ctx.colors[name]
        was_cut = False
        if name in ctx.diverged and rx is not None and ry is not None:
            half = 0.5 * max(rx[1] - rx[0], ry[1] - ry[0], 1e-9)
            outside = (x < rx[0] - half) | (x > rx[1] + half) | (y < ry[0] - half) | (y > ry[1] + half)
            first_out = np.flatnonzero(outside)
            if first_out.size:
                x, y = x[: first_out[0]], y[: first_out[0]]
                cut = was_cut = True
        t = _series(ctx.runs[name], "time")
        # decimated along time (x and y extremes per time bucket); no time: every sample
        _plot(
            ax,
            x,
            y,
            t=t[: x.size] if t is not None else np.arange(x.size, dtype=float),
            label=ctx.labels[name],
            **ctx.styles[name],
        )
        ok = np.flatnonzero(np.isfinite(x) & np.isfinite(y))
        if ok.size:
            ax.plot(x[ok[0]], y[ok[0]], marker="o", color=color, markersize=3.5, linestyle="none")
            if name in ctx.diverged and not was_cut:  # × = where the run ended
                ax.plot(
                    x[ok[-1]], y[ok[-1]], marker="x", color=color, markersize=5, markeredgewidth=1.2, linestyle="none"
                )
    for name in ctx.order:  # the reference path, once (every run tracks the same reference)
        ref = reference_path(ctx.runs[name], ctx.reduction)
        if ref is not None:
            t = _series(ctx.runs[name], "time")
            _plot(ax, *ref, t=t, label="reference path", zorder=3, **_REF_STYLE)
            break
    ax.set_xlabel("$x$ [m]")
    ax.set_ylabel("$y$ [m]")
    ax.set_aspect("equal", adjustable="datalim")
    if not paths:
        _note(ax, "'x', 'y' not recorded", loc="upper left")
    elif cut:
        _note(ax, "diverging path cut at the plot edge")


def _path_error_panel(ax, ctx: _Ctx) -> None:
    """Distance [m] of the robot from the reference point at the same time, per controller
    (log scale): the x–y paths of good runs overlap at the scale of the path."""
    drawn = []
    for name in ctx.order:
        frame = ctx.runs[name]
        ref, t = reference_path(frame, ctx.reduction), _series(frame, "time")
        x, y = _series(frame, "x"), _series(frame, "y")
        if ref is None or t is None:
            continue
        d = np.hypot(x - ref[0], y - ref[1])
        d = np.where(d > 0, d, np.nan)
        _plot(ax, t, d, label="_", **ctx.styles[name])
        drawn.append(d)
    ax.set_xlabel("time $t$ [s]")
    ax.set_ylabel(r"$\|(x, y) - (x_d, y_d)\|$ [m]")
    if drawn and _finite_range(drawn) is not None:
        ax.set_yscale("log")
    else:
        _note(ax, "reference path not recorded", loc="upper left")


def _new_figure(n_panels: int, n_entries: int) -> Figure:
    w, h = PANEL_SIZE
    height = n_panels * h + _LEGEND_ROW * max(n_entries, 1) + 0.1
    fig = Figure(figsize=(w, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _legend(fig: Figure) -> None:
    handles, labels, seen = [], [], set()
    for ax in fig.axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab and not lab.startswith("_") and lab not in seen:
                seen.add(lab)
                handles.append(h)
                labels.append(lab)
    if handles:
        fig.legend(handles, labels, loc="outside upper center", ncols=1, frameon=False, handlelength=2.2)


@contextlib.contextmanager
def _quiet_font_subsetting():
    """Type 42 embedding subsets the fonts with fontTools, which logs every glyph at INFO; a
    Hydra job's root logger is at INFO, so keep fontTools at WARNING while saving (restored after)."""
    logger = logging.getLogger("fontTools")
    old = logger.level
    logger.setLevel(max(old, logging.WARNING))
    try:
        yield
    finally:
        logger.setLevel(old)


def _save(fig: Figure, out_dir: Path, stem: str, formats: Sequence[str]) -> list[Path]:
    paths = []
    for k, fmt in enumerate(formats):
        path = out_dir / f"{stem}.{fmt}"
        kwargs: dict = {"format": fmt}
        if fmt in ("png", "jpg", "jpeg", "tif", "tiff", "webp"):
            kwargs["dpi"] = PNG_DPI
        if fmt == "png":
            kwargs["pil_kwargs"] = {"compress_level": 3}  # half the encoding time of 6, 3 % larger
        if fmt == "pdf":
            kwargs["metadata"] = {"CreationDate": None}  # reproducible bytes
        with _quiet_font_subsetting():
            atomic_write(path, lambda fh: fig.savefig(fh, **kwargs), binary=True)
        paths.append(path)
        if k == 0 and len(formats) > 1:
            # the constrained layout solved while drawing the first format (in figure units, so
            # it holds at any dpi) stays for the others: freeze it rather than solve it again
            fig.set_layout_engine("none")
    return paths


def check_formats(formats: Sequence[str] | str) -> list[str]:
    """The figure formats lower-cased, without dots and repeats; ValueError names one matplotlib cannot write."""
    if isinstance(formats, str):
        formats = [formats]
    supported = FigureCanvasAgg(Figure()).get_supported_filetypes()
    out = []
    for fmt in formats:
        f = str(fmt).lower().lstrip(".")
        if f not in supported:
            raise ValueError(f"unsupported figure format {fmt!r}; supported: {', '.join(sorted(supported))}")
        if f not in out:
            out.append(f)
    if not out:
        raise ValueError("no figure format given")
    return out


# --------------------------------------------------------------------------
# Entry point
# --------------------------------------------------------------------------


def make_figures(
    runs: Mapping[str, pd.DataFrame],
    out_dir: str | os.PathLike,
    *,
    reduction: str = "y_theta",
    formats: Sequence[str] = ("png", "pdf"),
    diverged: Collection[str] = (),
) -> list[Path]:
    """Draw the 8 figures of :data:`FIGURES` and save each in every format.

    ``runs`` maps a controller option name to a DataFrame of its signals
    (``time`` and the signal columns as recorded).  ``reduction`` ("y_theta"
    or "v_omega") names v1/v2 and ν1/ν2 on the axes.  ``diverged`` lists the
    runs that diverged: they are drawn up to their end (marked ×), and the
    axis range follows the other curves if a diverging one leaves it far
    behind.  Returns the written paths, figure by figure.
    """
    if not runs:
        raise ValueError("make_figures: no runs to plot")
    fmts = check_formats(formats)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ReportIOError(f"cannot create folder {out}: {err.strerror or err}") from err
    ctx = _Ctx(runs, diverged, reduction)
    specs = _specs(reduction)
    written: list[Path] = []
    with matplotlib.rc_context(_RC):
        for stem in FIGURES:
            if stem == "fig7_xy_path":
                fig = _new_figure(1, len(ctx.order) + 1)
                fig.set_size_inches(PANEL_SIZE[0], fig.get_size_inches()[1] + 0.7 * PANEL_SIZE[1])
                ax_xy, ax_err = fig.subplots(2, 1, height_ratios=[1.0, 0.7])
                _xy_panel(ax_xy, ctx)
                _path_error_panel(ax_err, ctx)
            elif stem == "fig8_wheel_torques":
                fig = _new_figure(len(ctx.order), 2)
                fig.set_size_inches(PANEL_SIZE[0], 0.55 * PANEL_SIZE[1] * len(ctx.order) + 2 * _LEGEND_ROW + 0.1)
                _torque_panels(fig, ctx)
            else:
                panels = specs[stem]
                n_entries = len(ctx.order) + sum(1 for p in panels if p.reference)
                fig = _new_figure(len(panels), n_entries)
                axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
                for ax, panel in zip(axes, panels):
                    _time_panel(ax, ctx, panel)
                axes[-1].set_xlabel("time $t$ [s]")
            _legend(fig)
            try:
                written += _save(fig, out, stem, fmts)
            finally:
                fig.clear()
                del fig
    return written
