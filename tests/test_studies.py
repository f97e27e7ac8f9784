"""nhmr_exp.report.studies (and the sections of nhmr_exp.report.outputs that write them): start-up
treatments, the trade-off and the long horizon, on synthetic sweep folders."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from fake_runs import batch_record, job_record, run_metrics, write_job

from nhmr_exp.report import studies, study_plots
from nhmr_exp.report.jobs import find_jobs, metrics_frame
from nhmr_exp.report.tables import build_report

# L2 eta1, L2 eta2, peak tau, energy as measured in the cross-check (PAPER-NOTES)
DEFS = {
    ("ramped", "smc_rbf"): (0.0197, 0.0110, 1.2, 5.0),
    ("ramped", "fosmc_rbf_nochi"): (0.0150, 0.0090, 1.3, 8.1),
    ("ramped", "fosmc_rbf"): (0.0130, 0.0085, 1.52, 18.0),
    ("caputo", "smc_rbf"): (0.0197, 0.0110, 1.2, 5.0),
    ("caputo", "fosmc_rbf_nochi"): (0.0340, 0.0170, 1.3, 8.0),
    ("caputo", "fosmc_rbf"): (0.0358, 0.0173, 1.5, 17.0),
    ("gl", "smc_rbf"): (0.0197, 0.0110, 1.2, 5.0),
    ("gl", "fosmc_rbf_nochi"): (0.01336, 0.00642, 900.0, 50.0),
    ("gl", "fosmc_rbf"): (0.01491, 0.01087, 5928.0, 300.0),
}


def _rec(ctrl, params, l1, l2, peak, energy, status="completed", t_end=20.0, duration=20.0):
    """A job of the studies' sweeps: no metrics unless it completed, chattering energy / 2 per wheel."""
    values = run_metrics((l1, l2), peak=peak, energy=energy, chattering=(energy / 2, energy / 2))
    return job_record(
        ctrl,
        values if status == "completed" else {},
        status=status,
        sweep_params=params,
        t_end=t_end,
        duration=duration,
    )


def _definitions_sweep(root: Path) -> Path:
    for k, ((d, c), v) in enumerate(DEFS.items()):
        write_job(root, str(k), _rec(c, {"gains.definition": d}, *v))
    return root


def test_definitions_table_and_sentence(tmp_path):
    frame = metrics_frame(find_jobs(_definitions_sweep(tmp_path)))
    table = studies.definitions_table(frame)
    assert list(table["definition"]) == ["ramped"] * 3 + ["caputo"] * 3 + ["gl"] * 3
    assert {"L2_eta1", "L2_eta2", "peak_tau", "energy", "chattering"} <= set(table.columns)
    sentence = studies.definitions_sentence(table)
    assert "holds under `ramped` only" in sentence
    assert "under `caputo` the integer-order stand-in beats" in sentence
    assert "under `gl` the proposed controller loses to its Δ = 0 variant" in sentence and "5.93e+03 N·m" in sentence


def test_report_of_paper_sweep_uses_ramped_for_table1_and_writes_definitions(tmp_path):
    root = _definitions_sweep(tmp_path / "sw")
    text = build_report(root, formats=("png",)).read_text()
    out = root / "report"
    t1 = pd.read_csv(out / "table1.csv")
    assert len(t1) == 3 and t1["n"].tolist() == [1, 1, 1]  # ramped only
    assert abs(t1.loc[t1["controller"] == "fosmc_rbf", "L2_eta1"].iloc[0] - 0.0130) < 1e-12
    assert len(pd.read_csv(out / "definitions.csv")) == 9 and (out / "definitions.md").is_file()
    assert "holds under `ramped` only" in text and "Chattering" in (out / "definitions.md").read_text()


def test_tradeoff_marks_dominated_points():
    frame = pd.DataFrame(
        {
            "job": ["a", "b", "c"],
            "run": -1,
            "controller": ["smc_rbf", "fosmc_rbf", "mine"],
            "status": "completed",
            "reason": "",
            "reduction": "y_theta",
            "t_end": 20.0,
            "duration": 20.0,
            "seed": 0,
            "l2.eta1": [0.02, 0.01, 0.03],
            "l2.eta2": [0.02, 0.01, 0.03],
            "peak_tau": [1.0, 1.0, 1.0],
            "energy": [5.0, 10.0, 12.0],
            "chattering.right": [1.0, 1.0, 2.0],
            "chattering.left": [1.0, 1.0, 2.0],
        }
    )
    table = studies.tradeoff_table(frame).set_index("controller")
    # "mine" is worse than fosmc_rbf on everything; smc_rbf and fosmc_rbf trade L2 for energy
    assert table.loc["mine", "dominated"] and table.loc["mine", "dominated_energy_eta1"]
    assert not table.loc["smc_rbf", "dominated"] and not table.loc["fosmc_rbf", "dominated_energy_eta1"]
    assert table.loc["smc_rbf", "dominated_chattering_eta1"]  # same chattering, worse L2


