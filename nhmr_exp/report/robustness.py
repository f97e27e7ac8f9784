"""The robustness family: Monte-Carlo tables over seeds and conditions (mean, std, median, Student-t
confidence interval, diverged share), how often the paper's ranking holds, and the sensitivity summaries."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from nhmr_exp.report.common import (
    CONTROLLER_LABELS,
    controller_sort_key,
)
from nhmr_exp.report.common import as_float as _as_float
from nhmr_exp.report.common import mkdir as _mkdir
from nhmr_exp.report.common import write_text as _write_text
from nhmr_exp.report.jobs import per_run as _per_run
from nhmr_exp.report.jobs import status_array as _status_array
from nhmr_exp.report.quantities import QUANTITIES
from nhmr_exp.report.section import Section, Sweep, block
from nhmr_exp.report.table1 import (
    _NO_RESULT_DIVERGED,
    _NO_RESULT_OTHER,
    CI_LEVEL,
    _count_nonfinite,
    _fmt,
    _fmt_std,
    _md_code,
    _md_escape,
    _num_key,
    _stats,
    default_group_by,
)

# --------------------------------------------------------------------------
# Robustness (Monte-Carlo over seeds) and sensitivity
# --------------------------------------------------------------------------

#: Swept parameters that make a multi-seed sweep a robustness study.
ROBUSTNESS_PARAMS: tuple[str, ...] = ("disturbance.scale", "robot.mass_scale", "robot.inertia_scale", "robot.h_scale")
#: Swept parameter -> (figure stem, axis label, log x-axis) of the "metric vs parameter" figures.
SENSITIVITY_PARAMS: dict[str, tuple[str, str, bool]] = {
    "disturbance.scale": ("l2_vs_disturbance_scale", "disturbance amplitude (disturbance.scale)", False),
    "gains.alpha": ("sensitivity_alpha", r"fractional order $\alpha$ (gains.alpha)", False),
    "gains.rbf.n_nodes": ("sensitivity_nodes", "number of RBF nodes $N$ (gains.rbf.n_nodes)", True),
}
#: The paper's ranking, best first: proposed < proposed without chi < existing controller [32].
PAPER_RANKING: tuple[str, ...] = ("fosmc_rbf", "fosmc_rbf_nochi", "smc_rbf")
#: Quantities of the robustness table (a subset of Table 1's).
ROBUST_QUANTITIES: tuple[str, ...] = tuple(QUANTITIES)


def condition_columns(frame: pd.DataFrame) -> list[str]:
    """The ``param.*`` columns (but seed) that vary across the sweep: one value set = one condition."""
    return [k for k in default_group_by(frame) if k != "controller"]


def is_robustness_sweep(frame: pd.DataFrame) -> bool:
    """More than one seed, and at least one of :data:`ROBUSTNESS_PARAMS` set by the sweep."""
    if not len(frame) or "seed" not in frame.columns:
        return False
    seeds = frame["seed"].dropna().astype(str).nunique()
    return seeds > 1 and any(f"param.{k}" in frame.columns for k in ROBUSTNESS_PARAMS)


def _sorted_groups(frame: pd.DataFrame, keys: Sequence[str]):
    """``frame.groupby(keys)`` as (dict of keys, sub-frame), conditions in numeric/natural order."""
    if not keys:
        yield {}, frame
        return
    groups = []
    for key, sub in frame.groupby(list(keys), dropna=False, sort=False):
        key = key if isinstance(key, tuple) else (key,)
        groups.append((dict(zip(keys, key)), sub))
    groups.sort(key=lambda g: tuple(_num_key(g[0][k]) for k in keys))
    yield from groups


def robustness_table(
    frame: pd.DataFrame, *, conditions: Sequence[str] | None = None, level: float = CI_LEVEL
) -> pd.DataFrame:
    """Per condition and controller: run counts and statistics over the completed runs.

    Columns: the condition columns (default :func:`condition_columns`),
    ``controller``, ``n_runs``, ``n`` (completed), ``n_diverged``, ``n_other``,
    ``diverged_frac`` (= n_diverged / n_runs), ``n_nonfinite`` (completed runs
    with a NaN or ±inf among the quantities) and, for each of ``L2_eta1``,
    ``L2_eta2``, ``peak_tau``, ``energy``, ``chattering``: ``_mean``, ``_std``
    (ddof=1), ``_median``, ``_ci_low``, ``_ci_high`` (Student-t interval of the
    mean at ``level``, :func:`t_interval`) over the finite values, and ``_n``
    (how many values entered them).  Rows: conditions in numeric order, controllers in
    display order within a condition.
    """
    keys = list(condition_columns(frame) if conditions is None else conditions)
    rows: list[dict[str, Any]] = []
    if len(frame):
        for cond, sub_c in _sorted_groups(frame, keys):
            ctrls = sorted(sub_c["controller"].astype(str).unique(), key=controller_sort_key)
            for ctrl in ctrls:
                sub = sub_c[sub_c["controller"].astype(str) == ctrl]
                status = _status_array(sub)
                done = status == "completed"
                row: dict[str, Any] = dict(cond)
                row["controller"] = ctrl
                row["n_runs"] = int(len(sub))
                row["n"] = int(done.sum())
                row["n_diverged"] = int((status == "diverged").sum())
                row["n_other"] = row["n_runs"] - row["n"] - row["n_diverged"]
                row["diverged_frac"] = row["n_diverged"] / row["n_runs"] if row["n_runs"] else math.nan
                values = _per_run(sub[done])
                for q in ROBUST_QUANTITIES:
                    _stats(values[q], row, q, median=True, ci_level=level)
                row["n_nonfinite"] = _count_nonfinite(values, ROBUST_QUANTITIES)
                rows.append(row)
    columns = [*keys, "controller", "n_runs", "n", "n_diverged", "n_other", "diverged_frac", "n_nonfinite"]
    for q in ROBUST_QUANTITIES:
        columns += [f"{q}_{s}" for s in ("mean", "std", "median", "ci_low", "ci_high", "n")]
    table = pd.DataFrame(rows, columns=columns)
    for c in ("n_runs", "n", "n_diverged", "n_other", "n_nonfinite", *(f"{q}_n" for q in ROBUST_QUANTITIES)):
        table[c] = table[c].astype("int64")
    return table


def ranking_table(
    frame: pd.DataFrame, *, conditions: Sequence[str] | None = None, ranking: Sequence[str] = PAPER_RANKING
) -> pd.DataFrame | None:
    """How often the paper's ranking holds, per condition and over all conditions.

    For each condition and seed the ranking holds on a component j if
    ``L2_j(ranking[0]) < L2_j(ranking[1]) < ...`` (strictly).  A diverged run
    counts as L² = +inf (it loses every comparison, and two diverged runs do
    not order), so a seed is *compared* when every variant has a completed or
    diverged run; seeds where a variant failed, was interrupted or is missing
    are *excluded*.  If a (condition, variant, seed) has several runs, the
    first (in folder order) is used.

    Columns: the condition columns, ``n_compared``, ``n_excluded``, and
    ``holds_eta1``, ``holds_eta2``, ``holds_both`` (counts) with their
    fractions ``*_frac`` of ``n_compared``.  The last row (condition columns
    ``"all"``) pools every condition.  Returns None unless every variant of
    ``ranking`` is in the sweep.
    """
    ranking = list(ranking)
    if not len(frame) or not set(ranking) <= set(frame["controller"].astype(str)):
        return None
    keys = list(condition_columns(frame) if conditions is None else conditions)
    sub_all = frame[frame["controller"].astype(str).isin(ranking)].copy()
    l2 = _per_run(sub_all)
    status = _status_array(sub_all)
    for comp in ("L2_eta1", "L2_eta2"):
        v = l2[comp]
        sub_all[f"_{comp}"] = np.where(status == "completed", v, np.where(status == "diverged", np.inf, np.nan))
    # (a completed run without an L2 value is NaN: its seed is excluded)
    sub_all["_seed"] = sub_all["seed"].astype(str)

    def tally(sub: pd.DataFrame) -> dict[str, int]:
        out = {"n_compared": 0, "n_excluded": 0, "holds_eta1": 0, "holds_eta2": 0, "holds_both": 0}
        for _, runs in sub.groupby("_seed", sort=False):
            first = runs.drop_duplicates("controller", keep="first").set_index("controller")
            if not set(ranking) <= set(first.index):
                out["n_excluded"] += 1
                continue
            e1 = [float(first.at[c, "_L2_eta1"]) for c in ranking]
            e2 = [float(first.at[c, "_L2_eta2"]) for c in ranking]
            if any(math.isnan(x) for x in e1 + e2):
                out["n_excluded"] += 1
                continue
            h1 = all(a < b for a, b in zip(e1, e1[1:]))
            h2 = all(a < b for a, b in zip(e2, e2[1:]))
            out["n_compared"] += 1
            out["holds_eta1"] += int(h1)
            out["holds_eta2"] += int(h2)
            out["holds_both"] += int(h1 and h2)
        return out

    rows = []
    for cond, sub in _sorted_groups(sub_all, keys):
        rows.append({**cond, **tally(sub)})
    if keys:
        total = {k: "all" for k in keys}
        counts = {
            c: sum(r[c] for r in rows) for c in ("n_compared", "n_excluded", "holds_eta1", "holds_eta2", "holds_both")
        }
        rows.append({**total, **counts})
    table = pd.DataFrame(rows, columns=[*keys, "n_compared", "n_excluded", "holds_eta1", "holds_eta2", "holds_both"])
    n = table["n_compared"].astype(float).replace(0.0, np.nan)
    for c in ("holds_eta1", "holds_eta2", "holds_both"):
        table[f"{c}_frac"] = table[c].astype(float) / n
    return table


def param_summary(frame: pd.DataFrame, param: str, *, level: float = CI_LEVEL) -> pd.DataFrame:
    """Per controller and value of the swept ``param`` (e.g. ``"gains.alpha"``), pooled over
    everything else (seeds, other conditions): the statistics of :func:`robustness_table`
    with a numeric ``value`` column; values that are not numbers are dropped."""
    col = f"param.{param}"
    if col not in frame.columns:
        raise ValueError(f"param_summary: {param!r} is not a swept parameter of this sweep")
    table = robustness_table(frame, conditions=[col], level=level)
    table.insert(0, "value", [_as_float(v) for v in table[col]])
    table = table[np.isfinite(table["value"].to_numpy(dtype=float))].reset_index(drop=True)
    return table.drop(columns=[col])


def extra_outputs(frame: pd.DataFrame) -> dict[str, Any]:
    """What the sweep gets beyond Table 1: ``robustness`` (bool) and ``figures``
    (swept parameter -> figure stem for every :data:`SENSITIVITY_PARAMS` entry
    with more than one numeric value)."""
    figures = {}
    for param, (stem, _, _) in SENSITIVITY_PARAMS.items():
        col = f"param.{param}"
        if col in frame.columns:
            values = {v for v in (_as_float(x) for x in frame[col]) if math.isfinite(v)}
            if len(values) > 1:
                figures[param] = stem
    return {"robustness": is_robustness_sweep(frame), "figures": figures}


def fixed_params_text(frame: pd.DataFrame) -> str:
    """One line naming the overrides that every job of the sweep shares ('' if none), and the seeds."""
    fixed = []
    for col in frame.columns:
        if col.startswith("param.") and col != "param.seed" and frame[col].nunique(dropna=False) == 1:
            fixed.append(f"{col.removeprefix('param.')}={frame[col].iloc[0]}")
    seeds = sorted({str(s) for s in frame["seed"].dropna()}, key=_num_key) if "seed" in frame.columns else []
    parts = []
    if seeds:
        parts.append(f"Seeds: {len(seeds)} ({', '.join(seeds) if len(seeds) <= 12 else seeds[0] + ' … ' + seeds[-1]}).")
    if fixed:
        parts.append("Same in every job: " + ", ".join(_md_code(f) for f in fixed) + ".")
    return " ".join(parts)


def _cond_header(key: str) -> str:
    return _md_escape(key.removeprefix("param."))


def _ci_text(lo: float, hi: float) -> str:
    return f"[{_fmt(lo)}, {_fmt(hi)}]" if math.isfinite(lo) and math.isfinite(hi) else "—"


ROBUSTNESS_FOOTNOTE = (
    "Statistics over the completed runs of each variant and condition (n = completed / all runs): "
    "mean ± sample standard deviation (ddof = 1), the 95 % confidence interval of the mean as a "
    "Student-t interval mean ± t(0.975, n−1)·s/√n (— for n < 2), and the median. Diverged = fraction "
    "of all runs that diverged (excluded from the statistics); non-finite = completed runs with a NaN "
    "or ±inf metric (left out of that metric's statistics, whose n is then shown). L² η1 [m], "
    "L² η2 [rad] (eq. 29), peak |τ| [N·m] (largest absolute wheel torque), energy ∫‖τ‖² dt "
    "[N²·m²·s], chattering [N·m/s] (total variation of τ per second, mean of both wheels). Variants: "
    + "; ".join(f"`{k}` = {v}" for k, v in CONTROLLER_LABELS.items())
    + "."
)

RANKING_FOOTNOTE = (
    "The paper's ranking L²(`fosmc_rbf`) < L²(`fosmc_rbf_nochi`) < L²(`smc_rbf`), checked per seed "
    "(same disturbance realisation and initial offset for all three) on η1, η2 and on both; fraction "
    "(count / seeds compared). A diverged run counts as L² = ∞; seeds where a variant failed or is "
    "missing are excluded. The last row pools every condition."
)


def robustness_markdown(table: pd.DataFrame) -> str:
    """The robustness table as Markdown (condition columns, variant, runs, and per quantity
    mean ± std, 95 % CI, median) plus a footnote."""
    keys = [c for c in table.columns if c.startswith("param.")]
    names = {q: QUANTITIES[q].heading(unit=False) for q in ROBUST_QUANTITIES}
    full = ("L2_eta1", "L2_eta2", "peak_tau")  # mean ± std, CI and median; the others mean ± std only
    header = [_cond_header(k) for k in keys] + ["Variant", "Runs", "Diverged", "Non-finite"]
    for q in ROBUST_QUANTITIES:
        header += (
            [f"{names[q]} mean ± std", f"{names[q]} 95 % CI", f"{names[q]} median"]
            if q in full
            else [f"{names[q]} mean ± std"]
        )
    lines = [
        "| " + " | ".join(header) + " |",
        "| " + " | ".join([":-:"] * len(keys) + [":--"] + ["--:"] * (len(header) - len(keys) - 1)) + " |",
    ]
    for row in table.to_dict("records"):
        cells = [_md_escape(str(row[k])) for k in keys]
        cells += [
            f"`{_md_escape(str(row['controller']))}`",
            f"{int(row['n'])}/{int(row['n_runs'])}",
            f"{row['diverged_frac']:.2f}" if math.isfinite(row["diverged_frac"]) else "—",
            str(int(row.get("n_nonfinite", 0))),
        ]
        for q in ROBUST_QUANTITIES:
            mean, std = row[f"{q}_mean"], row[f"{q}_std"]
            if not math.isfinite(mean):
                text = _NO_RESULT_DIVERGED if int(row["n_diverged"]) else _NO_RESULT_OTHER
                cells += [text, "—", "—"] if q in full else [text]
                continue
            text = _fmt(mean) + (f" ± {_fmt_std(std, mean)}" if math.isfinite(std) else "")
            n_q = int(row.get(f"{q}_n", row["n"]))
            if n_q < int(row["n"]):
                text += f" (n={n_q})"
            cells.append(text)
            if q in full:
                cells.append(_ci_text(row[f"{q}_ci_low"], row[f"{q}_ci_high"]))
                cells.append(_fmt(row[f"{q}_median"]))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n\n" + ROBUSTNESS_FOOTNOTE + "\n"


def ranking_markdown(table: pd.DataFrame) -> str:
    """The ranking table as Markdown plus a footnote."""
    keys = [c for c in table.columns if c.startswith("param.")]
    header = [_cond_header(k) for k in keys] + [
        "Seeds compared",
        "Excluded",
        "η1 order holds",
        "η2 order holds",
        "both hold",
    ]
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join([":-:"] * len(keys) + ["--:"] * 5) + " |"]
    for row in table.to_dict("records"):
        n = int(row["n_compared"])
        cells = [("**all**" if str(row[k]) == "all" else _md_escape(str(row[k]))) for k in keys]
        cells += [str(n), str(int(row["n_excluded"]))]
        for c in ("holds_eta1", "holds_eta2", "holds_both"):
            cells.append(f"{row[c + '_frac']:.2f} ({int(row[c])}/{n})" if n else "—")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n\n" + RANKING_FOOTNOTE + "\n"


def write_robustness(
    frame: pd.DataFrame, out_dir: str | os.PathLike
) -> tuple[pd.DataFrame, pd.DataFrame | None, list[Path]]:
    """Write ``robustness.csv|.md`` and, if all three paper variants are in the sweep,
    ``ranking.csv|.md``; return both tables and the written paths."""
    out = Path(out_dir)
    _mkdir(out)
    rob = robustness_table(frame)
    fixed = fixed_params_text(frame)
    files = [
        _write_text(out / "robustness.csv", rob.to_csv(index=False, lineterminator="\n")),
        _write_text(
            out / "robustness.md", "# Robustness\n\n" + (fixed + "\n\n" if fixed else "") + robustness_markdown(rob)
        ),
    ]
    rank = ranking_table(frame)
    if rank is not None:
        files += [
            _write_text(out / "ranking.csv", rank.to_csv(index=False, lineterminator="\n")),
            _write_text(out / "ranking.md", "# How often the paper's ranking holds\n\n" + ranking_markdown(rank)),
        ]
    return rob, rank, files


def _robust_runs(frame: pd.DataFrame) -> pd.DataFrame:
    """Completed runs with their Table-1 quantities (for the box plots)."""
    done = frame[_status_array(frame) == "completed"]
    values = _per_run(done)
    out = pd.DataFrame({"controller": done["controller"].astype(str).to_numpy()})
    for q in ROBUST_QUANTITIES:
        out[q] = values[q]
    if "param.disturbance.scale" in done.columns:
        out["group"] = done["param.disturbance.scale"].astype(str).to_numpy()
    return out


def report_section(sweep: Sweep) -> Section:
    """The Monte-Carlo family of a robustness sweep (:func:`is_robustness_sweep`): the robustness
    and ranking tables (:func:`write_robustness`) and the box figure; nothing otherwise."""
    frame = sweep.runs
    if not is_robustness_sweep(frame):
        return Section()
    from nhmr_exp.report import study_plots  # lazy: matplotlib

    rob, rank, files = write_robustness(frame, sweep.out)
    fixed = fixed_params_text(frame)
    box_runs = _robust_runs(frame)
    figures = (
        [("robustness_box", study_plots.box_figure(box_runs, sweep.out, formats=sweep.formats))]
        if len(box_runs)
        else []
    )
    L = ["", "## Robustness (Monte-Carlo over seeds)", ""]
    if fixed:
        L += [fixed, ""]
    L.append(robustness_markdown(rob).rstrip("\n"))
    if rank is not None:
        L += ["", "## How often the paper's ranking holds", "", ranking_markdown(rank).rstrip("\n")]
    return Section(markdown=block(L), files=files, figures=figures)


def sensitivity_section(sweep: Sweep) -> Section:
    """One figure per swept parameter of :data:`SENSITIVITY_PARAMS` with two numeric values or
    more (the quantities against it); no Markdown of its own."""
    frame = sweep.runs
    figures: list[tuple[str, list[Path]]] = []
    for param, stem in extra_outputs(frame)["figures"].items():
        summary = param_summary(frame, param)
        if summary[[f"{q}_mean" for q in ROBUST_QUANTITIES]].notna().any().any():
            from nhmr_exp.report import study_plots  # lazy: matplotlib

            _, xlabel, logx = SENSITIVITY_PARAMS[param]
            files = study_plots.param_figure(
                summary, sweep.out, stem=stem, xlabel=xlabel, logx=logx, formats=sweep.formats
            )
            figures.append((stem, files))
    return Section(figures=figures)
