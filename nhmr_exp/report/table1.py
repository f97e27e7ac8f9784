"""Table 1 of the paper from a sweep's frame: the statistics per controller (mean ± std over the
completed runs), and its Markdown, CSV and booktabs LaTeX forms."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from nhmr_exp.report.common import CONTROLLER_LABELS_TEX as _CONTROLLER_LABELS_TEX
from nhmr_exp.report.common import (
    CONTROLLER_SHORT_TEX,
    controller_label,
    controller_sort_key,
)
from nhmr_exp.report.common import as_float as _as_float
from nhmr_exp.report.common import mkdir as _mkdir
from nhmr_exp.report.common import natural_key as _natural_key
from nhmr_exp.report.common import one_line as _one_line
from nhmr_exp.report.common import write_text as _write_text
from nhmr_exp.report.jobs import Job
from nhmr_exp.report.jobs import per_run as _per_run
from nhmr_exp.report.quantities import QUANTITIES
from nhmr_exp.report.section import Section, Sweep, block, link
from nhmr_exp.report.studies import DEFAULT_DEFINITION, treatments_swept

#: The paper's Table 1: L² norm of the position error (eq. 29), η1 and η2,
#: kept as the published strings so that they print exactly as published.
PAPER_TABLE1: dict[str, tuple[str, str]] = {
    "smc_rbf": ("0.1548", "0.2180"),  # existing controller [32]
    "fosmc_rbf_nochi": ("0.0997", "0.0696"),  # proposed with Δ = 0
    "fosmc_rbf": ("0.0100", "0.0150"),  # proposed
}
#: the quantities of :data:`PAPER_TABLE1`'s two values, in their order
PAPER_COLUMNS: tuple[str, str] = ("L2_eta1", "L2_eta2")

#: Table-1 quantities (output columns), in table order: the keys of the one table of quantities
_QUANTITIES: tuple[str, ...] = tuple(QUANTITIES)


# --------------------------------------------------------------------------
# Table 1
# --------------------------------------------------------------------------


def _stats(v: np.ndarray, row: dict[str, Any], q: str, *, median: bool = False, ci_level: float | None = None) -> None:
    """Fill ``row`` with the statistics of quantity ``q`` over the finite values of ``v``:
    ``q`` (mean) or ``q_mean``, ``q_std`` (ddof=1), ``q_n`` (how many values entered the mean) and
    ``q_nonfinite`` (how many were NaN or ±inf and did not)."""
    v = np.asarray(v, dtype=float)
    ok = v[np.isfinite(v)]
    mean_key = f"{q}_mean" if (median or ci_level is not None) else q
    row[mean_key] = float(ok.mean()) if ok.size else math.nan
    row[f"{q}_std"] = float(ok.std(ddof=1)) if ok.size > 1 else math.nan
    if median:
        row[f"{q}_median"] = float(np.median(ok)) if ok.size else math.nan
    if ci_level is not None:
        row[f"{q}_ci_low"], row[f"{q}_ci_high"] = t_interval(ok, ci_level)
    row[f"{q}_n"] = int(ok.size)
    row[f"{q}_nonfinite"] = int(v.size - ok.size)


def _count_nonfinite(values: Mapping[str, np.ndarray], quantities: Sequence[str] = _QUANTITIES) -> int:
    """How many runs have at least one non-finite value among ``quantities``."""
    arrays = [np.asarray(values[q], dtype=float) for q in quantities]
    if not arrays or not arrays[0].size:
        return 0
    return int((~np.all(np.isfinite(np.vstack(arrays)), axis=0)).sum())


def _group_label(keys: Mapping[str, Any]) -> str:
    parts = []
    if "controller" in keys:
        parts.append(controller_label(keys["controller"]))
    for k, v in keys.items():
        if k != "controller":
            parts.append(f"{k.removeprefix('param.')}={v}")
    return ", ".join(parts)


def table1(frame: pd.DataFrame, *, group_by: Sequence[str] | str = ("controller",)) -> pd.DataFrame:
    """Table 1: one row per group (by default per controller), in display order.

    Columns: the ``group_by`` columns, ``label``, ``n`` (completed runs),
    ``n_diverged`` (diverged runs), ``n_other`` (interrupted/failed/unknown
    runs), ``n_nonfinite`` (completed runs with a NaN or ±inf among the
    quantities), and the means over the *finite values of completed* runs of
    ``L2_eta1``, ``L2_eta2`` (L² norm of η1 [m], η2 [rad], eq. 29),
    ``peak_tau`` (max of the right/left peak wheel torque [N m]), ``energy``
    (∫‖τ‖² dt [N² m² s]) and ``chattering`` (total variation of τ per second,
    mean of the wheels [N m/s]); ``<quantity>_n`` says how many values entered
    each mean.  If any group has more than one completed run,
    ``<quantity>_std`` columns hold the sample standard deviation (ddof=1; NaN
    for groups with fewer than two values).  A group without completed runs
    has NaN means (shown as "diverged" or "not completed" by the formatters).
    """
    keys = [group_by] if isinstance(group_by, str) else list(group_by)
    if not keys:
        raise ValueError("table1: group_by must name at least one column")
    missing = [k for k in keys if k not in frame.columns]
    if missing:
        raise ValueError(
            f"table1: unknown group_by column(s) {missing}; available: {', '.join(map(str, frame.columns))}"
        )
    rows: list[dict[str, Any]] = []
    if len(frame):
        for key, sub in frame.groupby(keys, dropna=False, sort=False):
            key = key if isinstance(key, tuple) else (key,)
            group = dict(zip(keys, key))
            status = sub["status"].astype(str).to_numpy() if "status" in sub else np.array(["unknown"] * len(sub))
            done = status == "completed"
            row: dict[str, Any] = dict(group)
            row["label"] = _group_label(group)
            row["n"] = int(done.sum())
            row["n_diverged"] = int((status == "diverged").sum())
            row["n_other"] = int(len(sub) - row["n"] - row["n_diverged"])
            values = _per_run(sub[done])
            for q in _QUANTITIES:
                _stats(values[q], row, q)
            row["n_nonfinite"] = _count_nonfinite(values)
            rows.append(row)
    rows.sort(
        key=lambda r: (
            controller_sort_key(r["controller"]) if "controller" in r else (0, ""),
            tuple(_num_key(r[k]) for k in keys if k != "controller"),
        )
    )
    with_std = any(r["n"] > 1 for r in rows)
    columns = [*keys, "label", "n", "n_diverged", "n_other", "n_nonfinite"]
    for q in _QUANTITIES:
        columns.append(q)
        if with_std:
            columns.append(f"{q}_std")
    columns += [f"{q}_n" for q in _QUANTITIES]
    table = pd.DataFrame(rows, columns=columns)
    for c in ("n", "n_diverged", "n_other", "n_nonfinite", *(f"{q}_n" for q in _QUANTITIES)):
        table[c] = table[c].astype("int64")
    return table.reset_index(drop=True)


# --------------------------------------------------------------------------
# Formatting: Markdown / LaTeX
# --------------------------------------------------------------------------

_NO_RESULT_DIVERGED = "diverged"
_NO_RESULT_OTHER = "not completed"


def _fmt(x: float) -> str:
    """4 significant digits, trailing zeros kept (0.01000, 12.30, 1.235e+04)."""
    return f"{x:#.4g}".rstrip(".") if math.isfinite(x) else "n/a"


def _fmt_std(x: float, mean: float) -> str:
    """A spread to the last digit of its mean as :func:`_fmt` prints it: ``0.01621 ± 0.00008``
    (not ``8.1e-05``), ``2.490 ± 0.000`` for a spread below that digit (not ``0.0``),
    ``1.235e+04 ± 0.012e+04`` in the mean's power of ten."""
    m = _fmt(mean)
    if not (math.isfinite(x) and math.isfinite(mean)):
        return "n/a"
    mantissa, _, exp = m.partition("e")
    decimals = len(mantissa.partition(".")[2])
    if exp:
        return f"{x / 10.0 ** int(exp):.{decimals}f}e{exp}"
    return f"{x:.{decimals}f}"