def test_long_horizon_table_and_figures(tmp_path):
    root = tmp_path / "lh"
    k = 0
    for c in ("fosmc_rbf_nochi", "fosmc_rbf"):
        for a in studies.ADAPTATION_ORDER:
            div = c == "fosmc_rbf" and a == "paper"
            write_job(
                root,
                str(k),
                _rec(
                    c,
                    {"gains.adaptation": a},
                    0.01,
                    0.01,
                    1.5,
                    10.0,
                    status="diverged" if div else "completed",
                    t_end=169.0 if div else 200.0,
                    duration=200.0,
                ),
            )
            (root / str(k) / "run.mcap").write_bytes(b"x")
            k += 1

    class Run:
        complete, note = True, ""

        def __init__(self, path):
            t = np.linspace(0.0, 169.0 if "7" in str(path.parent.name) else 200.0, 2001)
            grow = "4" == path.parent.name
            self.signals = {
                "time": t,
                "mu_hat": np.exp(0.05 * t) if grow else 1 + 0 * t,
                "tau_right": np.sin(t) * (np.exp(0.03 * t) if grow else 1),
                "tau_left": 0 * t,
                "eta1": 0 * t,
                "eta2": 0 * t,
            }

    text = build_report(root, loader=Run, formats=("png",)).read_text()
    table = pd.read_csv(root / "report" / "long_horizon.csv", keep_default_na=False)
    row = table[(table["controller"] == "fosmc_rbf") & (table["adaptation"] == "paper")].iloc[0]
    assert row["status"] == "diverged" and float(row["t_diverged"]) == 169.0
    assert list(table["adaptation"][: len(studies.ADAPTATION_ORDER)]) == list(studies.ADAPTATION_ORDER)
    assert "**diverged**" in text
    assert (root / "report" / "long_mu_hat.png").is_file() and (root / "report" / "long_peak_tau.png").is_file()
    settling = pd.read_csv(root / "report" / "long_horizon_settling.csv", keep_default_na=False)
    assert len(settling) == 2 * len(studies.ADAPTATION_ORDER) - 1  # the diverged run has none
    grows = settling[
        (settling["controller"] == "fosmc_rbf_nochi") & (settling["adaptation"] == studies.ADAPTATION_ORDER[4])
    ]
    assert float(grows["max_mu_hat"].iloc[0]) > 1.1  # exp(0.05 t): far past its target
    assert "(≤ 1.25)" in (root / "report" / "long_horizon_settling.md").read_text()


def test_window_peaks_closed_form():
    t = np.linspace(0.0, 30.0, 3001)
    starts, peaks = study_plots._window_peaks(t, t, 10.0)
    np.testing.assert_allclose(starts, [0.0, 10.0, 20.0, 30.0])
    np.testing.assert_allclose(peaks, [9.99, 19.99, 29.99, 30.0])


def test_window_stats_closed_form():
    t = np.arange(0.0, 900.0 + 1e-9, 0.5)  # three 300-s windows; t = 900 closes the last one
    frame = pd.DataFrame(
        {
            "time": t,
            "eta1": np.where(t < 300, 2.0, np.where(t < 600, -3.0, 0.5)) * np.sign(np.sin(7.1 * t) + 0.01),
            "eta2": 0.1 + 0 * t,
            "tau_right": np.where(t < 600, 1.0, -4.0) + 0 * t,
            "tau_left": 0 * t,
            "w_hat_norm": t / 100.0,
            "mu_hat": np.minimum(t, 450.0),
        }
    )
    win = studies.window_stats(frame)
    np.testing.assert_allclose(win["t_start"], [0.0, 300.0, 600.0])
    np.testing.assert_allclose(win["rms_eta1"], [2.0, 3.0, 0.5])
    np.testing.assert_allclose(win["rms_eta2"], 0.1)
    np.testing.assert_allclose(win["peak_tau"], [1.0, 1.0, 4.0])
    np.testing.assert_allclose(win["max_w_hat"], [2.995, 5.995, 9.0])
    np.testing.assert_allclose(win["max_mu_hat"], [299.5, 450.0, 450.0])
    # tau_right jumps once by 5 N m at t = 600 (the third window's first sample), tau_left is flat
    np.testing.assert_allclose(win["chattering"], [0.0, 0.0, 0.0])
    assert studies.window_max(frame, "eta1", 300, 600, "rms") == 3.0
    assert studies.window_max(frame, "tau", 0, 900.001) == 4.0


