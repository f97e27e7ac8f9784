"""The report builder: a sweep folder to ``report/`` (tables, figures, ``report.md``).

``report.md`` is the sweep's header and jobs list followed by :data:`SECTIONS`, each a
:data:`~nhmr_exp.report.section.ReportSection` that writes its own tables and figures; the study
sections' files and figures are listed once, under the last of them.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from nhmr_exp.report import cartesian, outputs, paper_figures, plant_check, robustness, table1
from nhmr_exp.report.common import CONTROLLER_LABELS, STATUSES, controller_label
from nhmr_exp.report.common import mkdir as _mkdir
from nhmr_exp.report.common import one_line as _one_line
from nhmr_exp.report.common import write_text as _write_text
from nhmr_exp.report.jobs import Job, find_jobs, metrics_frame
from nhmr_exp.report.paper_figures import rel
from nhmr_exp.report.section import ReportSection, Section, Sweep, block, link
from nhmr_exp.report.studies import DEFAULT_DEFINITION, treatments_swept
from nhmr_exp.report.table1 import _md_code, _md_escape

__all__ = ["SECTIONS", "STUDY_LISTING", "build_report"]

#: The sections of report.md after the jobs list, in their order: (name, section).
SECTIONS: tuple[tuple[str, ReportSection], ...] = (
    ("table1", table1.report_section),
    ("definitions", outputs.definitions_section),
    ("long_horizon", outputs.long_horizon_section),
    ("tradeoff", outputs.tradeoff_section),
    ("robustness", robustness.report_section),
    ("sensitivity", robustness.sensitivity_section),
    ("figures", paper_figures.report_section),
    ("cartesian", cartesian.report_section),
    ("plant_check", plant_check.report_section),
)
#: The order in which the files and figures of the study sections are listed (once, after the
#: last section that wrote any); a section not named here is listed after these.
STUDY_LISTING = ("robustness", "sensitivity", "definitions", "tradeoff", "long_horizon")


def build_report(
    sweep_dir: str | os.PathLike,
    out_dir: str | os.PathLike | None = None,
    *,
    loader: Callable[[Path], Any] | None = None,
    formats: Sequence[str] = ("png", "pdf"),
    group_by: Sequence[str] | str | None = None,
) -> Path:
    """Write Table 1, the figures and ``report.md`` for a sweep; return report.md's path.

    ``out_dir`` defaults to ``sweep_dir/report``.  ``loader(path)`` reads a
    ``run.mcap`` into an object with ``.signals()`` (and optionally
    ``.complete``/``.note``); it defaults to :func:`nhmr_exp.recording.read_run`.
    Figures overlay one run per controller: the first completed run with a
    readable recording, or failing that any run (a diverged run is plotted up
    to its end time).  Jobs without a recording are listed as such.

    ``group_by=None`` groups the table rows by controller and by every swept
    parameter that varies across the jobs, except ``seed`` (seeds are
    aggregated into mean +- std).
    """
    root = Path(sweep_dir)
    jobs = find_jobs(root)
    out = Path(out_dir) if out_dir is not None else root / "report"
    _mkdir(out)
    frame = metrics_frame(jobs)
    # Table 1, the studies and the figures use the default start-up treatment when several are
    # swept (the definitions section compares them all)
    selected, treatment = None, None
    if treatments_swept(frame) and (frame["param.gains.definition"] == DEFAULT_DEFINITION).any():
        treatment = DEFAULT_DEFINITION
        selected = frame[frame["param.gains.definition"] == treatment]

    def eligible(job: Job) -> bool:
        if treatment is None:
            return True
        params = job.metrics.get("sweep_params")
        return isinstance(params, Mapping) and str(params.get("gains.definition")) == treatment

    load_error = ""
    # run.mcap of a job, run-<index>.mcap of a batch's simulations (the long-horizon figures read those)
    if loader is None and any((j.path / "run.mcap").is_file() or any(j.path.glob("run-*.mcap")) for j in jobs):
        try:
            from nhmr_exp.recording import read_run as loader  # lazy: needs mcap
        except ImportError as err:
            loader = None
            load_error = f"recording reader unavailable ({_one_line(err)})"
    sweep = Sweep(
        frame=frame,
        out=out,
        jobs=jobs,
        formats=formats,
        root=root,
        selected=selected,
        treatment=treatment,
        group_by=group_by,
        loader=loader,
        load_error=load_error,
        recordings=paper_figures.choose_recordings(jobs, loader, load_error, eligible),
    )
    written = [(name, section(sweep)) for name, section in SECTIONS]
    return _write_text(out / "report.md", _header(sweep) + _assemble(written, out))


def _assemble(written: Sequence[tuple[str, Section]], out: Path) -> str:
    """The sections' Markdown in order, and the study sections' files and figures listed once,
    after the last section that wrote any (in the order of :data:`STUDY_LISTING`)."""
    listed = [i for i, (_, s) in enumerate(written) if s.files or s.figures]
    rank = {name: k for k, name in enumerate(STUDY_LISTING)}
    ordered = [s for _, s in sorted(written, key=lambda ns: rank.get(ns[0], len(rank)))]
    text = ""
    for i, (_, section) in enumerate(written):
        text += section.markdown
        if listed and i == listed[-1]:
            text += _listing(ordered, out)
    return text


def _listing(sections: Sequence[Section], out: Path) -> str:
    """The "Files:" line of the study sections' tables and their "Study figures"."""
    files = [p for s in sections for p in s.files]
    figures = [f for s in sections for f in s.figures]
    L: list[str] = []
    if files:
        L += ["", "Files: " + ", ".join(f"[{p.name}]({link(p, out)})" for p in files) + "."]
    if figures:
        from nhmr_exp.report.study_plots import STUDY_FIGURES  # lazy: matplotlib

        L += ["", "## Study figures"]
        for stem, paths in figures:
            names = sorted(p.name for p in paths if p.is_file())
            png = [n for n in names if n.endswith(".png")]
            others = [n for n in names if not n.endswith(".png")]
            L.append("")
            if png:
                L += [f"![{stem}]({link(out / png[0], out)})", ""]
            links = " ".join(f"[{Path(n).suffix.lstrip('.').upper()}]({link(out / n, out)})" for n in others)
            L.append(f"*{stem}: {STUDY_FIGURES.get(stem, '')}*" + (f" ({links})" if links else ""))
    return block(L)