def _cells(row: Mapping[str, Any], pm: str) -> dict[str, str]:
    """Formatted Table-1 quantities of one row ('diverged' when nothing completed); a mean that
    left out non-finite values says so: ``0.0101 (n=2; 1 non-finite)``."""
    if int(row["n"]) == 0:
        text = _NO_RESULT_DIVERGED if int(row["n_diverged"]) > 0 else _NO_RESULT_OTHER
        return {q: text for q in _QUANTITIES}
    out = {}
    for q in _QUANTITIES:
        mean = float(row.get(q, math.nan))
        std = float(row.get(f"{q}_std", math.nan))
        n_q = int(row.get(f"{q}_n", row["n"]))
        text = _fmt(mean)
        if math.isfinite(mean) and n_q > 1 and math.isfinite(std):
            text += f" {pm} {_fmt_std(std, mean)}"
        if n_q < int(row["n"]):
            text += f" (n={n_q}; {int(row['n']) - n_q} non-finite)"
        out[q] = text
    return out


def _runs_text(row: Mapping[str, Any]) -> str:
    text = f"n={int(row['n'])}"
    if int(row.get("n_nonfinite", 0)):
        text += f" ({int(row['n_nonfinite'])} with non-finite metrics)"
    if int(row["n_diverged"]):
        text += f", {int(row['n_diverged'])} diverged"
    if int(row["n_other"]):
        text += f", {int(row['n_other'])} other"
    return text


