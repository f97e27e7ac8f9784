"""nhmr_exp.report.table1, Table 1's formats: spreads kept in the .tex, digits consistent in the .md, the paper's published
columns only for the paper's scenario, a note on another horizon, and table1.tex compiled by
pdflatex into one column of a two-column page without an overfull box."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest
from fake_runs import frame_of, job_record, run_metrics

from nhmr_exp.report.jobs import Job
from nhmr_exp.report.tables import (
    _fmt_std,
    paper_comparison,
    table1,
    table1_latex,
    table1_markdown,
    write_tables,
)

CONTROLLERS = ("smc_rbf", "fosmc_rbf_nochi", "fosmc_rbf", "smc", "ctc_pd")


def _frame(n_seeds: int = 2, duration: float = 20.0, **params: str) -> pd.DataFrame:
    """Completed runs of every controller, ``n_seeds`` each, with values of today's magnitudes
    (Table 1 of the README and the plain-GL start-up's 5928 N m peak and 1.0e4 N m/s chattering)."""
    records = []
    for k, ctrl in enumerate(CONTROLLERS):
        for seed in range(n_seeds):
            eps = 1.0 + 0.005 * seed
            metrics = run_metrics(
                (0.01621 * eps * (k + 1), 0.006191 * eps),
                peak=5928.0 * eps if ctrl == "fosmc_rbf" else 0.862 * eps,
                peak_left=1.5,
                energy=2.49 * eps,
                chattering=(1.0e4 * eps if ctrl == "fosmc_rbf" else 1.3, 1.3),
            )
            records.append(job_record(ctrl, metrics, seed=seed, duration=duration, sweep_params=params))
    return frame_of(records)


def _job(tmp_path: Path, **choices: str) -> Job:
    return Job(path=tmp_path, metrics={"status": "completed", "choices": choices})


PAPER_CHOICES = {"robot": "paper", "trajectory": "sinusoid", "disturbance": "paper", "guidance": "none"}


# -- digits ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "mean, std, text",
    [
        (0.01621, 8.1e-05, "0.00008"),  # not 8.1e-05
        (2.49, 0.0, "0.000"),  # not 0.0: the mean's last digit
        (234.4, 1.27, "1.3"),
        (12345.6, 123.0, "0.012e+04"),  # in the mean's power of ten
    ],
)
def test_a_spread_has_the_digits_of_its_mean(mean, std, text):
    assert _fmt_std(std, mean) == text


def test_markdown_spreads_have_their_means_decimals_and_no_exponent_of_their_own():
    md = table1_markdown(table1(_frame()))
    pairs = re.findall(r"(\d[\d.e+-]*) ± (\d[\d.e+-]*)", md)
    assert len(pairs) == 5 * 5  # every quantity of every controller has two seeds
    for mean, std in pairs:
        m_mant, _, m_exp = mean.partition("e")
        s_mant, _, s_exp = std.partition("e")
        assert m_exp == s_exp, (mean, std)
        assert len(m_mant.partition(".")[2]) == len(s_mant.partition(".")[2]), (mean, std)
    assert "e-0" not in md and "± 0.0 " not in md


# -- the .tex keeps its spread -----------------------------------------------------------------


def test_tex_has_a_pm_row_under_every_group_of_more_than_one_run():
    tex = table1_latex(table1(_frame(n_seeds=2)))
    rows = [ln for ln in tex.splitlines() if ln.endswith(r"\\")]
    spread = [i for i, ln in enumerate(rows) if ln.startswith(r"\quad $\pm$ s.d.")]
    assert len(spread) == len(CONTROLLERS)
    for i in spread:
        assert rows[i - 1].split("&")[1].strip() == "2"  # right under the row of its means
        assert all(re.fullmatch(r"\d+(\.\d+)?", c.strip()) for c in rows[i].rstrip("\\ ").split("&")[2:])
    single = table1_latex(table1(_frame(n_seeds=1)))
    assert r"\pm" not in single.split(r"\bottomrule")[0]  # one run: nothing to spread


# -- the paper's columns belong to the paper's scenario ----------------------------------------


def test_the_paper_scenario_prints_the_published_columns_without_a_note(tmp_path):
    frame = _frame()
    paper, notes = paper_comparison([_job(tmp_path, **PAPER_CHOICES, controller="smc_rbf")], frame)
    assert (paper, notes) == (True, [])
    files = {p.name: p.read_text(encoding="utf-8") for p in write_tables(table1(frame), tmp_path, paper=paper)}
    assert "L² η1 (paper)" in files["table1.md"] and "0.1548" in files["table1.md"]
    assert r"\quad paper" in files["table1.tex"] and "**Note:**" not in files["table1.md"]


