"""nhmr_exp.report.builder (build_report: the jobs list, Table 1, the figures, report.md) and the
reading of a sweep folder under it, on synthetic sweep folders (no simulation, no MCAP)."""

from __future__ import annotations

import json
import math
import re
import sys
import types
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from fake_runs import job_record, signals, write_job

from nhmr_exp.report.plots import FIGURES
from nhmr_exp.report.tables import NotASweep, build_report, find_jobs, metrics_frame, table1, write_tables

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: the paper figures' file stems by their number in report.md
STEM = dict(enumerate(FIGURES, start=1))

# (folder, controller, seed, status, reason, t_end, metrics, has_recording)
FOSMC = [  # three seeds, completed
    (
        "0",
        "fosmc_rbf",
        0,
        {"l2.eta1": 0.0101, "l2.eta2": 0.0152, "peak_tau.right": 2.1, "peak_tau.left": 2.4, "energy": 12.3},
    ),
    (
        "1",
        "fosmc_rbf",
        1,
        {"l2.eta1": 0.0113, "l2.eta2": 0.0141, "peak_tau.right": 2.9, "peak_tau.left": 2.2, "energy": 12.9},
    ),
    (
        "grp/10",
        "fosmc_rbf",
        2,
        {"l2.eta1": 0.0098, "l2.eta2": 0.0163, "peak_tau.right": 2.0, "peak_tau.left": 2.0, "energy": 11.7},
    ),
]


#: metrics every synthetic run has besides those of FOSMC and make_sweep
COMMON_METRICS = {
    "l2.eta_dot1": 0.05,
    "l2.eta_dot2": 0.04,
    "rms_ss.eta1": 0.001,
    "rms_ss.eta2": 0.001,
    "peak.eta1": 0.1,
    "peak.eta2": 0.1,
    "chattering.right": 5.0,
    "chattering.left": 5.1,
}


def _metrics(ctrl, seed, values, status="completed", reason="", t_end=20.0):
    return job_record(
        ctrl,
        {**COMMON_METRICS, **values},
        status=status,
        reason=reason,
        seed=seed,
        sweep_params={"seed": str(seed)},
        t_end=t_end,
        overrides=[f"controller={ctrl}", f"seed={seed}"],
    )


def make_sweep(root: Path) -> Path:
    """smc_rbf (1 run), fosmc_rbf_nochi (1 completed + 1 diverged), fosmc_rbf (3 seeds, nested),
    a_ctrl (completed, logging off), b_ctrl (only diverged runs), c_ctrl (failed + interrupted)."""
    for rel, ctrl, seed, values in FOSMC:
        write_job(root, rel, _metrics(ctrl, seed, values), recording=True)
    write_job(
        root,
        "2",
        _metrics(
            "smc_rbf",
            0,
            {"l2.eta1": 0.1512, "l2.eta2": 0.2231, "peak_tau.right": 3.0, "peak_tau.left": 3.5, "energy": 20.0},
        ),
        recording=True,
    )
    write_job(
        root,
        "3",
        _metrics(
            "fosmc_rbf_nochi",
            0,
            {"l2.eta1": 0.0981, "l2.eta2": 0.0702, "peak_tau.right": 2.5, "peak_tau.left": 2.6, "energy": 14.0},
        ),
        recording=True,
    )
    # Diverged: huge values (would shift the mean if included) and nulls.
    write_job(
        root,
        "grp/deep/4",
        _metrics(
            "fosmc_rbf_nochi",
            1,
            {"l2.eta1": 99.0, "l2.eta2": None, "peak_tau.right": 1e6, "peak_tau.left": None, "energy": float("nan")},
            status="diverged",
            reason="state not finite at t=7.5 s",
            t_end=7.5,
        ),
        recording=True,
    )
    write_job(
        root,
        "5",
        _metrics(
            "a_ctrl", 0, {"l2.eta1": 0.5, "l2.eta2": 0.6, "peak_tau.right": 1.0, "peak_tau.left": 1.0, "energy": 1.0}
        ),
    )
    write_job(
        root,
        "6",
        _metrics(
            "b_ctrl",
            0,
            {"l2.eta1": None, "l2.eta2": None},
            status="diverged",
            reason="torque limit exceeded",
            t_end=3.0,
        ),
        recording=True,
    )
    write_job(
        root, "7", _metrics("b_ctrl", 1, {}, status="diverged", reason="state not finite", t_end=4.0), recording=True
    )
    write_job(root, "8", _metrics("c_ctrl", 0, {}, status="failed", reason="ValueError: bad gain"))
    write_job(root, "9", _metrics("c_ctrl", 1, {}, status="interrupted", reason="SIGTERM"))
    # A stale report folder holding a metrics.json must be ignored.
    write_job(root, "report/old", _metrics("smc_rbf", 9, {"l2.eta1": 1.0}), recording=True)
    return root