def _paper(row: Mapping[str, Any]) -> tuple[str, str] | None:
    return PAPER_TABLE1.get(str(row["controller"])) if "controller" in row else None


def _md_escape(text: str) -> str:
    return _one_line(text).replace("\\", "\\\\").replace("|", "\\|")


TABLE1_FOOTNOTE = (
    "L² η1 [m], L² η2 [rad]: L² norm of the position tracking error η = v_d − v, eq. 29 of the "
    'paper, sqrt(1/(t_f − t_0) ∫ η_j² dt); "ours" is the mean ± sample standard deviation '
    "(ddof = 1) over the completed runs (n = number of completed runs; diverged and other "
    "non-completed runs are counted but excluded; a metric of a completed run that is not a finite "
    'number is left out of its mean and the cell says so), "paper" is the published Table 1 '
    "(— = no published row; shown only for the paper's scenario). Peak |τ| [N·m]: largest absolute "
    "torque of the right and left wheels. Energy [N²·m²·s]: control energy ∫ ‖τ‖² dt. Chattering "
    "[N·m/s]: total variation of the wheel torque per second, mean of both wheels. Means to 4 "
    "significant digits, each spread to the last digit of its mean (± 0.000: below that digit); "
    '"diverged" = no completed run.'
)


def table1_markdown(table: pd.DataFrame, *, paper: bool = True, notes: Sequence[str] = ()) -> str:
    """Table 1 as a Markdown table plus its notes and a footnote.

    Parameters
    ----------
    table : pandas.DataFrame
        From :func:`table1`.
    paper : bool
        Print the paper's published L² values beside ours (only for the paper's scenario, see
        :func:`paper_comparison`).
    notes : sequence of str
        Lines printed under the table (how the runs differ from the paper's scenario).
    """
    header = ["Controller", "Runs"]
    for quantity in QUANTITIES.values():
        if quantity.key in PAPER_COLUMNS:
            header.append(quantity.heading() + " (ours)")
            header += [quantity.heading(unit=False) + " (paper)"] if paper else []
        else:
            header.append(quantity.heading())
    lines = [
        "| " + " | ".join(header) + " |",
        "| " + " | ".join([":--", ":-:"] + ["--:"] * (len(header) - 2)) + " |",
    ]
    for row in table.to_dict("records"):
        cells = _cells(row, "±")
        paper_row = _paper(row) or ("—", "—")
        line = [_md_escape(str(row["label"])), _runs_text(row)]
        for q in _QUANTITIES:
            line.append(cells[q])
            if paper and q in PAPER_COLUMNS:
                line.append(paper_row[PAPER_COLUMNS.index(q)])
        lines.append("| " + " | ".join(line) + " |")
    text = "\n".join(lines) + "\n\n"
    if notes:
        text += "".join(f"**Note:** {_md_escape(n)}\n\n" for n in notes)
    return text + TABLE1_FOOTNOTE + "\n"


