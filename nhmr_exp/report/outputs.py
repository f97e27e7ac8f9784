"""The report's sections of the studies beyond Table 1 that share its runs: the start-up
treatments (definitions), the long horizon and the trade-off (their tables: :mod:`.studies`; their
figures: :mod:`.study_plots`). Each is a :data:`~nhmr_exp.report.section.ReportSection`."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from nhmr_exp.report import studies as study_tables
from nhmr_exp.report.common import as_float as _as_float
from nhmr_exp.report.common import controller_label, controller_sort_key
from nhmr_exp.report.common import write_text as _write_text
from nhmr_exp.report.jobs import signals_frame, signals_of
from nhmr_exp.report.quantities import QUANTITIES
from nhmr_exp.report.section import Section, Sweep, block
from nhmr_exp.report.table1 import _NO_RESULT_DIVERGED, _fmt, _md_escape

__all__ = [
    "definitions_markdown",
    "definitions_section",
    "long_horizon_markdown",
    "long_horizon_section",
    "tradeoff_section",
]


def definitions_section(sweep: Sweep) -> Section:
    """Every start-up treatment of a sweep that compares them (``definitions.csv|.md``), over all
    its runs; nothing otherwise."""
    table = study_tables.definitions_table(sweep.frame)
    if table is None:
        return Section()
    sentence = study_tables.definitions_sentence(table)
    files = _write_definitions(table, sweep.out, sentence)
    L = ["", "## Start-up treatment (gains.definition)", ""]
    if sentence:
        L += [_md_escape(sentence).replace("\\|", "|"), ""]
    L.append(definitions_markdown(table).rstrip("\n"))
    return Section(markdown=block(L), files=files)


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


def tradeoff_section(sweep: Sweep) -> Section:
    """L² against control energy and chattering (``tradeoff.csv`` and its figure), for two
    points or more; nothing otherwise."""
    table = study_tables.tradeoff_table(sweep.runs)
    if table is None:
        return Section()
    from nhmr_exp.report import study_plots  # lazy: matplotlib

    files = [_write_text(sweep.out / "tradeoff.csv", table.to_csv(index=False, lineterminator="\n"))]
    figures = [("tradeoff", study_plots.tradeoff_figure(table, sweep.out, formats=sweep.formats))]
    dom = table[table["dominated"]]
    L = ["", "## Trade-off", ""]
    L.append(
        "Dominated on L² η1, L² η2, energy and chattering together: "
        + (
            ", ".join(
                _md_escape(controller_label(r["controller"]) + (f" [{r['adaptation']}]" if r["adaptation"] else ""))
                for r in dom.to_dict("records")
            )
            if len(dom)
            else "none"
        )
        + " (see tradeoff.csv and the trade-off figure)."
    )
    return Section(markdown=block(L), files=files, figures=figures)


def long_horizon_section(sweep: Sweep, *, max_runs: int = 24) -> Section:
    """Status, divergence time and the quantities over a long horizon per controller and
    adaptation law (``long_horizon.csv|.md``, ``long_horizon_windows.csv``), and the adaptive
    states over time from up to ``max_runs`` recordings; nothing unless
    :func:`~nhmr_exp.report.studies.is_long_horizon`."""
    if not study_tables.is_long_horizon(sweep.runs):
        return Section()
    from nhmr_exp.report import study_plots  # lazy: matplotlib

    jobs, loader, out, formats = sweep.jobs, sweep.loader, sweep.out, sweep.formats
    table = study_tables.long_horizon_table(sweep.runs)
    # the recordings: run.mcap of a single job, run-<index>.mcap of each simulation of a batch
    runs: dict[str, pd.DataFrame] = {}
    windows: dict[str, pd.DataFrame] = {}
    diverged: dict[str, float] = {}
    settling: dict[str, dict] = {}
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
                sig = signals_frame(signals_of(loader(path)), _as_float(t_end))
            except Exception:  # noqa: BLE001 - a bad recording is listed on the job's line; skip it here
                continue
            windows[label] = study_tables.window_stats(sig).assign(controller=job.controller, adaptation=ad)
            if status == "completed":
                settling[label] = {
                    "controller": job.controller,
                    "adaptation": ad,
                    **study_tables.settling_ratios(sig, _as_float(t_end)),
                }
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
    md = "# Long horizon\n\n" + long_horizon_markdown(table)
    files = [
        _write_text(out / "long_horizon.csv", table.to_csv(index=False, lineterminator="\n")),
        _write_text(out / "long_horizon.md", md),
    ]
    if windows:
        win = pd.concat(list(windows.values()), ignore_index=True)
        cols = ["controller", "adaptation", "t_start", "t_end", *study_tables.WINDOW_COLUMNS]
        files.append(_write_text(out / "long_horizon_windows.csv", win[cols].to_csv(index=False, lineterminator="\n")))
    if settling:
        st = pd.DataFrame(list(settling.values()))
        st = st.iloc[sorted(range(len(st)), key=lambda i: controller_sort_key(st["controller"].iloc[i]))]
        files.append(_write_text(out / "long_horizon_settling.csv", st.to_csv(index=False, lineterminator="\n")))
        files.append(_write_text(out / "long_horizon_settling.md", "# Settling\n\n" + settling_markdown(st)))
    by_stem: dict[str, list[Path]] = {}
    if runs:
        figs = study_plots.long_horizon_figures(runs, out, diverged=diverged, windows=windows, formats=formats)
        for p in figs:
            by_stem.setdefault(p.stem, []).append(p)
    L = ["", "## Long horizon", "", long_horizon_markdown(table).rstrip("\n")]
    return Section(markdown=block(L), files=files, figures=list(by_stem.items()))


def settling_markdown(table: pd.DataFrame) -> str:
    """Per completed recorded run: each ratio of :data:`~nhmr_exp.report.studies.SETTLING` and its target."""
    settling = study_tables.SETTLING
    lines = [
        "| Controller | Adaptation | " + " | ".join(f"{st.label} (≤ {st.target:g})" for st in settling.values()) + " |",
        "| :-- | :-- | " + " | ".join("--:" for _ in settling) + " |",
    ]
    for row in table.to_dict("records"):
        cells = [f"{row[k]:.3f}" if math.isfinite(row[k]) else "—" for k in settling]
        ad = f"`{_md_escape(row['adaptation'])}`" if row["adaptation"] else "—"
        lines.append(f"| {_md_escape(controller_label(row['controller']))} | {ad} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + (
        "\n\nFrom each completed run's recording: the quantity over the late window divided by the same "
        "over the reference window (an hour: RMS η1 and peak |τ| over 3300–3600 s against 100–400 s, max "
        "‖Ŵ‖ and max μ̂ over 2700–3600 s against 900–2700 s); a bounded law that has settled is below "
        "every target.\n"
    )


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