N_JOBS = 11


def fake_run(path, *, scale):
    """A loaded recording of 20 s (:func:`fake_runs.signals`): ``.signals()``, complete."""
    frame = signals(scale)
    return SimpleNamespace(signals=lambda: {c: frame[c].to_numpy() for c in frame}, complete=True, note="", path=path)


class FakeLoader:
    """loader(path) -> object with .signals(); records the paths it was asked for."""

    def __init__(self):
        self.calls: list[Path] = []

    def __call__(self, path):
        path = Path(path)
        self.calls.append(path)
        if not path.is_file():
            raise FileNotFoundError(2, "No such file or directory", str(path))
        m = json.loads((path.parent / "metrics.json").read_text())
        scale = {"smc_rbf": 1.0, "fosmc_rbf_nochi": 0.5, "fosmc_rbf": 0.1}.get(m["controller"], 0.3)
        return fake_run(path, scale=scale)


@pytest.fixture
def sweep(tmp_path):
    return make_sweep(tmp_path / "sweep")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """One full build_report (PNG + PDF) shared by the report-file tests."""
    root = make_sweep(tmp_path_factory.mktemp("built") / "sweep")
    loader = FakeLoader()
    md = build_report(root, loader=loader)
    return SimpleNamespace(root=root, md=md, text=md.read_text(encoding="utf-8"), loader=loader)


def _row(table: pd.DataFrame, ctrl: str) -> pd.Series:
    rows = table[table["controller"] == ctrl]
    assert len(rows) == 1, f"expected one row for {ctrl}"
    return rows.iloc[0]


# --------------------------------------------------------------------------
# find_jobs / metrics_frame
# --------------------------------------------------------------------------


def test_find_jobs_finds_nested_jobs_skips_report_in_natural_order(sweep):
    jobs = find_jobs(sweep)
    rels = [j.path.relative_to(sweep).as_posix() for j in jobs]
    assert len(jobs) == N_JOBS
    assert "grp/10" in rels and "grp/deep/4" in rels
    assert not any(r.startswith("report") for r in rels)
    assert rels[:3] == ["0", "1", "2"]  # natural order: "2" before "grp/...", "9" before "10"
    assert rels.index("9") < rels.index("grp/10")
    assert all(isinstance(j.metrics, dict) and "status" in j.metrics for j in jobs)


@pytest.mark.parametrize("kind", ["empty", "file", "missing"])
def test_find_jobs_rejects_non_sweeps(tmp_path, kind):
    target = tmp_path / "target"
    if kind == "empty":
        target.mkdir()
        (target / "sub").mkdir()
    elif kind == "file":
        target.write_text("not a folder")
    with pytest.raises(NotASweep) as info:
        find_jobs(target)
    msg = str(info.value)
    assert str(target) in msg and "\n" not in msg
    assert isinstance(info.value, ValueError)


def test_find_jobs_only_report_folder_is_not_a_sweep(tmp_path):
    write_job(tmp_path / "s", "report/x", _metrics("smc_rbf", 0, {}), recording=True)
    with pytest.raises(NotASweep):
        find_jobs(tmp_path / "s")


def test_unreadable_metrics_json_becomes_failed_job(tmp_path):
    (tmp_path / "s" / "0").mkdir(parents=True)
    (tmp_path / "s" / "0" / "metrics.json").write_text("{truncated", encoding="utf-8")
    (job,) = find_jobs(tmp_path / "s")
    assert job.metrics["status"] == "failed"
    assert "metrics.json" in job.metrics["reason"]