_TEX_SPECIAL = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "Δ": r"$\Delta$",
    "χ": r"$\chi$",
    "±": r"$\pm$",
    "—": "---",
    "·": r"$\cdot$",
}


def _tex_escape(text: str) -> str:
    return "".join(_TEX_SPECIAL.get(ch, ch) for ch in _one_line(text))


def _tex_label(row: Mapping[str, Any], *, short: bool = False) -> str:
    group = {k: row[k] for k in _group_columns(row)}
    controller = str(group.get("controller", ""))
    labels = CONTROLLER_SHORT_TEX if short else _CONTROLLER_LABELS_TEX
    extra = _group_label({k: v for k, v in group.items() if k != "controller"})
    if controller in labels:
        return labels[controller] + (", " + _tex_escape(extra) if extra else "")
    return _tex_escape(str(row["label"]))


def _group_columns(row: Mapping[str, Any]) -> list[str]:
    fixed = (
        {"label", "n", "n_diverged", "n_other", "n_nonfinite"}
        | set(_QUANTITIES)
        | {f"{q}_{s}" for q in _QUANTITIES for s in ("std", "n", "nonfinite")}
    )
    return [k for k in row if k not in fixed]


#: (quantity, header symbol, SI unit in text mode) of the LaTeX table's numeric columns.
_TEX_COLUMNS: tuple[tuple[str, str, str], ...] = tuple((q.key, q.tex, q.tex_unit) for q in QUANTITIES.values())


def _tex_scale(values: Sequence[float]) -> tuple[int, int, int]:
    """Common power of ten of a column, and the digits before / after the decimal point.

    The exponent ``e`` is that of the smallest positive value, so every entry divided by
    ``10**e`` is at least 1 and keeps three significant digits with two decimals; a column whose
    largest entry has three or more digits before the point gets fewer decimals (at most five
    digits an entry: one column of a two-column page holds seven columns)."""
    v = [abs(x) for x in values if math.isfinite(x) and x != 0]
    if not v:
        return 0, 1, 2
    e = math.floor(math.log10(min(v)))
    if -1 <= e <= 1:  # 0.1 ... 99: no factor, three significant digits
        e = 0 if e >= 0 else -1
    # digits of max(v) / 10**e, from the logarithms (the quotient itself can overflow near 1e308)
    digits = max(1, math.floor(math.log10(max(v))) - e + 1)
    decimals = min(2 if e != 0 or min(v) < 10 else 1, max(0, 4 - digits))
    return e, digits, decimals


#: SI prefixes the LaTeX header uses for a column's power of ten (``cm``, ``mrad``), where exact
_TEX_PREFIXES: dict[int, str] = {-2: "c", -3: "m", -6: r"$\mu$", 3: "k"}


def _tex_unit(unit: str, e: int) -> str:
    r"""The header unit of a column scaled by ``10**e``: an SI prefix where it is exact and short
    (``cm`` for metres only, ``mrad``, ``kN\,m``; never on a unit with a power, where
    ``(mN)^2`` would be meant), else ``$10^{e}$\,unit``."""
    if not e:
        return unit
    prefix = _TEX_PREFIXES.get(e) if "^" not in unit and (e != -2 or unit == "m") else None
    return prefix + unit if prefix else rf"$10^{{{e}}}$\,{unit}"


def _has_spread(row: Mapping[str, Any]) -> bool:
    """True if some quantity of ``row`` is a mean of more than one value with a finite std."""
    return int(row["n"]) > 1 and any(
        int(row.get(f"{q}_n", row["n"])) > 1 and math.isfinite(float(row.get(f"{q}_std", math.nan)))
        for q in _QUANTITIES
    )


