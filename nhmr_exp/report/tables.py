"""Sweep report: Table 1 (mean ± std over seeds) and the paper's figures.

Reads a sweep folder (Hydra multirun layout, one sub-folder per job holding
``metrics.json`` and optionally ``run.mcap``) and writes, by default into
``SWEEP/report/``:

* ``table1.csv`` — machine-readable Table 1, full precision;
* ``table1.md`` — our values (mean ± std), beside the paper's published Table 1 for the
  paper's scenario (:func:`paper_comparison`; a note otherwise, and on another horizon);
* ``table1.tex`` — the same as a booktabs ``tabular`` with a ± row per group of several runs
  (needs ``\\usepackage{booktabs}`` only);
* ``fig*.png`` / ``fig*.pdf`` — the figures (see :mod:`nhmr_exp.report.plots`);
* ``report.md`` — job status, Table 1 and the figures.

Sweeps over seeds and robustness parameters (``disturbance.scale``,
``robot.mass_scale``/``inertia_scale``/``h_scale``, e.g. ``experiment=robustness``)
also get ``robustness.csv|.md`` (mean, std, median, 95 % Student-t confidence
interval of L²η1, L²η2 and peak torque, diverged fraction, per variant and
condition), ``ranking.csv|.md`` (how often the paper's ordering holds, over
seeds) and the figures ``robustness_box`` and ``l2_vs_disturbance_scale``;
sweeps over ``gains.alpha`` / ``gains.rbf.n_nodes`` get ``sensitivity_alpha`` /
``sensitivity_nodes`` (see :func:`extra_outputs`).  Other sweeps (Table 1)
are reported as before.

The code lives in :mod:`~nhmr_exp.report.table1` (Table 1, its Markdown/LaTeX and its section),
:mod:`~nhmr_exp.report.robustness` (the Monte-Carlo family), :mod:`~nhmr_exp.report.outputs`
(the other study sections), :mod:`~nhmr_exp.report.paper_figures` and
:mod:`~nhmr_exp.report.builder` (:func:`build_report`, the list of sections of
:mod:`~nhmr_exp.report.section`'s protocol); this module gathers their public names in one import. The CLI calls :func:`build_report`.
"""

from nhmr_exp.report.builder import build_report
from nhmr_exp.report.common import CONTROLLER_LABELS, NotASweep, ReportIOError, controller_label, controller_sort_key
from nhmr_exp.report.jobs import Job, find_jobs, metrics_frame
from nhmr_exp.report.outputs import definitions_markdown, long_horizon_markdown
from nhmr_exp.report.robustness import (
    PAPER_RANKING,
    ROBUST_QUANTITIES,
    ROBUSTNESS_PARAMS,
    SENSITIVITY_PARAMS,
    extra_outputs,
    param_summary,
    ranking_markdown,
    ranking_table,
    robustness_markdown,
    robustness_table,
    write_robustness,
)
from nhmr_exp.report.table1 import (
    CI_LEVEL,
    PAPER_HORIZON_S,
    PAPER_SCENARIO,
    PAPER_TABLE1,
    _fmt_std,
    paper_comparison,
    scenario_notes,
    t_interval,
    table1,
    table1_latex,
    table1_markdown,
    write_tables,
)

__all__ = [
    "CI_LEVEL",
    "CONTROLLER_LABELS",
    "PAPER_HORIZON_S",
    "PAPER_RANKING",
    "PAPER_SCENARIO",
    "PAPER_TABLE1",
    "ROBUSTNESS_PARAMS",
    "ROBUST_QUANTITIES",
    "SENSITIVITY_PARAMS",
    "Job",
    "NotASweep",
    "ReportIOError",
    "_fmt_std",
    "build_report",
    "controller_label",
    "controller_sort_key",
    "definitions_markdown",
    "extra_outputs",
    "find_jobs",
    "long_horizon_markdown",
    "metrics_frame",
    "paper_comparison",
    "param_summary",
    "ranking_markdown",
    "ranking_table",
    "robustness_markdown",
    "robustness_table",
    "scenario_notes",
    "t_interval",
    "table1",
    "table1_latex",
    "table1_markdown",
    "write_robustness",
    "write_tables",
]