def test_metrics_frame_columns_and_values(sweep):
    frame = metrics_frame(find_jobs(sweep))
    assert len(frame) == N_JOBS
    for col in ("controller", "status", "reason", "t_end", "seed", "param.seed", "l2.eta1", "peak_tau.left", "energy"):
        assert col in frame.columns
    div = frame[frame["job"].str.endswith("4")].iloc[0]
    assert div["status"] == "diverged" and div["t_end"] == 7.5
    assert math.isnan(div["l2.eta2"])  # JSON null -> NaN
    assert div["l2.eta1"] == 99.0
    assert set(frame["param.seed"]) == {"0", "1", "2"}


# --------------------------------------------------------------------------
# table1
# --------------------------------------------------------------------------


def test_table1_one_row_per_controller_in_display_order(sweep):
    table = table1(metrics_frame(find_jobs(sweep)))
    assert list(table["controller"]) == ["smc_rbf", "fosmc_rbf_nochi", "fosmc_rbf", "a_ctrl", "b_ctrl", "c_ctrl"]
    assert _row(table, "fosmc_rbf")["label"] == "Proposed (RBF FO-SMC)"
    assert _row(table, "smc_rbf")["label"] == "Stand-in for [32] (integer-order RBF SMC)"
    assert _row(table, "a_ctrl")["label"] == "a_ctrl"  # fallback: raw name


def test_table1_mean_std_n_match_numpy(sweep):
    table = table1(metrics_frame(find_jobs(sweep)))
    row = _row(table, "fosmc_rbf")
    vals = {k: np.array([m[k] for _, _, _, m in FOSMC]) for k in FOSMC[0][3]}
    peak = np.maximum(vals["peak_tau.right"], vals["peak_tau.left"])
    assert row["n"] == 3 and row["n_diverged"] == 0
    assert row["L2_eta1"] == pytest.approx(np.mean(vals["l2.eta1"]), rel=1e-12)
    assert row["L2_eta1_std"] == pytest.approx(np.std(vals["l2.eta1"], ddof=1), rel=1e-12)
    assert row["L2_eta2"] == pytest.approx(np.mean(vals["l2.eta2"]), rel=1e-12)
    assert row["L2_eta2_std"] == pytest.approx(np.std(vals["l2.eta2"], ddof=1), rel=1e-12)
    assert row["peak_tau"] == pytest.approx(np.mean(peak), rel=1e-12)
    assert row["peak_tau_std"] == pytest.approx(np.std(peak, ddof=1), rel=1e-12)
    assert row["energy"] == pytest.approx(np.mean(vals["energy"]), rel=1e-12)
    # single-run groups: mean = the value, std undefined
    smc = _row(table, "smc_rbf")
    assert smc["n"] == 1 and smc["peak_tau"] == 3.5 and math.isnan(smc["L2_eta1_std"])


def test_table1_excludes_and_counts_non_completed_runs(sweep):
    table = table1(metrics_frame(find_jobs(sweep)))
    nochi = _row(table, "fosmc_rbf_nochi")
    assert (nochi["n"], nochi["n_diverged"], nochi["n_other"]) == (1, 1, 0)
    assert nochi["L2_eta1"] == 0.0981  # the diverged 99.0 is not averaged in
    assert nochi["peak_tau"] == 2.6
    b = _row(table, "b_ctrl")
    assert (b["n"], b["n_diverged"]) == (0, 2)
    assert all(math.isnan(b[c]) for c in ("L2_eta1", "L2_eta2", "peak_tau", "energy"))
    c = _row(table, "c_ctrl")
    assert (c["n"], c["n_diverged"], c["n_other"]) == (0, 0, 2)


def test_table1_without_repeats_has_no_std_columns(sweep):
    frame = metrics_frame(find_jobs(sweep))
    table = table1(frame[frame["controller"].isin(["smc_rbf", "a_ctrl"])])
    assert not [c for c in table.columns if c.endswith("_std")]
    assert list(table["controller"]) == ["smc_rbf", "a_ctrl"]


def test_table1_group_by_extra_column_and_unknown_column(sweep):
    frame = metrics_frame(find_jobs(sweep))
    table = table1(frame, group_by=("controller", "param.seed"))
    fos = table[table["controller"] == "fosmc_rbf"]
    assert list(fos["param.seed"]) == ["0", "1", "2"]
    assert list(fos["n"]) == [1, 1, 1]
    assert fos.iloc[0]["label"] == "Proposed (RBF FO-SMC), seed=0"
    with pytest.raises(ValueError, match="nope"):
        table1(frame, group_by=("nope",))