def _header(sweep: Sweep) -> str:
    """The title, what the report holds, and one line per job (its status, reason, recording)."""
    root = sweep.root if sweep.root is not None else sweep.out
    counts: dict[str, int] = {}
    for j in sweep.jobs:
        counts[j.status] = counts.get(j.status, 0) + 1
    order = [s for s in STATUSES if s in counts] + sorted(s for s in counts if s not in STATUSES)
    summary = ", ".join(f"{counts[s]} {s}" for s in order)

    L: list[str] = [
        "# Sweep report: RBF fractional-order sliding mode control of a nonholonomic wheeled robot",
        "",
        f"Sweep folder: {_md_code(str(root))} — {len(sweep.jobs)} job{'s' if len(sweep.jobs) != 1 else ''} ({summary}).",
        "",
        "This report reproduces Table 1 of the paper (L² norm of the position tracking error, eq. 29) "
        "next to the published values, and its figures of tracking errors, reference tracking, "
        "the x–y path and the wheel torques, overlaying one run per controller. "
        "Means are taken over the completed runs only; diverged and failed runs are counted and listed below.",
        "",
        "## Jobs",
        "",
    ]
    for i, job in enumerate(sweep.jobs):
        rec = sweep.recordings.records[i]
        line = f"- {_md_code(rel(job, root))} — {_md_escape(controller_label(job.controller))}"
        if job.controller in CONTROLLER_LABELS:
            line += f" ({_md_code(job.controller)})"
        params = job.metrics.get("sweep_params") or {}
        if isinstance(params, Mapping) and params:
            line += ", " + ", ".join(f"{k}={v}" for k, v in params.items())
        line += f": **{_md_escape(job.status)}**"
        reason = job.reason
        if reason:
            line += f" — {_md_escape(reason)}"
        if job.batched:
            batch = job.metrics.get("batch")
            batch = batch if isinstance(batch, Mapping) else {}
            by_status = batch.get("counts")
            by_status = by_status if isinstance(by_status, Mapping) else {}
            line += f"; batch of {len(job.runs or ())} simulations"
            if by_status:
                line += (
                    " (" + ", ".join(f"{_md_escape(str(v))} {_md_escape(str(k))}" for k, v in by_status.items()) + ")"
                )
        for note in job.notes:
            line += f"; {_md_escape(note)}"
        if rec.state == "missing":
            line += f"; {rec.note} — no figures from this job"
        elif rec.state == "error":
            line += f"; {_md_escape(rec.note)} — no figures from this job"
        elif rec.state == "plotted":
            line += f"; recording {_md_escape(rec.note)}"
        L.append(line)

    return block(L)
