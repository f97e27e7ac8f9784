"""Tables of the studies beyond Table 1: start-up treatments, the trade-off, the long horizon.

* :func:`definitions_table` — one row per ``gains.definition`` (start-up treatment of the GL
  derivatives) and controller: L² η1, L² η2 (eq. 29), peak |τ|, energy, chattering, and
  :func:`definitions_sentence`, the plain sentence on which treatment gives the paper's ordering.
* :func:`tradeoff_table` — L² against control energy and chattering per controller (and
  ``gains.adaptation`` law), with the Pareto-dominated points marked.
* :func:`long_horizon_table` — status, time of divergence, L², energy, chattering per
  controller and adaptation law, for long runs.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from nhmr_exp.report.common import controller_sort_key
from nhmr_exp.report.quantities import QUANTITIES as _QUANTITY_TABLE

__all__ = [
    "DEFAULT_DEFINITION",
    "definitions_sentence",
    "definitions_table",
    "long_horizon_table",
    "tradeoff_table",
    "treatments_swept",
]

#: The project's default start-up treatment (conf/gains/paper.yaml): Table 1 and the figures use it.
DEFAULT_DEFINITION = "ramped"
DEFINITION_ORDER = ("ramped", "caputo", "gl")
ADAPTATION_ORDER = ("paper", "emod", "sigma", "projection", "deadzone")
QUANTITIES = tuple(_QUANTITY_TABLE)
PAPER_ORDER = ("fosmc_rbf", "fosmc_rbf_nochi", "smc_rbf")  # best first, as in Table 1


def _order_key(value: str, order: Sequence[str]) -> tuple:
    return (order.index(value), "") if value in order else (len(order), str(value))


def _in_order(table: pd.DataFrame, keys: list, cols: list[str]) -> pd.DataFrame:
    """The rows of ``table`` sorted by ``keys`` (one display-order key per row), columns ``cols``."""
    return table.assign(_k=keys).sort_values("_k")[cols].reset_index(drop=True)


def _by_controller_and_adaptation(table: pd.DataFrame) -> list:
    return [
        (controller_sort_key(c), _order_key(a, ADAPTATION_ORDER))
        for c, a in zip(table["controller"], table["adaptation"])
    ]


def _summary(frame: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """Mean of each quantity over the completed runs with a finite value, per ``keys``."""
    from nhmr_exp.report.jobs import per_run as _per_run  # one definition
    from nhmr_exp.report.jobs import status_array as _status_array

    rows = []
    for key, sub in frame.groupby(keys, sort=False, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        status = _status_array(sub)
        done = status == "completed"
        values = _per_run(sub[done])
        row: dict[str, str | int | float] = dict(zip(keys, (str(k) for k in key)))
        row.update(n_runs=int(len(sub)), n=int(done.sum()), n_diverged=int((status == "diverged").sum()))
        for q in QUANTITIES:
            v = np.asarray(values[q], dtype=float)
            ok = v[np.isfinite(v)]
            row[q] = float(ok.mean()) if ok.size else math.nan
            row[f"{q}_nonfinite"] = int(v.size - ok.size)
        t_end = pd.to_numeric(sub["t_end"], errors="coerce").to_numpy(dtype=float)
        div = t_end[status == "diverged"]
        row["t_diverged"] = float(np.nanmin(div)) if div.size and np.isfinite(div).any() else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


def treatments_swept(frame: pd.DataFrame) -> bool:
    """Whether the sweep compares start-up treatments (``gains.definition`` takes two values or more)."""
    col = "param.gains.definition"
    return col in frame.columns and frame[col].nunique() >= 2


def definitions_table(frame: pd.DataFrame) -> pd.DataFrame | None:
    """One row per start-up treatment and controller (None unless ``gains.definition`` is swept).

    Columns: ``definition``, ``controller``, ``n_runs``, ``n`` (completed), ``n_diverged`` and the
    means over completed runs of ``L2_eta1`` [m], ``L2_eta2`` [rad], ``peak_tau`` [N m],
    ``energy`` [N² m² s], ``chattering`` [N m/s], each with ``<q>_nonfinite``.
    """
    col = "param.gains.definition"
    if not treatments_swept(frame):
        return None
    table = _summary(frame, [col, "controller"]).rename(columns={col: "definition"})
    table = table.drop(columns="t_diverged")
    keys = [
        (_order_key(d, DEFINITION_ORDER), controller_sort_key(c))
        for d, c in zip(table["definition"], table["controller"])
    ]
    return _in_order(table, keys, list(table.columns))


def _ordering_holds(sub: pd.DataFrame) -> tuple[bool, bool] | None:
    """(η1, η2): does L²(fosmc_rbf) < L²(fosmc_rbf_nochi) < L²(smc_rbf) hold? None if a variant is missing."""
    by = sub.set_index("controller")
    if not set(PAPER_ORDER) <= set(by.index):
        return None
    out = []
    for q in ("L2_eta1", "L2_eta2"):
        v = [float(by.at[c, q]) for c in PAPER_ORDER]
        out.append(all(math.isfinite(x) for x in v) and v[0] < v[1] < v[2])
    return out[0], out[1]


def definitions_sentence(table: pd.DataFrame | None) -> str:
    """One plain sentence: which treatment gives the paper's ordering, and what the others do."""
    if table is None:
        return ""
    holds: list[tuple[str, tuple[bool, bool], pd.DataFrame]] = []
    fails: list[tuple[str, tuple[bool, bool], pd.DataFrame]] = []
    for d in sorted(table["definition"].unique(), key=lambda d: _order_key(d, DEFINITION_ORDER)):
        sub = table[table["definition"] == d]
        res = _ordering_holds(sub)
        if res is None:
            continue
        (holds if all(res) else fails).append((d, res, sub.set_index("controller")))
    if not holds and not fails:
        return ""
    parts = []
    if holds:
        parts.append(
            "The paper's ordering (proposed < Δ = 0 < stand-in for [32], on both L² components) holds "
            "under " + " and ".join(f"`{d}`" for d, _, _ in holds) + " only"
        )
    else:
        parts.append("The paper's ordering (proposed < Δ = 0 < stand-in for [32]) holds under no start-up treatment")
    why = []
    for d, (h1, _h2), by in fails:
        l2 = {c: (by.at[c, "L2_eta1"], by.at[c, "L2_eta2"]) for c in PAPER_ORDER}
        peak = float(by.at["fosmc_rbf", "peak_tau"])
        if l2["smc_rbf"][0] < l2["fosmc_rbf"][0] or l2["smc_rbf"][1] < l2["fosmc_rbf"][1]:
            why.append(
                f"under `{d}` the integer-order stand-in beats the fractional variants"
                + (" (the Caputo correction leaves a slow t^-α tail in η)" if d == "caputo" else "")
            )
        elif l2["fosmc_rbf_nochi"][0] < l2["fosmc_rbf"][0] or l2["fosmc_rbf_nochi"][1] < l2["fosmc_rbf"][1]:
            why.append(
                f"under `{d}` the proposed controller loses to its Δ = 0 variant"
                + (
                    f", with a start-up peak torque of {peak:.3g} N·m (the GL singularity at t = 0)"
                    if d == "gl"
                    else ""
                )
            )
        else:
            why.append(f"under `{d}` it fails on {'η1' if not h1 else 'η2'}")
    sentence = parts[0]
    if why:
        sentence += ": " + "; ".join(why)
    return sentence + "."