# --------------------------------------------------------------------------
# write_tables
# --------------------------------------------------------------------------


@pytest.fixture
def tables(sweep, tmp_path):
    table = table1(metrics_frame(find_jobs(sweep)))
    paths = write_tables(table, tmp_path / "out")
    return table, {p.name: p for p in paths}


def _md_row(md: str, label: str) -> str:
    (line,) = [ln for ln in md.splitlines() if ln.startswith(f"| {label} |")]
    return line


def test_table1_md_has_paper_values_beside_ours_and_no_nan(tables):
    table, paths = tables
    assert set(paths) == {"table1.csv", "table1.md", "table1.tex"}
    md = paths["table1.md"].read_text(encoding="utf-8")
    assert "nan" not in md.lower()
    smc = _md_row(md, "Stand-in for [32] (integer-order RBF SMC)")
    assert "0.1512" in smc and "0.1548" in smc and "0.2231" in smc and "0.2180" in smc
    assert smc.index("0.1512") < smc.index("0.1548")  # ours, then the paper's
    nochi = _md_row(md, "Proposed, Δ = 0 (χ = 0)")
    assert "0.0997" in nochi and "0.0696" in nochi and "0.09810" in nochi and "1 diverged" in nochi
    prop = _md_row(md, "Proposed (RBF FO-SMC)")
    mean = np.mean([m["l2.eta1"] for *_, m in FOSMC])
    assert f"{mean:#.4g} ± " in prop and "0.0100" in prop and "0.0150" in prop and "n=3" in prop
    b = _md_row(md, "b_ctrl")
    assert b.count("diverged") >= 4  # every number replaced by "diverged"
    assert "—" in _md_row(md, "a_ctrl")  # no paper row
    assert "eq. 29" in md and "N·m" in md  # the footnote


def test_table1_tex_is_booktabs_tabular_with_escaped_underscores(tables):
    _, paths = tables
    tex = paths["table1.tex"].read_text(encoding="utf-8")
    assert "nan" not in tex.lower()
    for token in (r"\begin{tabular}", r"\toprule", r"\midrule", r"\bottomrule", r"\end{tabular}"):
        assert tex.count(token) == 1
    assert tex.index(r"\toprule") < tex.index(r"\midrule") < tex.index(r"\bottomrule")
    body = tex[tex.index(r"\midrule") + len(r"\midrule") : tex.index(r"\bottomrule")].strip().splitlines()
    # six controllers, a "paper" row under each of the three paper variants, a ± row under the
    # one group with more than one completed run (fosmc_rbf, n = 3)
    assert len(body) == 6 + 3 + 1
    (spread,) = [i for i, line in enumerate(body) if line.startswith(r"\quad $\pm$")]
    assert body[spread - 1].split("&")[1].strip() == "3"
    spec = re.search(r"\\begin\{tabular\}\{(.*)\}\n", tex).group(1)
    cols = len(spec.split())
    assert spec == "l c r r r r r"  # controller, n, then five numbers: narrow enough for one column of a page
    for line in body:
        assert line.endswith(r"\\")
        assert line.count("&") - line.count(r"\&") == cols - 1
    assert r"a\_ctrl" in tex and r"b\_ctrl" in tex
    no_comments = re.sub(r"(?<!\\)%.*", "", tex)
    outside_math = re.sub(r"\$[^$]*\$", "", no_comments)
    assert not re.search(r"(?<!\\)_", outside_math), "unescaped underscore outside math mode"
    # the paper's 0.1548 under a cm (10^-2 m) header is 15.48; ours of smc_rbf (0.1512) is 15.12
    assert r"{\footnotesize cm}" in tex and "15.48" in tex and "15.12" in tex
    assert r"$\Delta{=}0$" in tex and "needs \\usepackage{booktabs}" in tex and "siunitx" not in tex
    assert "±" not in tex and "Δ" not in tex  # no raw unicode that pdflatex cannot typeset
    # every number cell is a plain decimal with the column's decimals (so right-aligned = decimal-aligned)
    for line in body:
        for cell in line.rstrip("\\ ").split("&")[2:]:
            cell = cell.strip()
            assert re.fullmatch(r"-?\d+(\.\d+)?|---|div\.|n/a", cell), cell


