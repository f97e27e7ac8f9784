"""nhmr_exp.report.jobs (a sweep folder to the report's frame) and what the report makes of it:
batched jobs, hostile job folders, non-finite metrics, failed jobs, the umask, the package's imports."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from fake_runs import batch_record, job_record, run_metrics, write_job

from nhmr_exp.report import common
from nhmr_exp.report.jobs import find_jobs, metrics_frame
from nhmr_exp.report.tables import build_report, robustness_table, table1

VARIANTS = ("smc_rbf", "fosmc_rbf_nochi", "fosmc_rbf")


def _values(ctrl: str, seed: int, scale: str) -> dict:
    base = {"smc_rbf": 0.15, "fosmc_rbf_nochi": 0.10, "fosmc_rbf": 0.01}[ctrl] * float(scale)
    return run_metrics(
        (base * (1 + 0.1 * seed), 1.5 * base), peak=2.0 + seed, peak_left=1.0, energy=10.0 + seed, chattering=(3.0, 5.0)
    )


def _status(ctrl: str, seed: int, scale: str) -> str:
    return "diverged" if (ctrl == "smc_rbf" and seed == 2 and scale == "2.0") else "completed"


def _job(ctrl, sweep_params, seed, metrics, status="completed", reason=""):
    return job_record(
        ctrl,
        metrics,
        status=status,
        reason=reason,
        seed=seed,
        sweep_params=sweep_params,
        t_end=20.0 if status == "completed" else 7.0,
    )


def _single_sweep(root: Path) -> Path:
    k = 0
    for ctrl in VARIANTS:
        for scale in ("0.5", "2.0"):
            for seed in range(4):
                st = _status(ctrl, seed, scale)
                write_job(
                    root,
                    str(k),
                    _job(
                        ctrl,
                        {"disturbance.scale": scale, "seed": str(seed)},
                        seed,
                        _values(ctrl, seed, scale) if st == "completed" else {},
                        st,
                    ),
                )
                k += 1
    return root


def _batched_sweep(root: Path) -> Path:
    """The same 24 simulations as 6 batched jobs (batch axis seed), per the batch contract."""
    k = 0
    for ctrl in VARIANTS:
        for scale in ("0.5", "2.0"):
            runs = []
            for seed in range(4):
                st = _status(ctrl, seed, scale)
                runs.append(
                    {
                        "index": seed,
                        "params": {"seed": seed},
                        "seed": seed,
                        "status": st,
                        "reason": "",
                        "t_end": 20.0 if st == "completed" else 7.0,
                        "metrics": _values(ctrl, seed, scale) if st == "completed" else {},
                    }
                )
            write_job(root, str(k), batch_record(ctrl, runs, sweep_params={"disturbance.scale": scale}))
            k += 1
    return root


def test_batched_jobs_give_the_same_robustness_table_as_one_job_per_simulation(tmp_path):
    single = robustness_table(metrics_frame(find_jobs(_single_sweep(tmp_path / "single"))))
    batched = robustness_table(metrics_frame(find_jobs(_batched_sweep(tmp_path / "batched"))))
    assert int(batched["n_runs"].sum()) == 24 and int(batched["n_diverged"].sum()) == 1
    pd.testing.assert_frame_equal(single, batched)


def test_batched_report_writes_the_same_robustness_csv(tmp_path):
    a, b = _single_sweep(tmp_path / "a"), _batched_sweep(tmp_path / "b")
    build_report(a, formats=("png",))
    build_report(b, formats=("png",))
    assert (a / "report" / "robustness.csv").read_text() == (b / "report" / "robustness.csv").read_text()
    text = (b / "report" / "report.md").read_text()
    assert "batch of 4 simulations" in text and "logging off" not in text


def test_single_simulation_job_reads_as_one_row(tmp_path):
    write_job(tmp_path, "0", _job("fosmc_rbf", {"seed": "0"}, 0, _values("fosmc_rbf", 0, "1.0")))
    frame = metrics_frame(find_jobs(tmp_path))
    assert len(frame) == 1 and frame.loc[0, "run"] == -1 and frame.loc[0, "param.seed"] == "0"
    assert frame.loc[0, "l2.eta1"] == pytest.approx(0.01)


@pytest.mark.slow  # end to end (sweeps, subprocesses, reports): CI runs it in make test-slow
@pytest.mark.parametrize("reduction", ["../../escape", "/abs/path", ["y_theta"], "no such reduction", 7])
def test_unexpected_reduction_is_a_report_line_and_never_a_path(tmp_path, reduction):
    root = tmp_path / "sweep"
    rec = _job("fosmc_rbf", {}, 0, _values("fosmc_rbf", 0, "1.0"))
    rec["reduction"] = reduction
    write_job(root, "0", rec)
    write_job(root, "1", _job("smc_rbf", {}, 0, _values("smc_rbf", 0, "1.0")))
    for j in ("0", "1"):
        (root / j / "run.mcap").write_bytes(b"x")

    class Run:
        complete, note = True, ""

        def __init__(self, path):
            t = np.linspace(0, 1, 11)
            self.signals = {"time": t, "eta1": 0.1 * t, "eta2": t, "tau_right": t, "tau_left": -t}

    before = set(tmp_path.rglob("*"))
    md = build_report(root, loader=Run, formats=("png",))
    created = set(tmp_path.rglob("*")) - before
    assert all(p.is_relative_to(root / "report") for p in created), [str(p) for p in created]
    text = md.read_text()
    assert "unexpected reduction=" in text


def test_non_finite_metrics_of_completed_runs_are_counted_not_hidden(tmp_path):
    for i, v in enumerate([0.01, float("nan"), 0.03]):
        vals = _values("fosmc_rbf", 0, "1.0")
        vals["l2.eta1"] = v
        write_job(tmp_path, str(i), _job("fosmc_rbf", {"seed": str(i)}, i, vals))
    # JSON has no NaN literal in strict mode: write "Infinity" the way json.dumps does
    vals = _values("fosmc_rbf", 0, "1.0")
    vals["l2.eta1"] = float("inf")
    write_job(tmp_path, "3", _job("fosmc_rbf", {"seed": "3"}, 3, vals))
    t = table1(metrics_frame(find_jobs(tmp_path)))
    row = t.iloc[0]
    assert row["n"] == 4 and row["L2_eta1_n"] == 2 and row["n_nonfinite"] == 2
    assert row["L2_eta1"] == pytest.approx(0.02) and row["L2_eta2_n"] == 4
    md = (build_report(tmp_path, formats=("png",)).parent / "table1.md").read_text()
    assert "(n=2; 2 non-finite)" in md and "2 with non-finite metrics" in md


def test_failed_job_line_gives_its_real_reason(tmp_path):
    write_job(
        tmp_path,
        "0",
        _job(
            "fosmc_rbf",
            {},
            0,
            {},
            status="failed",
            reason="sim.steady_state_from=10.0: must lie in [0, sim.duration=5.0)",
        ),
    )
    write_job(tmp_path, "1", _job("smc_rbf", {}, 0, _values("smc_rbf", 0, "1.0")))
    text = build_report(tmp_path, formats=("png",)).read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("- `0`"))
    assert "must lie in [0, sim.duration=5.0)" in line and "logging off" not in line


def test_report_files_follow_the_umask(tmp_path):
    write_job(tmp_path, "0", _job("smc_rbf", {}, 0, _values("smc_rbf", 0, "1.0")))
    old = os.umask(0o022)
    try:
        md = build_report(tmp_path, formats=("png",))
    finally:
        os.umask(old)
    for p in md.parent.iterdir():
        assert stat.S_IMODE(p.stat().st_mode) == 0o644, p.name
    old = os.umask(0o077)
    try:
        p = common.write_text(tmp_path / "x.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(p.stat().st_mode) == 0o600


def test_report_package_has_no_import_circle():
    import ast

    pkg = Path(common.__file__).parent
    imports = {}
    for f in pkg.glob("*.py"):
        tree = ast.parse(f.read_text())
        mods = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        mods |= {
            f"nhmr_exp.report.{a.name}"
            for n in ast.walk(tree)
            if isinstance(n, ast.ImportFrom) and n.module == "nhmr_exp.report"
            for a in n.names
        }
        imports[f.stem] = {m.rsplit(".", 1)[-1] for m in mods if m.startswith("nhmr_exp.report.")}
    assert "tables" not in imports["plots"] and "plots" not in imports["common"]
    assert not imports["common"] and not imports["quantities"] and imports["jobs"] <= {"common", "quantities"}


def test_crafted_metrics_files_are_skipped_in_one_line_and_huge_values_do_not_crash(cli, tmp_path):
    """A metrics.json nested deeper than the parser goes is a failed job with a one-line reason;
    values near the float range (their mean overflows) give inf in the tables, not an OverflowError."""
    sweep = tmp_path / "sw"
    for i, (ctrl, eta1) in enumerate([("fosmc_rbf", 1e308), ("fosmc_rbf", 1e308), ("smc_rbf", 0.1)]):
        m = {"l2.eta1": eta1, "l2.eta2": 0.1, "peak_tau": 1e308, "energy": 1.0, "chattering": 1.0}
        write_job(sweep, str(i), _job(ctrl, {"seed": str(i)}, i, m))
    (sweep / "3").mkdir()
    (sweep / "3" / "metrics.json").write_text("[" * 200_000 + "]" * 200_000)
    jobs = find_jobs(sweep)
    assert jobs[3].status == "failed" and jobs[3].reason == "unreadable metrics.json: nested too deeply to parse"
    res = cli("report", str(sweep), "--formats", "png")
    assert res.exit_code == 0, res.output
    assert "Traceback" not in res.output and "Warning" not in res.output
    md = (sweep / "report" / "table1.md").read_text()
    proposed = next(ln for ln in md.splitlines() if ln.startswith("| Proposed (RBF FO-SMC)"))
    assert "n/a" in proposed.split("|")[3]  # the overflowing mean is no number, and says so
