"""The one protocol of the report's sections: ``report_section(sweep) -> Section``.

Every study of the report (Table 1, the start-up treatments, the long horizon, the trade-off, the
robustness family, the sensitivity figures, the paper's figures, the Cartesian and implementation
studies, the plant check) is one function that reads a :class:`Sweep`, writes its own tables and
figures into ``sweep.out`` and returns a :class:`Section`: its part of ``report.md`` and the files
the report lists under the studies. :mod:`nhmr_exp.report.builder` is the list of them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from nhmr_exp.report.jobs import Job

__all__ = ["Recording", "Recordings", "ReportSection", "Section", "Sweep", "block", "link"]


@dataclass
class Recording:
    """What happened when a job's recording was looked at."""

    state: str  # "missing", "not read", "plotted", "error"
    note: str = ""


@dataclass(frozen=True)
class Recordings:
    """One recording per controller for the paper's figures (the builder chooses them).

    Attributes
    ----------
    runs : mapping of str to DataFrame
        Controller -> the signals of its chosen run (``time`` and the recorded columns).
    chosen : mapping of str to Job
        Controller -> the job whose recording that is.
    records : mapping of int to Recording
        Job index in ``Sweep.jobs`` -> what happened to its recording (the jobs list says it).
    """

    runs: Mapping[str, pd.DataFrame] = field(default_factory=dict)
    chosen: Mapping[str, Job] = field(default_factory=dict)
    records: Mapping[int, Recording] = field(default_factory=dict)


@dataclass(frozen=True, kw_only=True)
class Sweep:
    """What every section reads.

    Attributes
    ----------
    frame : DataFrame
        One row per simulation of every job (:func:`nhmr_exp.report.jobs.metrics_frame`).
    out : Path
        The report folder; a section writes its files here.
    jobs : sequence of Job
        The sweep's jobs, in folder order.
    formats : sequence of str
        Figure formats (checked: :func:`nhmr_exp.report.plots.check_formats`).
    root : Path or None
        The sweep folder (None: ``out``).
    selected : DataFrame or None
        The simulations Table 1 and the studies average: ``frame`` less the other start-up
        treatments when several are swept (None: ``frame``).
    treatment : str or None
        The start-up treatment ``selected`` keeps (None when it keeps every simulation).
    group_by : sequence of str, str or None
        Table 1's groups (None: :func:`nhmr_exp.report.table1.default_group_by`).
    loader : callable or None
        ``loader(path)`` reads a recording (:func:`nhmr_exp.recording.read_run`); None when no
        job has one or the reader is unavailable (``load_error`` says why).
    recordings : Recordings
        The runs the paper's figures overlay.
    """

    frame: pd.DataFrame
    out: Path
    jobs: Sequence[Job] = ()
    formats: Sequence[str] = ("png",)
    root: Path | None = None
    selected: pd.DataFrame | None = None
    treatment: str | None = None
    group_by: Sequence[str] | str | None = None
    loader: Callable[[Path], Any] | None = None
    load_error: str = ""
    recordings: Recordings = field(default_factory=Recordings)

    @property
    def runs(self) -> pd.DataFrame:
        """:attr:`selected`, or :attr:`frame` when nothing was left out."""
        return self.frame if self.selected is None else self.selected


@dataclass(frozen=True)
class Section:
    """What a section wrote.

    Attributes
    ----------
    markdown : str
        Its part of ``report.md`` ("" when the sweep does not call for it).
    files : sequence of Path
        The tables it wrote that the report lists under the studies ("Files: ...").
    figures : sequence of (str, list of Path)
        The study figures it drew (stem, files), listed under "Study figures".
    """

    markdown: str = ""
    files: Sequence[Path] = ()
    figures: Sequence[tuple[str, list[Path]]] = ()


#: A report section: reads the sweep, writes its tables and figures, returns what it wrote.
ReportSection = Callable[[Sweep], Section]


def block(lines: Sequence[str]) -> str:
    """Markdown lines as a block of whole lines (each ends with a newline): report.md is the
    concatenation of its sections' blocks."""
    return "".join(line + "\n" for line in lines)


def link(path: Path, base: Path) -> str:
    """``path`` relative to ``base`` for a Markdown link (as it is when it is not below ``base``)."""
    try:
        return path.relative_to(base).as_posix()
    except ValueError:
        return path.as_posix()