def test_table1_csv_round_trips(tables):
    table, paths = tables
    back = pd.read_csv(paths["table1.csv"])
    assert list(back.columns) == list(table.columns)
    assert list(back["controller"]) == list(table["controller"])
    assert list(back["label"]) == list(table["label"])
    for col in table.columns:
        if col in ("controller", "label"):
            continue
        np.testing.assert_array_equal(back[col].to_numpy(dtype=float), table[col].to_numpy(dtype=float))


# --------------------------------------------------------------------------
# build_report
# --------------------------------------------------------------------------


def _links(text: str) -> list[str]:
    return re.findall(r"\]\(([^)]+)\)", text)


def test_build_report_writes_report_md_linking_every_figure(built):
    out = built.root / "report"
    assert built.md == out / "report.md" and built.md.is_file()
    figures = sorted(p.name for p in out.iterdir() if p.suffix in (".png", ".pdf"))
    assert len(figures) == 18  # (8 figures + the trade-off figure) x (png, pdf)
    links = _links(built.text)
    for name in figures:
        assert name in links, f"{name} not linked from report.md"
    for link in links:
        target = out / link
        assert target.is_file() and target.stat().st_size > 0, link
        if link.endswith(".png"):
            assert target.read_bytes()[:8] == PNG_SIGNATURE
        if link.endswith(".pdf"):
            assert target.read_bytes()[:5] == b"%PDF-"
    assert f"![fig1]({STEM[1]}.png)" in built.text
    assert f"![fig8]({STEM[8]}.png)" in built.text
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]  # atomic writes left no temp files


def test_build_report_lists_every_job_with_status_and_reason(built):
    text = built.text
    jobs = [ln for ln in text.splitlines() if ln.startswith("- `")]
    assert len(jobs) == N_JOBS
    (div,) = [ln for ln in jobs if ln.startswith("- `grp/deep/4`")]
    assert "fosmc_rbf_nochi" in div and "diverged" in div and "state not finite at t=7.5 s" in div
    (failed,) = [ln for ln in jobs if ln.startswith("- `8`")]
    assert "failed" in failed and "ValueError: bad gain" in failed
    (nolog,) = [ln for ln in jobs if ln.startswith("- `5`")]
    assert "no run.mcap" in nolog and "completed" in nolog
    assert "## Table 1" in text and "0.1548" in text and "nan" not in text.lower()
    # one run per controller with a recording was loaded; a_ctrl/c_ctrl (no run.mcap) never
    assert {p.parent.name for p in built.loader.calls} == {"0", "2", "3", "6"}


def test_build_report_tables_written_beside_report(built):
    out = built.root / "report"
    for name in ("table1.csv", "table1.md", "table1.tex"):
        assert (out / name).stat().st_size > 0
        assert name in _links(built.text)
    # rerunning over the same sweep ignores report/ and rewrites in place
    assert len(find_jobs(built.root)) == N_JOBS


def test_build_report_plots_diverged_run_up_to_its_end(sweep, tmp_path, monkeypatch):
    from nhmr_exp.report import plots

    seen = {}

    def spy(runs, out_dir, *, reduction, formats, diverged):
        seen.update(runs=dict(runs), reduction=reduction, formats=formats, diverged=list(diverged))
        return []

    monkeypatch.setattr(plots, "make_figures", spy)
    build_report(sweep, tmp_path / "r", loader=FakeLoader(), formats=("png",))
    runs = seen["runs"]
    assert sorted(runs) == ["b_ctrl", "fosmc_rbf", "fosmc_rbf_nochi", "smc_rbf"]
    assert seen["diverged"] == ["b_ctrl"]  # fosmc_rbf_nochi has a completed run, which is preferred
    assert runs["b_ctrl"]["time"].max() <= 3.0  # cut at t_end of job 6
    assert runs["fosmc_rbf"]["time"].max() == 20.0
    assert seen["reduction"] == "y_theta" and tuple(seen["formats"]) == ("png",)


