"""The implementation study's verdict (``experiment=implementation``): each fractional controller
against the integer-order baselines, setting by setting, and the figure of every controller's
position error over the settings.

Reads the per-setting table of :func:`nhmr_exp.report.cartesian.implementation_table` (one row per
controller x control period x encoder x torque limit x delay) and writes

* ``implementation_vs_baselines.md|.csv``: per setting with a delay of at most one control
  period, for every fractional controller: its status and ``l2.pos``, the best integer-order
  baseline of that setting (name and ``l2.pos``), their ratio and whether it is no worse; and per
  fractional controller the count of such settings;
* ``implementation_l2.<fmt>``: ``l2.pos`` per setting and controller (log scale, one panel per
  delay), a diverged run drawn as a cross at the top of its panel.

A controller is *integer-order* here when it logs no fractional signal (``rms.frac1`` and
``rms.frac2`` are 0 in every completed setting) -- measured from the runs, not named in code.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from nhmr_exp.report.common import controller_label, controller_sort_key, write_text
from nhmr_exp.report.common import short_number as _fmt
from nhmr_exp.report.jobs import param_column

#: the sweep keys of the implementation study (any of them varying selects its table)
IMPLEMENTATION_KEYS = ("sim.control_dt", "measurement.encoder_cpr", "robot.tau_limit", "sim.control_delay")
#: a run whose l2.pos exceeds this [m] counts as broken (ours: ten times the ~5 mm of the ideal loop)
BREAK_POS = 0.05
#: the largest computation delay [control periods] of the settings the verdict counts
MAX_DELAY = 1
#: the setting columns of the per-setting table
SETTING = ("control_dt", "encoder_cpr", "tau_limit", "delay")

__all__ = [
    "BREAK_POS",
    "IMPLEMENTATION_KEYS",
    "implementation_markdown",
    "implementation_table",
    "is_implementation",
    "comparison_markdown",
    "comparison_table",
    "fractional_controllers",
    "l2_figure",
    "verdict_section",
]


def is_implementation(frame: pd.DataFrame) -> bool:
    return any(
        f"param.{k}" in frame.columns and frame[f"param.{k}"].astype(str).nunique() > 1 for k in IMPLEMENTATION_KEYS
    )


def _rate(dt_text: str) -> str:
    try:
        return f"{1.0 / float(dt_text):.0f} Hz"
    except (TypeError, ValueError, ZeroDivisionError):
        return "sim.dt"


def implementation_table(frame: pd.DataFrame) -> pd.DataFrame:
    """One row per (controller, control period, encoder, torque limit, delay): status counts and
    the means of l2.pos, peak.pos, sat_frac, rms.frac1, rms.frac2, peak_tau over the completed
    runs; ``t_end`` the earliest end of a run that did not complete (NaN if all did); ``broken``
    when a run diverged or l2.pos > :data:`BREAK_POS`."""
    f = frame.assign(**{k: param_column(frame, k) for k in IMPLEMENTATION_KEYS})
    rows = []
    for keys, g in f.groupby(["controller", *IMPLEMENTATION_KEYS], sort=False):
        ctrl, dt, cpr, lim, delay = keys
        ok = g[g["status"] == "completed"]
        row = {
            "controller": ctrl,
            "control_dt": dt,
            "encoder_cpr": cpr,
            "tau_limit": lim,
            "delay": delay,
            "n": len(ok),
            "n_runs": len(g),
            "status": "completed" if len(ok) == len(g) else ", ".join(sorted(set(g["status"]) - {"completed"})),
        }
        for key in ("l2.pos", "peak.pos", "sat_frac", "rms.frac1", "rms.frac2", "peak_tau"):
            vals = pd.to_numeric(ok.get(key, pd.Series(dtype=float)), errors="coerce")
            row[key] = float(vals.mean()) if vals.notna().any() else math.nan
        ends = pd.to_numeric(g.loc[g["status"] != "completed"].get("t_end", pd.Series(dtype=float)), errors="coerce")
        row["t_end"] = float(ends.min()) if ends.notna().any() else math.nan
        row["broken"] = len(ok) < len(g) or not (row["l2.pos"] <= BREAK_POS)
        rows.append(row)
    out = pd.DataFrame(rows)
    if len(out):

        def num(c):
            return pd.to_numeric(c.replace({"": "0", "None": "0", "null": "0"}), errors="coerce").fillna(0)

        out = out.assign(
            _c=out["controller"].map(controller_sort_key),
            _dt=num(out["control_dt"]),
            _cpr=num(out["encoder_cpr"]).map(lambda v: math.inf if v == 0 else -v),
            _lim=num(out["tau_limit"]).map(lambda v: math.inf if v == 0 else -v),
        )
        out = out.sort_values(["_c", "_dt", "_cpr", "_lim", "delay"]).drop(columns=["_c", "_dt", "_cpr", "_lim"])
        out = out.reset_index(drop=True)
    return out


def _rate_of(dt_text: str) -> str:
    """The control rate of a setting ("" when the sweep does not vary it: the 1-kHz default)."""
    return _rate(dt_text) if dt_text else "1 kHz"


def _no_value(text) -> bool:
    return str(text) in ("", "0", "None", "null")


def _config_text(r: Mapping) -> str:
    enc = "ideal sensors" if _no_value(r["encoder_cpr"]) else f"{r['encoder_cpr']} cpr"
    lim = "no limit" if _no_value(r["tau_limit"]) else f"\\|τ\\| ≤ {r['tau_limit']} N·m"
    d = _delay(r["delay"])
    return f"{_rate_of(r['control_dt'])}, {enc}, {lim}" + (f", delay {d} T_c" if d else "")


def _status_text(status: str, t_end) -> str:
    """``status``, and for a run that did not complete the time it ended (``diverged at 8.9 s``)."""
    t = float(t_end) if t_end is not None else math.nan
    return status + (f" at {t:.3g} s" if status != "completed" and math.isfinite(t) else "")


def implementation_markdown(table: pd.DataFrame) -> str:
    head = [
        "Controller",
        "Configuration",
        "Runs",
        "Status",
        "L² pos [m]",
        "peak pos [m]",
        "sat. frac",
        "RMS ‖frac1‖",
        "RMS ‖frac2‖",
        "peak \\|τ\\| [N·m]",
    ]
    lines = [
        "frac1, frac2: the fractional signals the network reads, D^{α+1}η and D^{α+2}η on the paper's "
        "surface (7), D^{α−1}η and D^{α}η on the fractional-integral surface (0 for integer-order controllers).",
        "",
        "| " + " | ".join(head) + " |",
        "| " + " | ".join([":--", ":--", "--:", ":--"] + ["--:"] * 6) + " |",
    ]
    for r in table.to_dict("records"):
        status = _status_text(r["status"], r.get("t_end")) + (
            " (broken)" if r["broken"] and r["status"] == "completed" else ""
        )
        lines.append(
            "| "
            + " | ".join(
                [
                    controller_label(r["controller"]),
                    _config_text(r),
                    f"{r['n']}/{r['n_runs']}",
                    status,
                    _fmt(r["l2.pos"]),
                    _fmt(r["peak.pos"]),
                    _fmt(r["sat_frac"]),
                    _fmt(r["rms.frac1"]),
                    _fmt(r["rms.frac2"]),
                    _fmt(r["peak_tau"]),
                ]
            )
            + " |"
        )
    lines += ["", f"Where each controller breaks (diverged, or L² pos > {BREAK_POS:g} m):", ""]
    for ctrl, g in table.groupby("controller", sort=False):
        bad = [_config_text(r) for r in g.to_dict("records") if r["broken"]]
        lines.append(
            f"- {controller_label(ctrl)}: holds in {len(g) - len(bad)} of {len(g)} configurations"
            + (f"; breaks at: {'; '.join(bad)}" if bad else "")
        )
    return "\n".join(lines) + "\n"


def _delay(value) -> int:
    """``sim.control_delay`` as text -> control periods (``true`` = 1, ``false`` or unset = 0)."""
    text = str(value)
    if text in ("True", "true"):
        return 1
    if text in ("", "False", "false", "None", "null"):
        return 0
    try:
        return int(float(text))
    except ValueError:
        return 0


def fractional_controllers(table: pd.DataFrame) -> tuple[list[str], list[str]]:
    """(fractional, integer-order) controller names of the table: fractional if any completed
    setting logs a nonzero ``rms.frac1`` or ``rms.frac2``."""
    frac: list[str] = []
    integer: list[str] = []
    for ctrl, g in table.groupby("controller", sort=False):
        vals = pd.to_numeric(pd.concat([g.get("rms.frac1", pd.Series(dtype=float)), g["rms.frac2"]]), errors="coerce")
        (frac if bool((vals.abs() > 0).any()) else integer).append(str(ctrl))
    return sorted(frac, key=controller_sort_key), sorted(integer, key=controller_sort_key)


def comparison_table(table: pd.DataFrame) -> pd.DataFrame:
    """One row per (fractional controller, setting with delay <= :data:`MAX_DELAY`): ``status``,
    ``t_end`` (of a diverged run), ``l2.pos``, the best integer-order baseline ``baseline`` and
    its ``baseline_l2.pos``, ``ratio`` and ``no_worse`` (completed and ``l2.pos`` <= the best)."""
    cols = ["controller", *SETTING, "status", "t_end", "l2.pos", "baseline", "baseline_l2.pos", "ratio", "no_worse"]
    frac, integer = fractional_controllers(table)
    if not frac or not integer:
        return pd.DataFrame(columns=cols)
    t = table[table["delay"].map(_delay) <= MAX_DELAY]
    rows = []
    for setting, g in t.groupby(list(SETTING), sort=False):
        base = g[g["controller"].isin(integer) & (g["n"] == g["n_runs"])]
        l2 = pd.to_numeric(base["l2.pos"], errors="coerce")
        best = base.loc[l2.idxmin()] if l2.notna().any() else None
        for ctrl in frac:
            r = g[g["controller"] == ctrl]
            if not len(r):
                continue
            r = r.iloc[0]
            ok = r["n"] == r["n_runs"]
            mine = float(r["l2.pos"]) if ok else math.nan
            ref = float(best["l2.pos"]) if best is not None else math.nan
            rows.append(
                {
                    "controller": ctrl,
                    **dict(zip(SETTING, setting)),
                    "status": r["status"],
                    "t_end": r.get("t_end", math.nan),
                    "l2.pos": mine,
                    "baseline": best["controller"] if best is not None else "",
                    "baseline_l2.pos": ref,
                    "ratio": mine / ref if ok and ref > 0 else math.nan,
                    "no_worse": bool(ok and mine <= ref),
                }
            )
    out = pd.DataFrame(rows, columns=cols)
    return out


def comparison_markdown(cmp: pd.DataFrame) -> str:
    """The count per fractional controller, then the per-setting table."""
    if not len(cmp):
        return "No fractional controller and integer-order baseline in the same sweep.\n"
    lines = [
        f"Settings with a delay of at most {MAX_DELAY} control period(s); the baseline is the best "
        "integer-order controller of each setting (the lowest L² pos among those that complete it); "
        "ratio = L² pos / the baseline's:",
        "",
    ]
    summary = ["Controller", "Settings", "Completed", "No worse than the best baseline", "Median ratio", "Worst ratio"]
    lines += ["| " + " | ".join(summary) + " |", "| " + " | ".join([":--"] + ["--:"] * 5) + " |"]
    for ctrl, g in cmp.groupby("controller", sort=False):
        ratio = pd.to_numeric(g["ratio"], errors="coerce")
        lines.append(
            "| "
            + " | ".join(
                [
                    controller_label(ctrl),
                    str(len(g)),
                    str(int((g["status"] == "completed").sum())),
                    f"**{int(g['no_worse'].sum())}**",
                    _fmt(float(ratio.median()) if ratio.notna().any() else math.nan),
                    _fmt(float(ratio.max()) if ratio.notna().any() else math.nan),
                ]
            )
            + " |"
        )
    head = ["Controller", "Configuration", "Status", "L² pos [m]", "Best baseline", "its L² pos [m]", "ratio"]
    lines += [
        "",
        "| " + " | ".join(head) + " |",
        "| " + " | ".join([":--", ":--", ":--", "--:", ":--", "--:", "--:"]) + " |",
    ]
    for r in cmp.to_dict("records"):
        lines.append(
            "| "
            + " | ".join(
                [
                    controller_label(r["controller"]),
                    _config_text(r),
                    _status_text(r["status"], r["t_end"]),
                    _fmt(r["l2.pos"]),
                    controller_label(r["baseline"]) if r["baseline"] else "—",
                    _fmt(r["baseline_l2.pos"]),
                    _fmt(r["ratio"]) + (" ✓" if r["no_worse"] else ""),
                ]
            )
            + " |"
        )
    return "\n".join(lines) + "\n"


def _order(table: pd.DataFrame) -> list[tuple]:
    """The settings in the table's own order (rate, encoder, limit), without the delay."""
    seen: list[tuple] = []
    for r in table.to_dict("records"):
        key = (r["control_dt"], r["encoder_cpr"], r["tau_limit"])
        if key not in seen:
            seen.append(key)
    return seen