def tradeoff_table(frame: pd.DataFrame) -> pd.DataFrame | None:
    """L² against energy and chattering, one point per controller (and ``gains.adaptation``
    law when swept), with Pareto dominance marked; None with fewer than two points.

    Columns: ``controller``, ``adaptation`` ("" if not swept), the means of ``L2_eta1``,
    ``L2_eta2``, ``energy``, ``chattering``, ``peak_tau``, and ``dominated_energy_eta1``,
    ``dominated_energy_eta2``, ``dominated_chattering_eta1``, ``dominated_chattering_eta2``
    (another point is at least as good on both axes of that plane and better on one) and
    ``dominated`` (the same in the four-criteria space L²η1, L²η2, energy, chattering).
    """
    keys = ["controller"]
    if "param.gains.adaptation" in frame.columns and frame["param.gains.adaptation"].nunique() > 1:
        keys.append("param.gains.adaptation")
    table = _summary(frame, keys).rename(columns={"param.gains.adaptation": "adaptation"})
    if "adaptation" not in table.columns:
        table["adaptation"] = ""
    table = table[np.isfinite(table[["L2_eta1", "L2_eta2", "energy"]].to_numpy(dtype=float)).all(axis=1)]
    if len(table) < 2:
        return None

    def dominated(cols: Sequence[str]) -> np.ndarray:
        x = table[list(cols)].to_numpy(dtype=float)
        x = np.where(np.isfinite(x), x, np.inf)
        out = np.zeros(len(x), dtype=bool)
        for i in range(len(x)):
            better_eq = np.all(x <= x[i], axis=1)
            strictly = np.any(x < x[i], axis=1)
            out[i] = bool(np.any(better_eq & strictly))
        return out

    for cost in ("energy", "chattering"):
        for comp in ("eta1", "eta2"):
            table[f"dominated_{cost}_{comp}"] = dominated([f"L2_{comp}", cost])
    table["dominated"] = dominated(["L2_eta1", "L2_eta2", "energy", "chattering"])
    cols = [
        "controller",
        "adaptation",
        "n_runs",
        "n",
        "L2_eta1",
        "L2_eta2",
        "energy",
        "chattering",
        "peak_tau",
        *[c for c in table.columns if c.startswith("dominated")],
    ]
    return _in_order(table, _by_controller_and_adaptation(table), cols)


