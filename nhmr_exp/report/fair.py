"""Tables and figure of the fair comparison (the flow: :mod:`nhmr_exp.tuning`).

Reads a flow's folder (``tune/<controller>/`` Optuna studies, ``eval/{tuned,paper}/<controller>/``
held-out batches) and writes into it:

* ``fair.md`` — the budget as read back from the study folders, the tuned gains beside the
  paper's shared ones, the held-out means with 95 % t intervals, and how often the paper's
  ranking holds on the held-out conditions with each gain set;
* ``fair.csv`` (held-out means and intervals), ``fair_gains.csv``, ``fair_ranking.csv``;
* ``fair_heldout.png`` / ``.pdf`` — held-out means and intervals, tuned beside paper gains.

The cost of a simulation is ``J = L2[eta1] + L2[eta2] + w * energy``
(:func:`nhmr_exp.model.metrics.objective`, the L2 norms of eq. (29)), with the flow's ``w``.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import cast

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.lines import Line2D

from nhmr_exp.files import read_json
from nhmr_exp.report import plots
from nhmr_exp.report.common import controller_label, controller_sort_key, write_text
from nhmr_exp.report.quantities import QUANTITIES as _TABLE
from nhmr_exp.report.robustness import PAPER_RANKING
from nhmr_exp.report.table1 import CI_LEVEL, t_interval

__all__ = [
    "QUANTITIES",
    "gains_table",
    "heldout_frame",
    "heldout_table",
    "mean_ci",
    "ranking_frequency",
    "write_report",
]

#: quantities of the held-out table: column -> (label, unit); all but the cost J are the report's
#: quantities (:data:`nhmr_exp.report.quantities.QUANTITIES`)
QUANTITIES: dict[str, tuple[str, str]] = {
    **{q: (_TABLE[q].label, _TABLE[q].unit) for q in ("L2_eta1", "L2_eta2", "energy")},
    "J": ("J = L²η1 + L²η2 + w·energy", ""),
}
GAIN_SETS = ("tuned", "paper")
#: the report's quantities of each held-out simulation (:func:`heldout_frame`)
_HELDOUT_QUANTITIES = ("L2_eta1", "L2_eta2", "energy", "peak_tau")


def mean_ci(values: Sequence[float] | np.ndarray, level: float = CI_LEVEL) -> tuple[float, float, float, int]:
    """Mean and Student-t interval of ``values`` (non-finite values dropped).

    Returns
    -------
    (mean, lo, hi, n)
        ``mean ± t_{(1+level)/2, n-1} s / sqrt(n)`` (``s`` with ddof = 1); NaN bounds for n < 2.
    """
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return (math.nan, math.nan, math.nan, 0)
    lo, hi = t_interval(v, level)
    return (float(v.mean()), lo, hi, int(v.size))


def heldout_frame(out: Path, *, energy_weight: float) -> pd.DataFrame:
    """One row per held-out simulation: ``gains`` (tuned | paper), ``controller``, ``seed``,
    ``scale`` (disturbance amplitude), ``status``, ``L2_eta1`` [m], ``L2_eta2`` [rad],
    ``energy`` [N² m² s], ``peak_tau`` [N m] and ``J`` (``inf`` unless completed)."""
    from nhmr_exp.model.metrics import objective  # the one formula of the cost

    rows = []
    for g in GAIN_SETS:
        base = Path(out) / "eval" / g
        for cdir in sorted(base.iterdir()) if base.is_dir() else ():
            rec = read_json(cdir / "metrics.json")
            if not rec:
                continue
            for run in rec.get("runs") or []:
                m = run.get("metrics") or {}
                ok = run.get("status") == "completed"
                rows.append(
                    {
                        "gains": g,
                        "controller": cdir.name,
                        "seed": run.get("seed"),
                        "scale": float((run.get("params") or {}).get("disturbance.scale", math.nan)),
                        "status": run.get("status"),
                        **{q: _TABLE[q].of_run(m) if ok else math.inf for q in _HELDOUT_QUANTITIES},
                        "J": objective(run, energy_weight=energy_weight),
                    }
                )
    return pd.DataFrame(
        rows,
        columns=["gains", "controller", "seed", "scale", "status", *_HELDOUT_QUANTITIES, "J"],
    )


def heldout_table(frame: pd.DataFrame, *, level: float = CI_LEVEL) -> pd.DataFrame:
    """Per gain set and controller: ``n`` simulations, ``completed``, and for each of
    :data:`QUANTITIES` its mean over the completed ones with the ``level`` t interval
    (``<q>_mean``, ``<q>_lo``, ``<q>_hi``)."""
    rows = []
    for (g, c), sub in frame.groupby(["gains", "controller"], sort=False):
        row = {"gains": g, "controller": c, "n": len(sub), "completed": int((sub["status"] == "completed").sum())}
        for q in QUANTITIES:
            mean, lo, hi, _ = mean_ci(sub[q].to_numpy())
            row.update({f"{q}_mean": mean, f"{q}_lo": lo, f"{q}_hi": hi})
        rows.append(row)
    table = pd.DataFrame(rows)
    if table.empty:
        return table
    table["_g"] = table["gains"].map(lambda g: GAIN_SETS.index(g) if g in GAIN_SETS else len(GAIN_SETS))
    table["_c"] = table["controller"].map(controller_sort_key)
    return table.sort_values(["_g", "_c"]).drop(columns=["_g", "_c"]).reset_index(drop=True)


def ranking_frequency(
    frame: pd.DataFrame,
    *,
    order: Sequence[str] = PAPER_RANKING,
    quantities: Sequence[str] = ("L2_eta1", "L2_eta2", "J"),
) -> pd.DataFrame:
    """How often ``order`` (best first; default the paper's: proposed < Δ = 0 < stand-in) holds.

    A condition is one (seed, amplitude) pair of a gain set where every controller of ``order``
    has a simulation; it holds for a quantity when the values are strictly increasing along
    ``order`` (a run that did not complete counts as ``inf``, the worst). One row per gain set
    and amplitude, and an ``all`` row per gain set: ``conditions`` and, per quantity,
    ``holds.<q>`` (count) and ``freq.<q>`` (fraction).
    """
    order = list(order)
    rows = []
    sub = frame[frame["controller"].isin(order)]
    for g, gsub in sub.groupby("gains", sort=False):
        wide = {
            q: gsub.pivot_table(index=["seed", "scale"], columns="controller", values=q, aggfunc="first")
            for q in quantities
        }
        if not all(c in wide[quantities[0]].columns for c in order):
            continue  # a controller of the order was not evaluated with these gains: no condition
        idx = wide[quantities[0]].dropna(subset=order).index
        holds = {}
        for q in quantities:
            w = wide[q].reindex(idx)
            ok = np.ones(len(w), dtype=bool)
            for a, b in zip(order, order[1:]):
                ok &= (w[a] < w[b]).to_numpy()
            holds[q] = pd.Series(ok, index=idx)
        scales = sorted({s for _, s in idx})
        for label, mask in [("all", None)] + [(s, s) for s in scales]:
            sel = np.ones(len(idx), dtype=bool) if mask is None else np.array([s == mask for _, s in idx])
            row = {"gains": g, "scale": label, "conditions": int(sel.sum())}
            for q in quantities:
                k = int(holds[q].to_numpy()[sel].sum())
                row[f"holds.{q}"] = k
                row[f"freq.{q}"] = k / sel.sum() if sel.sum() else math.nan
            rows.append(row)
    return pd.DataFrame(rows)


def _load_config(cfg_path: Path):
    """The resolved config an evaluation saved, or None (no such file, not YAML)."""
    from omegaconf import OmegaConf

    try:
        return OmegaConf.load(cfg_path)
    except Exception:  # noqa: BLE001 - missing or damaged: its values are shown as "–"
        return None


def _paper_value(cfg, key: str):
    from omegaconf import Container, OmegaConf

    if cfg is None:
        return None
    try:
        v = OmegaConf.select(cfg, key, default=None)
    except Exception:  # noqa: BLE001 - no such key: shown as "–"
        return None
    return OmegaConf.to_container(v) if isinstance(v, Container) else v


_RANGE = re.compile(r"\s*(tag\(\s*log\s*,\s*)?interval\(\s*([^,()\s]+)\s*,\s*([^,()\s]+)\s*\)\s*(\))?\s*")


def search_range(expr: str) -> tuple[float, float, bool] | None:
    """``(low, high, log)`` of a search range ``interval(a, b)`` (uniform) or
    ``tag(log, interval(a, b))`` (log-uniform), the syntax of :data:`nhmr_exp.tuning.SPACES`;
    None for anything else."""
    m = _RANGE.fullmatch(str(expr))
    if m is None or bool(m.group(1)) != bool(m.group(4)):
        return None
    try:
        low, high = float(m.group(2)), float(m.group(3))
    except ValueError:
        return None
    if not (math.isfinite(low) and math.isfinite(high)):
        return None
    return low, high, bool(m.group(1))


def at_bound(value: float, rng: tuple[float, float, bool] | None, tol: float = 0.02) -> str:
    """``low``/``high`` when ``value`` lies within ``tol`` of the range's width from that end
    (measured in log space for a log range), else ``""``."""
    if rng is None or not math.isfinite(value):
        return ""
    lo, hi, log = rng
    f = (lambda x: math.log(x)) if log and lo > 0 else (lambda x: x)
    width = f(hi) - f(lo)
    if width <= 0:
        return ""
    if f(value) - f(lo) <= tol * width:
        return "low"
    if f(hi) - f(value) <= tol * width:
        return "high"
    return ""


def gains_table(
    out: Path, controllers: Sequence[str], spaces: Mapping[str, Mapping[str, str]] | None = None
) -> pd.DataFrame:
    """One row per controller and tuned key: ``controller``, ``key``, ``tuned`` (Optuna's best),
    ``range`` (the search space, from ``spaces``), ``at_bound`` (``low``/``high`` if the tuned
    value is within 2 % of an end of its range: the range, not the budget, may be binding),
    ``paper`` (the shared value, read from the paper-gains evaluation's ``config.yaml``),
    ``best_J`` (the study's best training cost)."""
    from omegaconf import OmegaConf

    rows = []
    for c in controllers:
        res_path = Path(out) / "tune" / c / "optimization_results.yaml"
        if not res_path.is_file():
            continue
        res = cast(dict, OmegaConf.to_container(OmegaConf.load(res_path)))  # a mapping (the flow's)
        paper_cfg = _load_config(Path(out) / "eval" / "paper" / c / "config.yaml")
        for key, val in (res.get("best_params") or {}).items():
            paper = _paper_value(paper_cfg, str(key))
            if isinstance(paper, list):
                paper = paper[0] if len(set(paper)) == 1 else json.dumps(paper)
            expr = ((spaces or {}).get(c) or {}).get(str(key), "")
            rows.append(
                {
                    "controller": c,
                    "key": str(key),
                    "tuned": float(val),
                    "range": expr,
                    "at_bound": at_bound(float(val), search_range(expr)),
                    "paper": paper,
                    "best_J": float(res["best_value"]),
                }
            )
    return pd.DataFrame(rows, columns=["controller", "key", "tuned", "range", "at_bound", "paper", "best_J"])


# ---------------------------------------------------------------------------
# markdown, csv, figure
# ---------------------------------------------------------------------------


def _f(x) -> str:
    if isinstance(x, str):
        return x
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    return f"{x:.4g}"


def _ci(row: Mapping, q: str) -> str:
    return f"{_f(row[q + '_mean'])} [{_f(row[q + '_lo'])}, {_f(row[q + '_hi'])}]"


def _budget_lines(budgets: Mapping[str, Mapping]) -> list[str]:
    lines = [
        "| controller | trials run | n_trials | sampler seed | start-up trials | simulations | training axes | w |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c, b in budgets.items():
        axes = "; ".join(b.get("axes") or [])
        lines.append(
            f"| {c} | {b['trials']} | {_show(b['n_trials'])} | {_show(b['sampler_seed'])} | "
            f"{_show(b['startup_trials'])} | {b['simulations']} | `{axes}` | {_show(b['energy_weight'])} |"
        )
    same = len({json.dumps({k: v for k, v in b.items()}, sort_keys=True, default=str) for b in budgets.values()}) <= 1
    lines.append("")
    lines.append(
        "Every controller had the same budget (read back from the trial folders)."
        if same
        else "**The budgets differ** between the studies (see the table): the comparison is not fair as run."
    )
    return lines


def _show(v) -> str:
    if isinstance(v, (list, tuple)):
        return ", ".join(str(x) for x in v) if v else "–"
    return str(v)


def heldout_figure(table: pd.DataFrame, out_dir: Path, *, formats: Sequence[str] = ("png", "pdf")) -> list[Path]:
    """``fair_heldout``: one panel per quantity of :data:`QUANTITIES` (stacked, one column wide),
    the held-out mean of each controller (bars: the 95 % t interval) in its colour and marker
    (:func:`nhmr_exp.report.plots.controller_styles`), tuned gains (filled) beside the paper's
    gains (hollow); the legend names the controllers by their labels."""
    controllers = sorted(table["controller"].unique(), key=controller_sort_key)
    styles = plots.controller_styles(controllers)
    qs = list(QUANTITIES)
    with matplotlib.rc_context(plots._RC):
        fig = plots._new_figure(len(qs), len(controllers) + len(GAIN_SETS))
        w, h = plots.PANEL_SIZE
        fig.set_size_inches(w, 0.6 * h * len(qs) + plots._LEGEND_ROW * (len(controllers) + len(GAIN_SETS)) + 0.1)
        axes = fig.subplots(len(qs), 1, sharex=True, squeeze=False)[:, 0]
        for ax, q in zip(axes, qs):
            for i, c in enumerate(controllers):
                st = styles[c]
                for j, g in enumerate(GAIN_SETS):
                    r = table[(table["controller"] == c) & (table["gains"] == g)]
                    if r.empty:
                        continue
                    r = r.iloc[0]
                    m, lo, hi = r[f"{q}_mean"], r[f"{q}_lo"], r[f"{q}_hi"]
                    err = [[m - lo], [hi - m]] if np.isfinite([lo, hi]).all() else None
                    ax.errorbar(
                        [i + (j - 0.5) * 0.3],
                        [m],
                        yerr=err,
                        linestyle="none",
                        marker=st["marker"],
                        markersize=4,
                        color=st["color"],
                        capsize=2,
                        elinewidth=0.7,
                        markerfacecolor=st["color"] if g == "tuned" else "white",
                        label=controller_label(c) if g == GAIN_SETS[0] else "_",
                    )
            label, unit = QUANTITIES[q]
            ax.set_title(label + (f" [{unit}]" if unit else ""), loc="left", fontsize=plots.FONT_SIZE)
        # the controllers are named by the legend (their labels are too long for ticks)
        axes[-1].set_xticks(range(len(controllers)), [""] * len(controllers))
        axes[-1].tick_params(axis="x", length=0)
        axes[-1].set_xlim(-0.5, len(controllers) - 0.5)
        for text, face in (("tuned gains (filled)", "0.3"), ("paper's gains (hollow)", "white")):
            axes[-1].add_line(
                Line2D([], [], marker="o", linestyle="none", color="0.3", markerfacecolor=face, label=text)
            )
        plots._legend(fig)
        try:
            return plots._save(fig, Path(out_dir), "fair_heldout", plots.check_formats(formats))
        finally:
            fig.clear()


def write_report(out: Path, budgets: Mapping[str, dict], *, formats: Sequence[str] = ("png", "pdf")) -> Path:
    """Write ``fair.md``, the CSVs and the figure (in ``formats``) into the flow's folder ``out``;
    return ``fair.md``.

    ``budgets`` maps each controller to the budget its study actually used, as read back from its
    trial folders by the flow (:func:`nhmr_exp.tuning.study_budget`)."""
    out = Path(out)
    manifest = read_json(out / "fair.json") or {}
    settings = manifest.get("settings") or {}
    w = float(settings.get("energy_weight", 0.0))
    controllers = sorted(
        settings.get("controllers") or [p.name for p in (out / "tune").iterdir()], key=controller_sort_key
    )
    budgets = {c: budgets.get(c, {}) for c in controllers}
    frame = heldout_frame(out, energy_weight=w)
    table = heldout_table(frame)
    ranking = ranking_frequency(frame)
    gains = gains_table(out, controllers, manifest.get("spaces"))
    table.to_csv(out / "fair.csv", index=False) if not table.empty else write_text(out / "fair.csv", "")
    gains.to_csv(out / "fair_gains.csv", index=False)
    ranking.to_csv(out / "fair_ranking.csv", index=False)
    figs = heldout_figure(table, out, formats=formats) if not table.empty and formats else []

    L = ["# A fair comparison: the same tuning budget for every controller", ""]
    L.append(
        f"Cost of one simulation: J = L²[η1] + L²[η2] + w·energy with w = {w:g} per N² m² s "
        "(`nhmr_exp.model.metrics.objective`; energy = ∫‖τ‖² dt). Every trial is the mean of J over the "
        f"training seeds {settings.get('train_seeds')} × disturbance amplitudes "
        f"{settings.get('train_scales')}, horizon {settings.get('duration')} s; held out: seeds "
        f"{settings.get('eval_seeds')} × amplitudes {settings.get('eval_scales')}."
    )
    L += ["", "## Budget (read back from the study folders)", ""] + _budget_lines(budgets)
    if manifest.get("optuna"):
        L += [
            "",
            f"Sampler: Optuna {manifest['optuna']}, TPESampler (another Optuna version may suggest other trials).",
        ]
    L += [
        "",
        "## Tuned gains (Optuna's best) beside the paper's shared gains",
        "",
        "| controller | gain | search range | tuned | paper | best training J |",
        "|---|---|---|---|---|---|",
    ]
    for _, r in gains.iterrows():
        mark = f" (at the {r['at_bound']} end)" if r["at_bound"] else ""
        L.append(
            f"| {r['controller']} | `{r['key']}` | `{r['range']}` | {_f(r['tuned'])}{mark} | {_f(r['paper'])} | "
            f"{_f(r['best_J'])} |"
        )
    n_bound = int((gains["at_bound"] != "").sum()) if not gains.empty else 0
    if n_bound:
        L += [
            "",
            f"{n_bound} of {len(gains)} tuned gains lie within 2 % of an end of their search range: there "
            "the range, not the budget, limits the tuning.",
        ]
    L += [
        "",
        f"## Held-out means, {int(CI_LEVEL * 100)} % t intervals",
        "",
        "| gains | controller | completed | "
        + " | ".join(f"{lab}" + (f" [{u}]" if u else "") for lab, u in QUANTITIES.values())
        + " |",
        "|---|---|---|" + "---|" * len(QUANTITIES),
    ]
    for _, r in table.iterrows():
        L.append(
            f"| {r['gains']} | {controller_label(r['controller'])} | {r['completed']}/{r['n']} | "
            + " | ".join(_ci(r, q) for q in QUANTITIES)
            + " |"
        )
    L += ["", "## How often the paper's ranking holds (proposed < Δ = 0 < stand-in), per held-out condition", ""]
    if ranking.empty:
        L.append("Not computed: the held-out runs of fosmc_rbf, fosmc_rbf_nochi and smc_rbf are not all there.")
    else:
        L += ["| gains | amplitude | conditions | on L²[η1] | on L²[η2] | on J |", "|---|---|---|---|---|---|"]
        for _, r in ranking.iterrows():
            cells = [f"{r[f'holds.{q}']}/{r['conditions']} ({_f(r[f'freq.{q}'])})" for q in ("L2_eta1", "L2_eta2", "J")]
            L.append(f"| {r['gains']} | {r['scale']} | {r['conditions']} | " + " | ".join(cells) + " |")
        L += ["", _verdict(ranking)]
    if figs:
        L += [
            "",
            f"![held-out means]({figs[0].name})",
            "",
            "Figure: held-out means with 95 % t intervals; filled: tuned gains, hollow: the paper's gains.",
        ]
    L += [
        "",
        "Files: `fair.csv` (held-out table), `fair_gains.csv`, `fair_ranking.csv`, `tune/<controller>/` "
        "(Optuna studies), `eval/{tuned,paper}/<controller>/` (held-out batches).",
    ]
    md = out / "fair.md"
    write_text(md, "\n".join(L) + "\n")
    return md


def _verdict(ranking: pd.DataFrame) -> str:
    """One sentence comparing the ranking frequency on J with tuned and with paper gains."""
    allrows = ranking[ranking["scale"] == "all"].set_index("gains")
    if not {"tuned", "paper"} <= set(allrows.index):
        return ""
    t, p = allrows.loc["tuned", "freq.J"], allrows.loc["paper", "freq.J"]
    return (
        f"On J the paper's ranking holds in {_f(100 * t)} % of the held-out conditions with tuned gains and "
        f"in {_f(100 * p)} % with the paper's shared gains."
    )