@pytest.mark.parametrize(
    "choices, params, named",
    [
        ({"trajectory": "eight_xy", "robot": "vomega", "guidance": "kinematic"}, {}, "trajectory = eight_xy"),
        ({}, {"trajectory": "lane_change"}, "trajectory = lane_change"),
        ({}, {"disturbance.scale": "2.0"}, "disturbance.scale = 2.0"),
    ],
)
def test_another_scenario_leaves_the_published_columns_out_with_a_note(tmp_path, choices, params, named):
    frame = _frame(**params)
    paper, notes = paper_comparison([_job(tmp_path, **{**PAPER_CHOICES, **choices})], frame)
    assert paper is False and len(notes) == 1 and named in notes[0] and "left out" in notes[0]
    files = {
        p.name: p.read_text(encoding="utf-8") for p in write_tables(table1(frame), tmp_path, paper=paper, notes=notes)
    }
    md, tex = files["table1.md"], files["table1.tex"]
    assert "(paper)" not in md and "0.1548" not in md and "0.2180" not in md
    assert "**Note:** not the paper's scenario (" in md and named in md
    assert r"\quad paper" not in tex and "15.48" not in tex and "% Note: not the paper's scenario" in tex


def test_another_horizon_gets_a_note_beside_the_published_columns(tmp_path):
    frame = _frame(duration=5.0)
    paper, notes = paper_comparison([_job(tmp_path, **PAPER_CHOICES)], frame)
    assert paper is True
    (note,) = notes
    assert note.startswith("horizon t_f = 5 s, not the paper scenario's 20 s")
    assert f"**Note:** {note}" in table1_markdown(table1(frame), paper=paper, notes=notes)


@pytest.mark.slow  # end to end: a two-seed sweep and its report
def test_a_two_seed_sweeps_table1_tex_carries_pm(cli, tmp_path):
    res = cli("sweep", "controller=smc_rbf", "sim.duration=0.5", "log=off", "seed=0,1", "hydra.sweep.dir=sw")
    assert res.exit_code == 0, res.output
    tex = (tmp_path / "sw" / "report" / "table1.tex").read_text(encoding="utf-8")
    assert r"\quad $\pm$ s.d. & &" in tex
    md = (tmp_path / "sw" / "report" / "table1.md").read_text(encoding="utf-8")
    assert "**Note:** horizon t_f = 0.5 s" in md and " ± " in md


# -- compiled by TeX ---------------------------------------------------------------------------

TWO_COLUMN_PAGE = r"""\documentclass[twocolumn,10pt]{article}
\usepackage[T1]{fontenc}
\usepackage{booktabs}
\begin{document}
\begin{table}[t]
\centering
\caption{L$^2$ norms of the tracking error.}
\input{table1.tex}
\end{table}
Text.
\end{document}
"""


@pytest.mark.slow  # runs pdflatex (CI installs it: make tex)
def test_table1_tex_compiles_into_one_column_of_a_two_column_page(tmp_path):
    pdflatex = shutil.which("pdflatex")
    if pdflatex is None:
        pytest.skip(
            "pdflatex not on PATH: `make tex` installs it (Debian texlive-latex-base, texlive-latex-recommended)"
        )
    kpsewhich = shutil.which("kpsewhich")
    if kpsewhich and subprocess.run([kpsewhich, "booktabs.sty"], capture_output=True).returncode != 0:
        pytest.skip("booktabs.sty not found by kpsewhich: `make tex` installs it (Debian texlive-latex-recommended)")
    write_tables(table1(_frame(n_seeds=2)), tmp_path, paper=True)
    (tmp_path / "page.tex").write_text(TWO_COLUMN_PAGE, encoding="utf-8")
    proc = subprocess.run(
        [pdflatex, "-interaction=nonstopmode", "-halt-on-error", "page.tex"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    log = (tmp_path / "page.log").read_text(encoding="latin-1") if (tmp_path / "page.log").exists() else ""
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert (tmp_path / "page.pdf").read_bytes()[:5] == b"%PDF-"
    assert "Overfull \\hbox" not in log, re.findall(r"Overfull \\hbox.*", log)
    assert r"\pm" in (tmp_path / "table1.tex").read_text(encoding="utf-8")