def is_long_horizon(frame: pd.DataFrame, threshold_s: float = 100.0) -> bool:
    """A long-horizon study: ``gains.adaptation`` swept, or a horizon of ``threshold_s`` or more."""
    if "param.gains.adaptation" in frame.columns and frame["param.gains.adaptation"].nunique() > 1:
        return True
    d = pd.to_numeric(frame.get("duration", pd.Series(dtype=float)), errors="coerce")
    return bool(len(d) and np.nanmax(np.where(np.isfinite(d), d, -np.inf)) >= threshold_s)


def long_horizon_table(frame: pd.DataFrame) -> pd.DataFrame:
    """Per controller and adaptation law: ``status`` (completed / diverged / mixed counts),
    ``t_diverged`` [s] (earliest divergence time, NaN if none), ``duration`` [s], and the means
    of ``L2_eta1``, ``L2_eta2``, ``energy``, ``chattering``, ``peak_tau`` over completed runs."""
    keys = ["controller"]
    if "param.gains.adaptation" in frame.columns:
        keys.append("param.gains.adaptation")
    table = _summary(frame, keys).rename(columns={"param.gains.adaptation": "adaptation"})
    if "adaptation" not in table.columns:
        table["adaptation"] = ""
    status = []
    for r in table.to_dict("records"):
        if r["n"] == r["n_runs"]:
            status.append("completed")
        elif r["n_diverged"] == r["n_runs"]:
            status.append("diverged")
        else:
            status.append(f"{r['n']} completed, {r['n_diverged']} diverged of {r['n_runs']}")
    table["status"] = status
    dur = frame.groupby(keys, sort=False)["duration"].max().to_numpy() if len(frame) else []
    table["duration"] = pd.to_numeric(pd.Series(dur), errors="coerce").to_numpy()
    cols = [
        "controller",
        "adaptation",
        "status",
        "t_diverged",
        "duration",
        "n_runs",
        "n",
        "n_diverged",
        "L2_eta1",
        "L2_eta2",
        "energy",
        "chattering",
        "peak_tau",
    ]
    return _in_order(table, _by_controller_and_adaptation(table), cols)