def table1_latex(table: pd.DataFrame, *, paper: bool = True, notes: Sequence[str] = ()) -> str:
    r"""Table 1 as a booktabs ``tabular`` that fits one column of a two-column page.

    Seven narrow columns: the controller (short label), the number of completed runs, and
    L²[η1], L²[η2], peak |τ|, energy E and chattering C, each scaled by a power of ten named with
    its unit in the header and printed with a fixed number of decimals per column (right-aligned,
    so decimal-aligned). A group of more than one completed run is followed by a ``$\pm$`` row
    of sample standard deviations (ddof = 1) on the same scale and decimals; with ``paper`` the
    paper's published L² values follow each of its rows as a "paper" row. ``notes`` become
    comment lines. Set in ``\small`` with the units in ``\footnotesize``: the controllers' rows
    fit one column of a 10-pt two-column article (229.5 pt; tested by compiling it with
    pdflatex); labels that carry swept parameters may need a wider column. Needs
    ``\usepackage{booktabs}`` only.
    """
    rows = table.to_dict("records")
    paper_vals: dict[str, list[float]] = {q: [] for q in PAPER_COLUMNS}
    for row in rows:
        pp = _paper(row) if paper else None
        if pp:
            for q, v in zip(PAPER_COLUMNS, pp):
                paper_vals[q].append(float(v))
    scales = {}
    for q, _, _ in _TEX_COLUMNS:
        vals = [float(r.get(q, math.nan)) for r in rows if int(r["n"]) > 0] + paper_vals.get(q, [])
        scales[q] = _tex_scale(vals)
    units = [r"{\footnotesize " + _tex_unit(unit, scales[q][0]) + "}" for q, _, unit in _TEX_COLUMNS]
    lines = [
        "% Table 1 -- generated by nhmr_exp.report.table1; needs \\usepackage{booktabs}",
        r"{\small\setlength{\tabcolsep}{3pt}%",
        r"\begin{tabular}{l c " + " ".join("r" for _ in _TEX_COLUMNS) + "}",
        r"\toprule",
        "Controller & $n$ & " + " & ".join(sym for _, sym, _ in _TEX_COLUMNS) + r" \\",
        " & & " + " & ".join(units) + r" \\",
        r"\midrule",
    ]

    def num(q: str, x: float) -> str:
        e, _, d = scales[q]
        return f"{x / 10.0**e:.{d}f}" if math.isfinite(x) else "---"

    for row in rows:
        if int(row["n"]) == 0:
            text = "div." if int(row["n_diverged"]) else "n/a"  # narrow: explained in the comment below
            cells = [text] * len(_TEX_COLUMNS)
        else:
            cells = [num(q, float(row.get(q, math.nan))) for q, _, _ in _TEX_COLUMNS]
        # "{}" first: a row starting with "[" (the stand-in for [32]) would be read as the optional
        # argument of \midrule or of the previous row's \\
        lines.append(f"{{}}{_tex_label(row, short=True)} & {int(row['n'])} & " + " & ".join(cells) + r" \\")
        if _has_spread(row):
            spread = [
                num(q, float(row.get(f"{q}_std", math.nan)))
                if int(row.get(f"{q}_n", row["n"])) > 1 and math.isfinite(float(row.get(f"{q}_std", math.nan)))
                else "---"
                for q, _, _ in _TEX_COLUMNS
            ]
            lines.append(r"\quad $\pm$ s.d. & & " + " & ".join(spread) + r" \\")
        pp = _paper(row) if paper else None
        if pp:
            lines.append(
                r"\quad paper & & "
                + " & ".join(
                    num(q, float(pp[PAPER_COLUMNS.index(q)])) if q in PAPER_COLUMNS else "---"
                    for q, _, _ in _TEX_COLUMNS
                )
                + r" \\"
            )
    lines += [r"\bottomrule", r"\end{tabular}}"]
    legend = "; ".join(
        f"{CONTROLLER_SHORT_TEX[c]} = {_CONTROLLER_LABELS_TEX[c]}"
        for c in sorted({str(r.get("controller")) for r in rows} & set(CONTROLLER_SHORT_TEX), key=controller_sort_key)
    )
    lines.append("% " + legend.replace("\n", " "))
    lines.append(
        "% $n$: completed runs averaged; $\\pm$ s.d.: sample standard deviation (ddof = 1) of the row above;"
        " E = control energy, C = chattering (total variation of tau per s); div. = every run diverged,"
        " n/a = no run completed"
    )
    lines += ["% Note: " + _one_line(n) for n in notes]
    return "\n".join(lines) + "\n"


