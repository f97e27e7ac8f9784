"""Start-up treatments, the trade-off and the long horizon, on synthetic sweep folders."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from nhmr_exp.report import plots, studies
from nhmr_exp.report.jobs import find_jobs, metrics_frame
from nhmr_exp.report.tables import build_report

# L2 eta1, L2 eta2, peak tau, energy as measured in the cross-check (PAPER-NOTES / issue 15)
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


def _write(root: Path, rel: str, rec: dict) -> None:
    (root / rel).mkdir(parents=True, exist_ok=True)
    (root / rel / "metrics.json").write_text(json.dumps(rec), encoding="utf-8")


def _rec(ctrl, params, l1, l2, peak, energy, status="completed", t_end=20.0, duration=20.0):
    return {
        "status": status,
        "reason": "",
        "controller": ctrl,
        "reduction": "y_theta",
        "seed": 0,
        "duration": duration,
        "t_end": t_end,
        "sweep_params": params,
        "metrics": {}
        if status != "completed"
        else {
            "l2.eta1": l1,
            "l2.eta2": l2,
            "peak_tau.right": peak,
            "peak_tau.left": peak,
            "peak_tau": peak,
            "energy": energy,
            "chattering.right": energy / 2,
            "chattering.left": energy / 2,
        },
    }


def _definitions_sweep(root: Path) -> Path:
    for k, ((d, c), v) in enumerate(DEFS.items()):
        _write(root, str(k), _rec(c, {"gains.definition": d}, *v))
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
            _write(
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
    assert list(table["adaptation"][:4]) == list(studies.ADAPTATION_ORDER)
    assert "**diverged**" in text
    assert (root / "report" / "long_mu_hat.png").is_file() and (root / "report" / "long_peak_tau.png").is_file()


def test_window_peaks_closed_form():
    t = np.linspace(0.0, 30.0, 3001)
    starts, peaks = plots._window_peaks(t, t, 10.0)
    np.testing.assert_allclose(starts, [0.0, 10.0, 20.0, 30.0])
    np.testing.assert_allclose(peaks, [9.99, 19.99, 29.99, 30.0])