#: [s] window of the long-horizon study's per-window figures
LONG_WINDOW_S = 300.0
#: "still adapting": max ||W_hat|| or mu_hat over the last window above this factor times the
#: max over the earlier windows of the second half
STILL_ADAPTING_FACTOR = 1.1
WINDOW_COLUMNS = ("rms_eta1", "rms_eta2", "peak_tau", "chattering", "max_w_hat", "max_mu_hat")


def _col(frame: pd.DataFrame, name: str) -> np.ndarray:
    if name not in frame.columns:
        return np.full(len(frame), np.nan)
    return pd.to_numeric(frame[name], errors="coerce").to_numpy(dtype=float)


def window_stats(frame: pd.DataFrame, window: float = LONG_WINDOW_S, t0: float = 0.0) -> pd.DataFrame:
    """Per ``window`` s of a recorded run (columns ``time``, ``eta1``, ``eta2``, ``tau_right``,
    ``tau_left``, ``w_hat_norm``, ``mu_hat``; any may be missing): ``t_start``, ``t_end`` [s],
    ``rms_eta1``, ``rms_eta2`` (RMS over the window's samples, m and rad), ``peak_tau`` (max
    |tau| of both wheels, N m), ``chattering`` (total variation of tau per second, mean of the
    wheels, over the recorded samples: a decimated log under-counts it), ``max_w_hat`` (max
    ||W_hat||_F) and ``max_mu_hat`` (max mu_hat).  A last partial window is kept."""
    t = _col(frame, "time")
    rows = []
    if t.size == 0:
        return pd.DataFrame(columns=["t_start", "t_end", *WINDOW_COLUMNS])
    e1, e2 = _col(frame, "eta1"), _col(frame, "eta2")
    tr, tl = _col(frame, "tau_right"), _col(frame, "tau_left")
    wn, mu = _col(frame, "w_hat_norm"), _col(frame, "mu_hat")
    # window i is [t0 + i w, t0 + (i + 1) w); the run's last instant closes the last window
    n_win = max(1, math.ceil((float(np.nanmax(t)) - t0) / window - 1e-9))
    idx = np.minimum(np.floor((t - t0) / window + 1e-9).astype(int), n_win - 1)
    for i in np.unique(idx[idx >= 0]):
        sel = idx == i
        ts = t[sel]

        def tv_rate(x: np.ndarray, ts: np.ndarray = ts, sel: np.ndarray = sel) -> float:
            xs = x[sel]
            span = ts[-1] - ts[0] if ts.size > 1 else 0.0
            return float(np.sum(np.abs(np.diff(xs))) / span) if span > 0 else math.nan

        def peak(x: np.ndarray, sel: np.ndarray = sel) -> float:
            xs = np.abs(x[sel])
            return float(np.nanmax(xs)) if np.isfinite(xs).any() else math.nan

        rows.append(
            {
                "t_start": t0 + i * window,
                "t_end": min(t0 + (i + 1) * window, float(ts[-1])),
                "rms_eta1": float(np.sqrt(np.nanmean(e1[sel] ** 2))),
                "rms_eta2": float(np.sqrt(np.nanmean(e2[sel] ** 2))),
                "peak_tau": max(peak(tr), peak(tl)),
                "chattering": 0.5 * (tv_rate(tr) + tv_rate(tl)),
                "max_w_hat": peak(wn),
                "max_mu_hat": peak(mu),
            }
        )
    return pd.DataFrame(rows)