def write_tables(
    table: pd.DataFrame, out_dir: str | os.PathLike, *, paper: bool = True, notes: Sequence[str] = ()
) -> list[Path]:
    """Write ``table1.csv`` (full precision), ``table1.md`` and ``table1.tex``; ``paper`` and
    ``notes`` as for :func:`table1_markdown` (see :func:`paper_comparison`)."""
    out = Path(out_dir)
    _mkdir(out)
    csv_text = table.to_csv(index=False, float_format=None, lineterminator="\n")
    return [
        _write_text(out / "table1.csv", csv_text),
        _write_text(out / "table1.md", "# Table 1\n\n" + table1_markdown(table, paper=paper, notes=notes)),
        _write_text(out / "table1.tex", table1_latex(table, paper=paper, notes=notes)),
    ]


#: The scenario beside whose numbers Table 1 is printed: the project's reproduction of the paper
#: (the paper itself states no horizon): key -> (value, what it is).
PAPER_SCENARIO: dict[str, tuple[str, str]] = {
    "sim.duration": ("20.0", "the 20 s horizon of the reproduction (the paper gives none)"),
    "robot": ("paper", "robot=paper"),
    "trajectory": ("sinusoid", "trajectory=sinusoid"),
    "disturbance": ("paper", "disturbance=paper"),
    "guidance": ("none", "guidance=none"),
    "gains.definition": ("ramped", "the default start-up treatment"),
    "plant": ("lagrange", "plant=lagrange, the Euler-Lagrange model"),
}
#: the horizon of :data:`PAPER_SCENARIO` [s]
PAPER_HORIZON_S = float(PAPER_SCENARIO["sim.duration"][0])
#: the config groups of :data:`PAPER_SCENARIO`: a job that chose another option is not the paper's scenario
_SCENARIO_GROUPS = tuple(k for k in PAPER_SCENARIO if "." not in k)
#: swept keys that change the scenario (the plant, the reference, the disturbance, the start, the sensors)
_SCENARIO_PREFIXES = ("robot.", "trajectory.", "disturbance.", "guidance.", "initial.", "measurement.")


def scenario_notes(frame: pd.DataFrame) -> list[str]:
    """One line per swept value of ``frame`` that differs from :data:`PAPER_SCENARIO` ([] if none);
    the horizon is :func:`paper_comparison`'s note."""
    notes = []
    for key, (value, what) in PAPER_SCENARIO.items():
        if key == "sim.duration":
            continue
        col = f"param.{key}"
        if col in frame.columns:
            vals = sorted({str(v) for v in frame[col] if str(v) not in ("", value)})
            if vals:
                notes.append(f"{key} = {', '.join(vals)} (paper scenario: {what})")
    for col in frame.columns:
        if col.startswith("param.") and col.removeprefix("param.") not in PAPER_SCENARIO:
            key = col.removeprefix("param.")
            if key.startswith(("disturbance.", "robot.", "trajectory.", "initial.", "sim.")) and key != "sim.engine":
                vals = sorted({str(v) for v in frame[col] if str(v) != ""})
                if vals:
                    notes.append(f"{key} = {', '.join(vals)} (not the paper scenario's value)")
    return notes


