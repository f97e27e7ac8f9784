"""`benchmarks/bench.py --quick` runs end to end, prints every figure and leaves nothing behind
(slow: it runs simulations and CLI commands). Nothing here checks a speed."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench.py"


@pytest.mark.slow
def test_bench_quick_prints_every_figure_and_cleans_up(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out_json = tmp_path / "figures.json"
    proc = subprocess.run(
        [sys.executable, str(BENCH), "--quick", "--json", str(out_json)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=1200,
        env=dict(os.environ, TMPDIR=str(tmp)),
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert list(tmp.iterdir()) == []  # its temporary folder removed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figures.json", "tmp"]
    out = proc.stdout
    for line in (
        "20 s horizon",
        "200 s horizon",
        "default (cdr, step, zstd)",
        "log=json",
        "log=decimated",
        "per simulated second",
        "nhmr-exp paper",
    ):
        assert line in out, line
    assert "robustness" not in out.split("figures:")[0]  # the full study is not in --quick
    figures = json.loads(out_json.read_text())
    assert figures == json.loads(out.split("figures: ", 1)[1])
    assert figures["sim_20s"] > 0 and figures["sim_ratio"] > 0
    for log in ("default", "fast", "json", "decimated"):
        assert figures[f"mcap_{log}"]["write_s"] > 0 and figures[f"mcap_{log}"]["bytes"] > 0
    # the decimated log is smaller than the full-rate one, JSON bigger than CDR
    assert figures["mcap_decimated"]["bytes"] < figures["mcap_default"]["bytes"] < figures["mcap_json"]["bytes"]
    assert "run_per_sim_s" in figures, figures.get("failures")


def test_bench_reports_a_failing_command_and_goes_on(tmp_path):
    sys.path.insert(0, str(BENCH.parent))
    try:
        import bench
    finally:
        sys.path.remove(str(BENCH.parent))
    figures: dict = {}
    assert bench.cli(["run", "no_such_key=1", "hydra.run.dir=x"], tmp_path, figures, "bad run") is None
    assert figures["failures"][0].startswith("bad run: exit 2")
    assert bench.median_of(lambda: None, 3)[0] >= 0