def l2_figure(table: pd.DataFrame, out: Path, formats: Sequence[str]) -> list[Path]:
    """``implementation_l2.<fmt>``: ``l2.pos`` per setting (x) and controller, one panel per delay;
    a diverged run is a cross at the top of its panel."""
    import matplotlib

    from nhmr_exp.report.plots import _RC, PANEL_SIZE, _legend, _new_figure, _save, controller_styles

    if not len(table):
        return []
    delays = sorted({_delay(d) for d in table["delay"]})
    ctrls = sorted(table["controller"].astype(str).unique(), key=controller_sort_key)
    styles = controller_styles(ctrls)
    settings = _order(table)
    labels = [
        f"{_rate_of(dt)}, {'ideal' if _no_value(cpr) else cpr}" + ("" if _no_value(lim) else f", {lim} N·m")
        for dt, cpr, lim in settings
    ]
    with matplotlib.rc_context(_RC):
        fig = _new_figure(len(delays), len(ctrls))
        fig.set_size_inches(max(PANEL_SIZE[0], 0.32 * len(settings) + 1.0), fig.get_size_inches()[1] + 0.9)
        axes = fig.subplots(len(delays), 1, sharex=True, squeeze=False)[:, 0]
        for ax, d in zip(axes, delays):
            t = table[table["delay"].map(_delay) == d]
            rows = {
                (r["controller"], r["control_dt"], r["encoder_cpr"], r["tau_limit"]): r for r in t.to_dict("records")
            }
            finite = pd.to_numeric(t["l2.pos"], errors="coerce")
            top = float(np.nanmax(finite)) * 2.0 if finite.notna().any() else 1.0
            for i, ctrl in enumerate(ctrls):
                st = dict(styles[ctrl])
                st.pop("markevery", None)
                x, y, xd = [], [], []
                for j, key in enumerate(settings):
                    r = rows.get((ctrl, *key))
                    if r is None:
                        continue
                    if r["n"] == r["n_runs"] and math.isfinite(float(r["l2.pos"])):
                        x.append(j + 0.08 * (i - len(ctrls) / 2))
                        y.append(float(r["l2.pos"]))
                    else:
                        xd.append(j + 0.08 * (i - len(ctrls) / 2))
                ax.plot(x, y, linestyle="none", marker=st["marker"], color=st["color"], markersize=3.5,
                        label=controller_label(ctrl))  # fmt: skip
                if xd:
                    ax.plot(xd, [top] * len(xd), linestyle="none", marker="x", color=st["color"], markersize=4)
            ax.set_yscale("log")
            ax.set_ylabel("L² pos [m]")
            ax.set_title(f"computation delay {d} control period{'s' if d != 1 else ''} (× at the top: diverged)")
        axes[-1].set_xticks(range(len(settings)), labels, rotation=60, ha="right")
        _legend(fig)
        return _save(fig, Path(out), "implementation_l2", formats)


def verdict_section(table: pd.DataFrame, out: Path, formats: Sequence[str] = ("png",)) -> str:
    """Write the comparison table and the figure into ``out``; the Markdown for the implementation
    study's section of report.md (:func:`nhmr_exp.report.cartesian.report_section` appends it)."""
    out = Path(out)
    cmp = comparison_table(table)
    md = comparison_markdown(cmp)
    write_text(out / "implementation_vs_baselines.csv", cmp.to_csv(index=False, lineterminator="\n"))
    write_text(
        out / "implementation_vs_baselines.md", "# Fractional controllers against the integer-order baselines\n\n" + md
    )
    text = ["", "### Fractional controllers against the integer-order baselines", "", md]
    files = l2_figure(table, out, [f for f in formats if f in ("png", "pdf", "svg")] or ["png"])
    if files:
        text += ["", f"![L² pos per setting and controller]({files[0].name})", ""]
    return "\n".join(text) + "\n"
