"""`nhmr-exp bench --quick --json` runs end to end and reports every figure the issue asks for
(slow: it runs simulations and small sweeps; CI runs it through `make test-slow`). Nothing here
checks a speed: figures are for reading, not for asserting."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest


@pytest.mark.slow
def test_bench_quick_prints_every_figure(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    proc = subprocess.run([sys.executable, "-m", "nhmr_exp.cli", "bench", "--quick", "--json"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=1200,
                          env=dict(os.environ, TMPDIR=str(tmp)))
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert sorted(p.name for p in tmp.iterdir()) == []  # its temporary folders (logs, numba cache) removed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tmp"]
    out = proc.stdout
    start = out.index("{\n")
    figures = json.loads(out[start:])
    for line in ("fast loop", "reference loop", "horizon   200 s", "fractional operator alone",
                 "RBF layer", "plant RK4 step", "MCAP writing alone", "per-job work",
                 "whole `nhmr-exp run` process", "8-job sweep", "fixed cost of a sweep",
                 "a 2-job sweep"):
        assert line in out, line
    assert figures["mcap_write_s"] > 0 and figures["mcap_msgs_per_s"] > 0
    assert figures["mcap_cdr_write_s"] > 0 and 0 < figures["mcap_cdr_bytes"] and 0 < figures["mcap_bytes"]
    assert "log.encoding=cdr" in out and "log=fast" in out
    assert figures["mcap_fast_write_s"] > 0 and figures["mcap_fast_bytes"] > 0 and figures["mcap_fast_ratio"] > 0
    assert figures["process_log_cdr_s"] > 0 and figures["process_log_fast_s"] > 0
    sweep = figures["sweep"]
    for setup in ("Hydra's joblib launcher + basic sweeper", "nhmr_joblib launcher + nhmr sweeper",
                  "nhmr_pool launcher + nhmr sweeper", "nhmr_pool, log=fast"):
        assert sweep[setup]["1"] > 0 and sweep[setup]["2"] > 0
    assert sweep["fixed_s"] > 0 and sweep["fixed_2_workers_s"] > 0 and sweep["model_speedup"] > 0
    assert set(figures["per_job"]) >= {"compose_hydra_s", "compose_cached_s", "build_s", "simulate_s",
                                       "mcap_s", "metrics_s"}


def test_bench_cli_removes_the_folder_it_timed_and_nothing_outside(tmp_path):
    from nhmr_exp.bench import _cli

    cwd = tmp_path / "bench"
    cwd.mkdir()
    (tmp_path / "keep").write_text("a file beside the bench's folder")
    outside = tmp_path / "outside"
    outside.mkdir()
    assert _cli(["run", "sim=short", "log=off", "hydra/hydra_logging=disabled", "hydra/job_logging=disabled",
                 "hydra.run.dir=r1"], cwd) > 0
    assert list(cwd.iterdir()) == []  # the run happened (it did not raise) and its folder is gone
    for bad in ("..", ".", str(outside)):  # a failing command naming folders that are not its own
        with pytest.raises(RuntimeError):
            _cli(["run", "no_such_key=1", f"hydra.run.dir={bad}"], cwd)
    assert (tmp_path / "keep").is_file() and outside.is_dir() and cwd.is_dir()