def still_adapting(windows: pd.DataFrame, factor: float = STILL_ADAPTING_FACTOR) -> bool:
    """True when max ||W_hat|| or max mu_hat over the last window exceeds ``factor`` times their max
    over the earlier windows of the second half of the run (False with fewer than two such windows)."""
    if len(windows) < 2:
        return False
    t_half = 0.5 * float(windows["t_end"].max())
    second = windows[windows["t_start"] >= t_half - 1e-9]
    if len(second) < 2:
        second = windows.iloc[-2:]
    last, earlier = second.iloc[-1], second.iloc[:-1]
    for col in ("max_w_hat", "max_mu_hat"):
        ref = pd.to_numeric(earlier[col], errors="coerce").max()
        val = float(last[col])
        if math.isfinite(val) and math.isfinite(ref) and ref > 0 and val > factor * ref:
            return True
    return False


def window_max(frame: pd.DataFrame, column: str, t_start: float, t_end: float, how: str = "max") -> float:
    """``max`` of |column|, or ``rms`` of it, over ``t_start <= t < t_end`` [s] of a recorded run."""
    t = _col(frame, "time")
    sel = (t >= t_start - 1e-9) & (t < t_end - 1e-9)
    if column == "tau":
        x = np.fmax(np.abs(_col(frame, "tau_right")), np.abs(_col(frame, "tau_left")))[sel]
    else:
        x = _col(frame, column)[sel]
    if not np.isfinite(x).any():
        return math.nan
    return float(np.sqrt(np.nanmean(x**2))) if how == "rms" else float(np.nanmax(np.abs(x)))


@dataclass(frozen=True)
class Settling:
    """One settling ratio of a long run of horizon T [s]: ``how`` (``max`` of |column| or ``rms``)
    of ``column`` over the late window ``late(T)`` divided by the same over ``reference(T)``."""

    column: str
    late: Callable[[float], tuple[float, float]]
    reference: Callable[[float], tuple[float, float]]
    how: str
    target: float
    label: str


def _last_300_s(T: float) -> tuple[float, float]:
    return T - 300.0, T


def _first_minutes(T: float) -> tuple[float, float]:
    return 100.0, 400.0


def _last_quarter(T: float) -> tuple[float, float]:
    return 0.75 * T, T


def _middle_half(T: float) -> tuple[float, float]:
    return 0.25 * T, 0.75 * T


#: the settling ratios (an hour: RMS eta1 and peak |tau| over 3300-3600 s against 100-400 s,
#: max ||W_hat|| and mu_hat over 2700-3600 s against 900-2700 s) and their targets
SETTLING = {
    "rms_eta1": Settling("eta1", _last_300_s, _first_minutes, "rms", 1.25, "RMS η1, last 300 s / 100–400 s"),
    "max_w_hat": Settling(
        "w_hat_norm", _last_quarter, _middle_half, "max", 1.10, "max ‖Ŵ‖, last quarter / 2nd–3rd quarters"
    ),
    "max_mu_hat": Settling("mu_hat", _last_quarter, _middle_half, "max", 1.10, "max μ̂, the same"),
    "peak_tau": Settling("tau", _last_300_s, _first_minutes, "max", 1.5, "peak \\|τ\\|, last 300 s / 100–400 s"),
}


def settling_ratios(frame: pd.DataFrame, horizon: float) -> dict[str, float]:
    """Per :data:`SETTLING` key: the quantity over the late window divided by the same over the
    reference window of a run of ``horizon`` [s] (NaN where a window is not covered or is 0)."""
    out = {}
    for key, st in SETTLING.items():
        (a0, a1), (b0, b1) = st.late(horizon), st.reference(horizon)
        a = window_max(frame, st.column, a0, a1 + 1e-6, st.how)  # the late window holds the run's last instant
        b = window_max(frame, st.column, b0, b1, st.how)
        out[key] = a / b if math.isfinite(a) and math.isfinite(b) and b > 0 else math.nan
    return out