def test_build_report_splits_figures_by_reduction(sweep, tmp_path, monkeypatch):
    from nhmr_exp.report import plots

    m = json.loads((sweep / "2" / "metrics.json").read_text())
    m["reduction"] = "v_omega"
    (sweep / "2" / "metrics.json").write_text(json.dumps(m))
    calls = []

    def fake_make_figures(runs, out_dir, *, reduction, formats, diverged):
        calls.append((reduction, Path(out_dir), sorted(runs)))
        path = Path(out_dir) / f"{STEM[1]}.png"
        path.write_bytes(PNG_SIGNATURE)
        return [path]

    monkeypatch.setattr(plots, "make_figures", fake_make_figures)
    out = tmp_path / "r"
    text = build_report(sweep, out, loader=FakeLoader(), formats=("png",)).read_text(encoding="utf-8")
    by_red = {red: (d, ctrls) for red, d, ctrls in calls}
    assert set(by_red) == {"y_theta", "v_omega"}
    assert by_red["v_omega"] == (out / "figures_v_omega", ["smc_rbf"])
    assert "smc_rbf" not in by_red["y_theta"][1]
    assert f"](figures_v_omega/{STEM[1]}.png)" in text
    assert f"](figures_y_theta/{STEM[1]}.png)" in text


def test_build_report_survives_missing_recordings(sweep, tmp_path):
    def loader(path):
        raise FileNotFoundError(2, "No such file or directory", str(path))

    md = build_report(sweep, tmp_path / "r", loader=loader, formats=("png",))
    text = md.read_text(encoding="utf-8")
    assert "No figures" in text
    assert not list((tmp_path / "r").glob("fig*.png"))  # (the trade-off figure needs no recording)
    assert text.count("no run.mcap") == N_JOBS


@pytest.fixture
def drawn_runs(monkeypatch):
    """make_figures replaced by a recorder (the figures themselves: test_plots and `built`)."""
    from nhmr_exp.report import plots

    calls: list[dict] = []

    def record(runs, out_dir, *, reduction, formats, diverged):
        calls.append(dict(runs))
        path = Path(out_dir) / f"{STEM[1]}.png"
        path.write_bytes(PNG_SIGNATURE)
        return [path]

    monkeypatch.setattr(plots, "make_figures", record)
    return calls


def test_build_report_reports_unreadable_recording_and_falls_back(sweep, tmp_path, drawn_runs):
    def loader(path):
        if Path(path).parent.name == "0":
            raise ValueError("not an MCAP file")
        return FakeLoader()(path)

    md = build_report(sweep, tmp_path / "r", loader=loader, formats=("png",))
    text = md.read_text(encoding="utf-8")
    (line0,) = [ln for ln in text.splitlines() if ln.startswith("- `0`")]
    assert "unreadable run.mcap" in line0 and "not an MCAP file" in line0
    assert "`1` (completed)" in text  # the next completed fosmc_rbf run is plotted instead
    (runs,) = drawn_runs
    assert "fosmc_rbf" in runs and len(runs["fosmc_rbf"]) > 0
    assert f"![fig1]({STEM[1]}.png)" in text


def test_build_report_default_loader_is_recording_read_run(sweep, tmp_path, monkeypatch, drawn_runs):
    fake = types.ModuleType("nhmr_exp.recording")
    calls = []

    def read_run(path):
        calls.append(Path(path))
        run = FakeLoader()(path)
        run.complete, run.note = False, "cut after 2 chunks"
        return run

    fake.read_run = read_run
    monkeypatch.setitem(sys.modules, "nhmr_exp.recording", fake)
    md = build_report(sweep, tmp_path / "r", formats=("png",))
    assert calls, "the default loader was not used"
    assert "recording incomplete: cut after 2 chunks" in md.read_text(encoding="utf-8")


def test_build_report_rejects_non_sweep(tmp_path):
    with pytest.raises(NotASweep, match=re.escape(str(tmp_path))):
        build_report(tmp_path)
    assert not (tmp_path / "report").exists()


def test_atomic_write_reports_one_line_error_naming_path(tmp_path):
    from nhmr_exp.report.common import atomic_write

    (tmp_path / "a_file").write_text("not a folder")
    target = tmp_path / "a_file" / "x.txt"  # its folder cannot be made: a file is in the way
    with pytest.raises(OSError) as info:
        atomic_write(target, lambda fh: fh.write("x"))
    assert str(target) in str(info.value) and "\n" not in str(info.value)
