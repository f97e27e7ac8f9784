"""The paper's figures in the report: one recording per controller chosen from the sweep's jobs
(:func:`choose_recordings`), the figures of :data:`nhmr_exp.report.plots.FIGURES` drawn from them
per reduction, and their part of report.md (:func:`report_section`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from nhmr_exp.report.common import as_float as _as_float
from nhmr_exp.report.common import controller_label, controller_sort_key, safe_name
from nhmr_exp.report.common import mkdir as _mkdir
from nhmr_exp.report.common import one_line as _one_line
from nhmr_exp.report.jobs import Job, signals_frame, signals_of
from nhmr_exp.report.section import Recording, Recordings, Section, Sweep, block, link
from nhmr_exp.report.table1 import _md_code, _md_escape

__all__ = ["choose_recordings", "rel", "report_section"]


def _status_rank(job: Job) -> int:
    return {"completed": 0, "diverged": 1}.get(job.status, 2)


def _missing_note(job: Job) -> str:
    """Why a job has no recording to plot (the job's own reason is on its line already)."""
    if job.batched:
        return "batched job: no single run.mcap"
    if job.status in ("failed", "interrupted", "incomplete", "unknown"):
        return "no run.mcap (the job did not complete)"
    return "no run.mcap (logging off?)"


def choose_recordings(
    jobs: Sequence[Job],
    loader: Callable[[Path], Any] | None,
    load_error: str,
    eligible: Callable[[Job], bool] = lambda job: True,
) -> Recordings:
    """One recording per controller: the first completed eligible job whose recording
    loads, failing that any eligible job whose recording loads."""
    records: dict[int, Recording] = {}
    for i, job in enumerate(jobs):
        if job.batched or not (job.path / "run.mcap").is_file():
            records[i] = Recording("missing", _missing_note(job))
        else:
            records[i] = Recording("not read")
    runs: dict[str, pd.DataFrame] = {}
    chosen: dict[str, Job] = {}
    controllers = sorted({j.controller for j in jobs}, key=controller_sort_key)
    for ctrl in controllers:
        candidates = sorted(
            (i for i, j in enumerate(jobs) if j.controller == ctrl and eligible(j)),
            key=lambda i: _status_rank(jobs[i]),
        )
        for i in candidates:
            job, rec = jobs[i], records[i]
            if rec.state != "not read":
                continue
            if loader is None:
                rec.state, rec.note = "error", load_error
                continue
            path = job.path / "run.mcap"
            try:
                run = loader(path)
                frame = signals_frame(signals_of(run), _as_float(job.metrics.get("t_end")))
            except FileNotFoundError:
                rec.state, rec.note = "missing", _missing_note(job)
                continue
            except Exception as err:  # noqa: BLE001 - a bad recording must not stop the report
                rec.state, rec.note = "error", f"unreadable run.mcap: {type(err).__name__}: {_one_line(err)}"
                continue
            if len(frame) == 0:
                rec.state, rec.note = "error", "run.mcap holds no samples"
                continue
            note = "plotted"
            if not getattr(run, "complete", True):
                extra = _one_line(getattr(run, "note", "") or "")
                note += " (recording incomplete" + (f": {extra}" if extra else "") + ")"
            rec.state, rec.note = "plotted", note
            runs[ctrl] = frame
            chosen[ctrl] = job
            break
    return Recordings(runs=runs, chosen=chosen, records=records)


def rel(job: Job, root: Path) -> str:
    """The job's folder relative to the sweep folder ``root`` (``.`` for the sweep folder itself)."""
    try:
        text = job.path.relative_to(root).as_posix()
    except ValueError:
        text = job.path.as_posix()
    return text or "."


def report_section(sweep: Sweep) -> Section:
    """Draw the figures of :data:`~nhmr_exp.report.plots.FIGURES` from ``sweep.recordings`` (one
    set per reduction: a folder ``figures_<reduction>`` each when the runs use several) and link
    them, or say that no job has a readable recording."""
    runs, chosen = sweep.recordings.runs, sweep.recordings.chosen
    out, formats, jobs = sweep.out, sweep.formats, sweep.jobs
    root = sweep.root if sweep.root is not None else out
    # Figures, one set per reduction (normally all runs share one); a folder name from job
    # data is used only if it is a safe name
    by_reduction: dict[str, list[str]] = {}
    for ctrl in runs:
        by_reduction.setdefault(chosen[ctrl].reduction, []).append(ctrl)
    figure_sets: list[tuple[str, Path, list[Path]]] = []
    if runs:
        from nhmr_exp.report import plots  # lazy: matplotlib

        for k, (red, ctrls) in enumerate(by_reduction.items()):
            name = safe_name(red)
            fig_dir = out if len(by_reduction) == 1 else out / (f"figures_{name}" if name else f"figures_{k}")
            _mkdir(fig_dir)
            diverged = [c for c in ctrls if chosen[c].status == "diverged"]
            files = plots.make_figures(
                {c: runs[c] for c in ctrls}, fig_dir, reduction=red, formats=formats, diverged=diverged
            )
            figure_sets.append((red, fig_dir, files))

    L = ["", "## Figures", ""]
    if not runs:
        L.append("No figures: no job has a readable recording (run.mcap).")
    else:
        from nhmr_exp.report.plots import FIGURES

        shown = ", ".join(
            f"{_md_escape(controller_label(c))} ← {_md_code(rel(chosen[c], root))} ({chosen[c].status})"
            for c in sorted(runs, key=controller_sort_key)
        )
        L.append(f"Runs plotted: {shown}.")
        missing = sorted({j.controller for j in jobs} - set(runs), key=controller_sort_key)
        if missing:
            L.append("")
            L.append(
                "Not plotted (no readable recording): "
                + ", ".join(_md_escape(controller_label(c)) for c in missing)
                + "."
            )
        for red, fig_dir, files in figure_sets:
            if len(figure_sets) > 1:
                L += ["", f"### Reduction {_md_code(red)}"]
            existing = {p.name for p in files if p.is_file()}
            for k, (stem, caption) in enumerate(FIGURES.items(), start=1):
                names = [n for n in sorted(existing) if Path(n).stem == stem]
                if not names:
                    continue
                L.append("")
                png = [n for n in names if n.endswith(".png")]
                others = [n for n in names if not n.endswith(".png")]
                if png:
                    L.append(f"![fig{k}]({link(fig_dir / png[0], out)})")
                    L.append("")
                links = " ".join(f"[{Path(n).suffix.lstrip('.').upper()}]({link(fig_dir / n, out)})" for n in others)
                L.append(f"*Figure {k}: {caption}*" + (f" ({links})" if links else ""))
    return Section(markdown=block(L))