def paper_comparison(jobs: Sequence[Job], frame: pd.DataFrame) -> tuple[bool, list[str]]:
    """Whether Table 1 may print the paper's published values beside ours, and its notes.

    The published columns belong to the paper's scenario: every job chose the options of
    :data:`PAPER_SCENARIO` for ``robot``, ``trajectory``, ``disturbance`` and ``guidance`` (its
    ``choices`` in metrics.json, or a swept ``param.<group>``) and no swept key changes the plant,
    reference, disturbance, start or sensors. Otherwise they are left out and a note says why. A
    horizon other than the paper scenario's 20 s gets a note either way.

    Returns
    -------
    tuple of (bool, list of str)
        ``(paper, notes)`` for :func:`write_tables`.
    """
    differs: dict[str, set[str]] = {}
    for job in jobs:
        choices = job.metrics.get("choices")
        if isinstance(choices, Mapping):
            for group in _SCENARIO_GROUPS:
                value = choices.get(group)
                if value is not None and str(value) != PAPER_SCENARIO[group][0]:
                    differs.setdefault(group, set()).add(_one_line(str(value))[:40])
    for col in frame.columns:
        key = col.removeprefix("param.")
        if not col.startswith("param.") or not (key in _SCENARIO_GROUPS or key.startswith(_SCENARIO_PREFIXES)):
            continue
        values = {str(v) for v in frame[col] if str(v) != ""}
        if key in _SCENARIO_GROUPS:
            values.discard(PAPER_SCENARIO[key][0])
        if values:
            differs.setdefault(key, set()).update(_one_line(v)[:40] for v in values)
    notes = []
    paper = not differs
    if differs:
        what = "; ".join(f"{k} = {', '.join(sorted(v, key=_natural_key))}" for k, v in sorted(differs.items()))
        notes.append(
            f"not the paper's scenario ({what}): the paper's published values are left out, they belong to "
            "its own scenario (robot=paper, trajectory=sinusoid, disturbance=paper, guidance=none)"
        )
    horizons = pd.to_numeric(frame.get("duration", pd.Series(dtype=float)), errors="coerce").dropna().unique()
    other = sorted({float(d) for d in horizons if abs(float(d) - PAPER_HORIZON_S) > 1e-9})
    if other:
        notes.append(
            "horizon t_f = "
            + ", ".join(f"{d:g} s" for d in other)
            + f", not the paper scenario's {PAPER_HORIZON_S:g} s: L² (eq. 29) averages over the horizon, so "
            + ("the published values beside ours are not like for like" if paper else "compare with 20-s runs only")
        )
    return paper, notes


def report_section(sweep: Sweep) -> Section:
    """Table 1 of the sweep's selected runs (``table1.csv|.md|.tex``) and its part of report.md:
    the published values beside ours only on the paper's scenario (:func:`paper_comparison`)."""
    frame = sweep.runs
    group_by = default_group_by(frame) if sweep.group_by is None else sweep.group_by
    table = table1(frame, group_by=group_by)
    paper, notes = paper_comparison(sweep.jobs, frame)
    files = write_tables(table, sweep.out, paper=paper, notes=notes)
    scenario = scenario_notes(frame) if paper else []
    L = ["", "## Table 1", ""]
    if treatments_swept(sweep.frame):
        L += [
            f"Rows use the default start-up treatment `{DEFAULT_DEFINITION}` only; every treatment is "
            "compared under *Start-up treatment* below.",
            "",
        ]
    if scenario:
        L += [
            "**These runs differ from the scenario beside whose numbers they are printed:** "
            + "; ".join(_md_escape(n) for n in scenario)
            + ".",
            "",
        ]
    L += [table1_markdown(table, paper=paper, notes=notes).rstrip("\n"), ""]
    L.append("Files: " + ", ".join(f"[{p.name}]({link(p, sweep.out)})" for p in files) + ".")
    return Section(markdown=block(L))


CI_LEVEL = 0.95


def t_interval(values: Sequence[float] | np.ndarray, level: float = CI_LEVEL) -> tuple[float, float]:
    """Student-t confidence interval of the mean: ``mean ± t_{(1+level)/2, n-1} s / sqrt(n)``.

    ``s`` is the sample standard deviation (ddof=1); NaNs are dropped.  Returns
    ``(nan, nan)`` for fewer than two values, ``(mean, mean)`` if they are all equal.
    """
    from scipy import stats  # lazy: only robustness reports need it

    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size < 2:
        return (math.nan, math.nan)
    mean, sd = float(v.mean()), float(v.std(ddof=1))
    half = float(stats.t.ppf(0.5 + level / 2.0, v.size - 1)) * sd / math.sqrt(v.size)
    return (mean - half, mean + half)


def _num_key(value: Any) -> tuple:
    """Numbers sort by value ('0.5' < '2' < '10'), anything else naturally, after the numbers."""
    x = _as_float(value)
    return (0, x, ()) if math.isfinite(x) else (1, 0.0, _natural_key(value))


def _md_code(text: str) -> str:
    text = _one_line(text)
    return f"`` {text} ``" if "`" in text else f"`{text}`"


def default_group_by(frame: pd.DataFrame) -> list[str]:
    """``controller`` plus every ``param.*`` column (but ``param.seed``) with more than one value."""
    keys = ["controller"]
    for col in frame.columns:
        if col.startswith("param.") and col != "param.seed" and frame[col].nunique(dropna=False) > 1:
            keys.append(col)
    return keys
