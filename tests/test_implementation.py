"""The implementation study's verdict (nhmr_exp.report.implementation): each fractional controller
against the best integer-order baseline of each setting, counted; and its figure."""

from __future__ import annotations

import math

import pandas as pd
import pytest
from fake_runs import batch_record, frame_of, run_metrics

from nhmr_exp.report import cartesian as rc
from nhmr_exp.report import implementation as ri


def _frame():
    """Two settings x three delays; fosmc_rbf (fractional) beats the baselines at 1 kHz only and
    diverges at 50 Hz with delay 1; ctc_pd is the best baseline, smc the other."""
    records = []
    pos = {("fosmc_rbf", "0.001"): 0.010, ("fosmc_rbf", "0.02"): 0.040, ("smc", "0.001"): 0.025,
           ("smc", "0.02"): 0.030, ("ctc_pd", "0.001"): 0.013, ("ctc_pd", "0.02"): 0.015}  # fmt: skip
    for (ctrl, dt), p in pos.items():
        runs = []
        for delay in (0, 1, 2):
            broken = ctrl == "fosmc_rbf" and dt == "0.02" and delay == 1
            frac = ctrl == "fosmc_rbf"
            metrics = run_metrics(
                energy=None,
                **{"l2.pos": p, "peak.pos": 2 * p, "sat_frac": 0.1, "rms.frac1": 0.5 * frac, "rms.frac2": 2.0 * frac},
            )
            runs.append(
                {
                    "index": delay,
                    "params": {"measurement.encoder_cpr": 1024, "robot.tau_limit": 1.0, "sim.control_delay": delay},
                    "seed": 0,
                    "status": "diverged" if broken else "completed",
                    "t_end": 8.9 if broken else 30.0,
                    "metrics": {} if broken else metrics,
                }
            )
        records.append(batch_record(ctrl, runs, duration=30.0, sweep_params={"controller": ctrl, "sim.control_dt": dt}))
    return frame_of(records)


def test_fractional_controllers_are_found_from_their_signals():
    table = rc.implementation_table(_frame())
    assert ri.fractional_controllers(table) == (["fosmc_rbf"], ["smc", "ctc_pd"])


def test_verdict_counts_the_settings_where_it_is_no_worse_than_the_best_baseline():
    table = rc.implementation_table(_frame())
    cmp = ri.comparison_table(table)
    # delay 2 is left out: 2 rates x delays 0, 1
    assert len(cmp) == 4 and set(cmp["delay"]) == {"0", "1"}
    assert set(cmp["baseline"]) == {"ctc_pd"}
    assert int(cmp["no_worse"].sum()) == 2  # 1 kHz, both delays: 0.010 <= 0.013
    fast = cmp[cmp["control_dt"] == "0.001"]
    assert fast["ratio"].tolist() == pytest.approx([0.010 / 0.013] * 2)
    bad = cmp[cmp["status"] != "completed"].iloc[0]
    assert bad["t_end"] == pytest.approx(8.9) and math.isnan(bad["ratio"]) and not bad["no_worse"]
    md = ri.comparison_markdown(cmp)
    assert "| Proposed (RBF FO-SMC) | 4 | 3 | **2** |" in md
    assert "diverged at 8.9 s" in md


def test_implementation_table_has_both_fractional_signals_and_the_time_of_a_divergence():
    table = rc.implementation_table(_frame())
    row = table[(table["controller"] == "fosmc_rbf") & (table["control_dt"] == "0.02") & (table["delay"] == "1")]
    assert row["t_end"].iloc[0] == pytest.approx(8.9)
    md = rc.implementation_markdown(table)
    assert "RMS ‖frac1‖" in md and "diverged at 8.9 s" in md


def test_without_an_integer_order_baseline_there_is_no_verdict():
    table = rc.implementation_table(_frame()[lambda f: f["controller"] == "fosmc_rbf"])
    assert not len(ri.comparison_table(table))


def test_section_writes_its_table_and_figure(tmp_path):
    table = rc.implementation_table(_frame())
    md = ri.verdict_section(table, tmp_path, ["png"])
    assert "No worse than the best baseline" in (tmp_path / "implementation_vs_baselines.md").read_text()
    assert "![L² pos per setting and controller](implementation_l2.png)" in md
    assert (tmp_path / "implementation_l2.png").stat().st_size > 5_000
    csv = pd.read_csv(tmp_path / "implementation_vs_baselines.csv")
    assert len(csv) == 4
