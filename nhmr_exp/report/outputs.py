"""The report's study sections: the paper-scenario check, the start-up treatment (definitions),
trade-off and long-horizon tables and figures, and the robustness studies' outputs."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from nhmr_exp.report.common import as_float as _as_float
from nhmr_exp.report.common import (
    controller_label,
)
from nhmr_exp.report.common import natural_key as _natural_key
from nhmr_exp.report.common import one_line as _one_line
from nhmr_exp.report.common import write_text as _write_text
from nhmr_exp.report.jobs import Job
from nhmr_exp.report.quantities import QUANTITIES
from nhmr_exp.report.robustness import (
    ROBUST_QUANTITIES,
    SENSITIVITY_PARAMS,
    _robust_runs,
    extra_outputs,
    fixed_params_text,
    param_summary,
    write_robustness,
)
from nhmr_exp.report.table1 import _NO_RESULT_DIVERGED, _fmt, _md_escape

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


def _write_definitions(table: pd.DataFrame, out: Path, sentence: str) -> list[Path]:
    md = "# Start-up treatment of the GL derivatives (gains.definition)\n\n" + definitions_markdown(table)
    if sentence:
        md += "\n" + sentence + "\n"
    return [
        _write_text(out / "definitions.csv", table.to_csv(index=False, lineterminator="\n")),
        _write_text(out / "definitions.md", md),
    ]


def _quantity_cells(row: Mapping[str, Any]) -> list[str]:
    cells = []
    for q in QUANTITIES:
        x = float(row.get(q, math.nan))
        text = _fmt(x) if math.isfinite(x) else (_NO_RESULT_DIVERGED if int(row.get("n_diverged", 0)) else "—")
        if int(row.get(f"{q}_nonfinite", 0)):
            text += f" ({int(row[f'{q}_nonfinite'])} non-finite)"
        cells.append(text)
    return cells


_QUANTITY_HEADER = [q.heading() for q in QUANTITIES.values()]


def definitions_markdown(table: pd.DataFrame) -> str:
    """The start-up treatment table as Markdown (treatment, controller, runs, five quantities)."""
    header = ["Treatment", "Controller", "Runs", *_QUANTITY_HEADER]
    lines = [
        "| " + " | ".join(header) + " |",
        "| " + " | ".join([":--", ":--", "--:"] + ["--:"] * len(QUANTITIES)) + " |",
    ]
    for row in table.to_dict("records"):
        lines.append(
            "| "
            + " | ".join(
                [
                    f"`{_md_escape(row['definition'])}`",
                    _md_escape(controller_label(row["controller"])),
                    f"{row['n']}/{row['n_runs']}",
                    *_quantity_cells(row),
                ]
            )
            + " |"
        )
    return "\n".join(lines) + (
        "\n\n`ramped` (ours, the default): GL of the error times a smooth fade-in; `caputo`: GL of the error "
        "less its Taylor start terms; `gl`: the paper's plain Grünwald–Letnikov derivative. Means over the "
        "completed runs; peak |τ| is the largest wheel torque, energy ∫‖τ‖² dt, chattering the total variation "
        "of τ per second (mean of both wheels).\n"
    )


def _tradeoff_outputs(frame: pd.DataFrame, out: Path, formats: Sequence[str], studies: _Studies) -> None:
    from nhmr_exp.report import studies as study_tables

    table = study_tables.tradeoff_table(frame)
    if table is None:
        return
    studies.tradeoff = table
    studies.table_files = [
        *studies.table_files,
        _write_text(out / "tradeoff.csv", table.to_csv(index=False, lineterminator="\n")),
    ]
    from nhmr_exp.report import study_plots

    studies.figures = [*studies.figures, ("tradeoff", study_plots.tradeoff_figure(table, out, formats=formats))]


def _long_horizon_outputs(
    frame: pd.DataFrame,
    jobs: Sequence[Job],
    loader,
    out: Path,
    formats: Sequence[str],
    studies: _Studies,
    max_runs: int = 24,
) -> None:
    from nhmr_exp.report import studies as study_tables
    from nhmr_exp.report import study_plots

    table = study_tables.long_horizon_table(frame)
    # the recordings: run.mcap of a single job, run-<index>.mcap of each simulation of a batch
    runs: dict[str, pd.DataFrame] = {}
    windows: dict[str, pd.DataFrame] = {}
    diverged: dict[str, float] = {}
    keep = ["time", "eta1", "eta2", "tau_right", "tau_left", "w_hat_norm", "mu_hat"]
    for job in jobs:
        if loader is None:
            break
        params = job.metrics.get("sweep_params")
        base = dict(params) if isinstance(params, Mapping) else {}
        entries: list[tuple[Path, dict, Any, Any]] = [
            (job.path / "run.mcap", base, job.status, job.metrics.get("t_end"))
        ]
        if job.batched:
            entries = [
                (job.path / str(r["mcap"]), {**base, **(r.get("params") or {})}, r.get("status"), r.get("t_end"))
                for r in (job.runs or ())
                if isinstance(r, Mapping) and isinstance(r.get("mcap"), str)
            ]
        for path, run_params, status, t_end in entries:
            if len(runs) >= max_runs or not path.is_file():
                continue
            ad = str(run_params.get("gains.adaptation", ""))
            label = job.controller + (f" [{ad}]" if ad else "")
            if label in runs:
                continue
            try:
                sig = _signals_frame(_signals_of(loader(path)), _as_float(t_end))
            except Exception:  # noqa: BLE001 - a bad recording is listed on the job's line; skip it here
                continue
            windows[label] = study_tables.window_stats(sig).assign(controller=job.controller, adaptation=ad)
            # the figures need no more than ~10 samples per second of an hour
            step = max(1, len(sig) // 40000)
            runs[label] = sig[[c for c in keep if c in sig.columns]].iloc[::step].reset_index(drop=True)
            if status == "diverged":
                diverged[label] = _as_float(t_end)
    flags = {lab: study_tables.still_adapting(w) for lab, w in windows.items()}
    table["still_adapting"] = [
        flags.get(c + (f" [{a}]" if a else ""), None) if str(s) == "completed" else None
        for c, a, s in zip(table["controller"], table["adaptation"], table["status"])
    ]
    studies.long_horizon = table
    md = "# Long horizon\n\n" + long_horizon_markdown(table)
    files = [
        _write_text(out / "long_horizon.csv", table.to_csv(index=False, lineterminator="\n")),
        _write_text(out / "long_horizon.md", md),
    ]
    if windows:
        win = pd.concat(list(windows.values()), ignore_index=True)
        cols = ["controller", "adaptation", "t_start", "t_end", *study_tables.WINDOW_COLUMNS]
        files.append(_write_text(out / "long_horizon_windows.csv", win[cols].to_csv(index=False, lineterminator="\n")))
    studies.table_files = [*studies.table_files, *files]
    if runs:
        figs = study_plots.long_horizon_figures(runs, out, diverged=diverged, windows=windows, formats=formats)
        by_stem: dict[str, list[Path]] = {}
        for p in figs:
            by_stem.setdefault(p.stem, []).append(p)
        studies.figures = [*studies.figures, *by_stem.items()]


def long_horizon_markdown(table: pd.DataFrame) -> str:
    """The long-horizon table as Markdown: a diverged law is a result, so its status and time lead;
    a completed run whose adaptive states still grow over its last window is marked so."""
    header = ["Controller", "Adaptation", "Status", "Diverged at [s]", *_QUANTITY_HEADER]
    lines = [
        "| " + " | ".join(header) + " |",
        "| " + " | ".join([":--", ":--", ":--"] + ["--:"] * (1 + len(QUANTITIES))) + " |",
    ]
    for row in table.to_dict("records"):
        t_div = float(row["t_diverged"])
        status = str(row["status"])
        if "diverged" in status:
            status_cell = f"**{_md_escape(status)}**"
        elif row.get("still_adapting") is True:
            status_cell = f"{_md_escape(status)}, **still adapting**"
        else:
            status_cell = _md_escape(status)
        lines.append(
            "| "
            + " | ".join(
                [
                    _md_escape(controller_label(row["controller"])),
                    f"`{_md_escape(row['adaptation'])}`" if row["adaptation"] else "—",
                    status_cell,
                    f"{t_div:.4g}" if math.isfinite(t_div) else "—",
                    *_quantity_cells({**row, "n_diverged": 0}),
                ]
            )
            + " |"
        )
    return "\n".join(lines) + (
        "\n\nL², energy and chattering are over the whole horizon of the completed runs; a diverged run "
        "(|sin θ| or |τ| past its limit) has none and is shown by its divergence time. **Still adapting**: "
        "max ‖Ŵ‖ or max μ̂ over the last 300 s window exceeds 1.1× their max over the earlier windows of the "
        "second half (long_horizon_windows.csv has every window). Under `paper` (eqs. 19–20 as printed) Ŵ and φ̂ "
        "only integrate and δ → 0, so they grow without bound.\n"
    )


@dataclass
class _Studies:
    """Robustness tables and study figures written for this sweep (empty for a Table-1 sweep)."""

    robustness: pd.DataFrame | None = None
    ranking: pd.DataFrame | None = None
    table_files: Sequence[Path] = ()
    figures: Sequence[tuple[str, list[Path]]] = ()  # (stem, files)
    fixed: str = ""  # the overrides shared by every job, and the seeds
    definitions: pd.DataFrame | None = None
    definitions_sentence: str = ""
    tradeoff: pd.DataFrame | None = None
    long_horizon: pd.DataFrame | None = None
    scenario: Sequence[str] = ()
    paper: bool = True  # Table 1 prints the paper's published values (paper_comparison)
    table_notes: Sequence[str] = ()


def _study_outputs(frame: pd.DataFrame, out: Path, formats: Sequence[str]) -> _Studies:
    """Write the robustness tables and the study figures the sweep calls for (:func:`extra_outputs`)."""
    what = extra_outputs(frame)
    studies = _Studies()
    if not what["robustness"] and not what["figures"]:
        return studies
    from nhmr_exp.report import study_plots  # lazy: matplotlib

    figures: list[tuple[str, list[Path]]] = []
    if what["robustness"]:
        studies.robustness, studies.ranking, studies.table_files = write_robustness(frame, out)
        studies.fixed = fixed_params_text(frame)
        box_runs = _robust_runs(frame)
        if len(box_runs):
            figures.append(("robustness_box", study_plots.box_figure(box_runs, out, formats=formats)))
    for param, stem in what["figures"].items():
        summary = param_summary(frame, param)
        if summary[[f"{q}_mean" for q in ROBUST_QUANTITIES]].notna().any().any():
            _, xlabel, logx = SENSITIVITY_PARAMS[param]
            figures.append(
                (stem, study_plots.param_figure(summary, out, stem=stem, xlabel=xlabel, logx=logx, formats=formats))
            )
    studies.figures = figures
    return studies


@dataclass
class _Recording:
    """What happened when a job's recording was looked at."""

    state: str  # "missing", "not read", "plotted", "error"
    note: str = ""


def _signals_frame(signals: Mapping[str, Any], t_end: float) -> pd.DataFrame:
    """Flat signal arrays → DataFrame (columns of the time's length), cut at ``t_end``."""
    arrays = {str(k): np.asarray(v).reshape(-1) for k, v in signals.items() if np.ndim(v) <= 1}
    if "time" not in arrays:
        raise ValueError("recording has no 'time' signal")
    n = arrays["time"].size
    frame = pd.DataFrame({k: v for k, v in arrays.items() if v.size == n})
    if math.isfinite(t_end):
        time = pd.to_numeric(frame["time"], errors="coerce")
        frame = frame[~(time > t_end + 1e-9 * max(1.0, abs(t_end)))].reset_index(drop=True)
    return frame


def _signals_of(run: Any) -> Mapping[str, Any]:
    signals = run.signals
    return signals() if callable(signals) else signals