def test_still_adapting_marks_growth_over_the_last_window():
    def win(w, mu):
        n = len(w)
        return pd.DataFrame(
            {"t_start": 300.0 * np.arange(n), "t_end": 300.0 * np.arange(1, n + 1), "max_w_hat": w, "max_mu_hat": mu}
        )

    flat = [5.0] * 12
    assert not studies.still_adapting(win(flat, flat))
    assert studies.still_adapting(win(flat[:-1] + [5.6], flat))  # 1.12x the second half's max
    assert not studies.still_adapting(win(flat[:-1] + [5.4], flat))  # 1.08x
    assert studies.still_adapting(win(flat, flat[:-1] + [6.0]))
    # growth in the first half alone does not count
    assert not studies.still_adapting(win([1.0, 2.0, 3.0, 4.0, 5.0, 5.0] + flat[:6], flat))


def test_long_horizon_report_reads_batched_runs(tmp_path):
    root = tmp_path / "lh"
    laws = list(studies.ADAPTATION_ORDER)
    runs = []
    for i, a in enumerate(laws):
        div = a == "paper"
        runs.append(
            {
                "index": i,
                "params": {"gains.adaptation": a},
                "status": "diverged" if div else "completed",
                "t_end": 169.4 if div else 3600.0,
                "mcap": f"run-{i}.mcap",
                "metrics": _rec("fosmc_rbf", {}, 0.01, 0.01, 1.5, 10.0)["metrics"] if not div else {},
            }
        )
    write_job(root, "0", batch_record("fosmc_rbf", runs, duration=3600.0))
    for i in range(len(laws)):
        (root / "0" / f"run-{i}.mcap").write_bytes(b"x")

    class Run:
        complete, note = True, ""

        def __init__(self, path):
            i = int(path.stem.split("-")[1])
            t = np.arange(0.0, (169.4 if i == 0 else 3600.0), 1.0)
            grow = laws[i] == "deadzone"  # still adapting: W_hat grows by 1.5x over the last window
            self.signals = {
                "time": t,
                "mu_hat": 1 + 0 * t,
                "w_hat_norm": np.where((t >= 3300) & grow, 1.5, 1.0),
                "tau_right": np.sin(t),
                "tau_left": 0 * t,
                "eta1": 0.01 + 0 * t,
                "eta2": 0 * t,
            }

    text = build_report(root, loader=Run, formats=("png",)).read_text()
    table = pd.read_csv(root / "report" / "long_horizon.csv", keep_default_na=False)
    assert list(table["adaptation"]) == laws
    flags = dict(zip(table["adaptation"], table["still_adapting"].astype(str)))
    assert flags["deadzone"] == "True" and flags["sigma"] == "False" and flags["paper"] == ""
    assert "**still adapting**" in text and "**diverged**" in text
    win = pd.read_csv(root / "report" / "long_horizon_windows.csv")
    assert len(win[win["adaptation"] == "sigma"]) == 12
    for stem in ("long_w_hat", "long_mu_hat", "long_rms_eta1", "long_peak_tau"):
        assert (root / "report" / f"{stem}.png").is_file()


def test_settling_ratios_closed_form():
    # an hour at 1 Hz: eta1 = 1 until 3300 s then 2 (RMS ratio 2); W_hat = t (max ratio 3600/2700);
    # mu_hat constant (1); tau peaks 4 in 100-400 s and 2 at the end (0.5)
    t = np.arange(0.0, 3600.0 + 0.5, 1.0)
    frame = pd.DataFrame(
        {
            "time": t,
            "eta1": np.where(t >= 3300, 2.0, 1.0),
            "w_hat_norm": t,
            "mu_hat": np.ones_like(t),
            "tau_right": np.where((t >= 200) & (t < 201), 4.0, np.where(t >= 3500, 2.0, 1.0)),
            "tau_left": np.zeros_like(t),
        }
    )
    r = studies.settling_ratios(frame, 3600.0)
    assert r["rms_eta1"] == pytest.approx(2.0)
    assert r["max_w_hat"] == pytest.approx(3600.0 / 2699.0)
    assert r["max_mu_hat"] == pytest.approx(1.0)
    assert r["peak_tau"] == pytest.approx(0.5)
    # a shorter run: the windows follow its horizon (quarters of 1000 s here)
    r = studies.settling_ratios(frame[frame["time"] <= 1000.0], 1000.0)
    assert r["max_w_hat"] == pytest.approx(1000.0 / 749.0)
