"""Planar references, planar metrics, the report module of the Cartesian / implementation
studies, and both studies end to end in reduced size (app multirun, then build_report)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import QUIET, assert_paper_style
from fake_runs import frame_of, job_record

from nhmr_exp.model.metrics import planar_metrics
from nhmr_exp.model.signals import SIGNALS, SimulationResult
from nhmr_exp.model.trajectories import CircleXY, LaneChange, LemniscateXY, LineStep
from nhmr_exp.report import cartesian as rc

PLANAR = [
    CircleXY(),
    CircleXY(radius=2.0, omega=-0.3, cx=1.0, cy=-1.0, phase=0.4),
    LemniscateXY(),
    LaneChange(),
    LaneChange(width=-0.5, t_start=1.0, duration=2.0),
]


@pytest.mark.parametrize("traj", PLANAR, ids=lambda t: type(t).__name__)
def test_planar_derivatives_are_consistent(traj):
    t = np.linspace(0.0, 12.0, 24001)
    h = t[1] - t[0]
    p = traj.evaluate_planar(t)
    x, y, th, v, w, vd, wd = p.T
    inner = slice(2, -2)
    ok = np.ones(t.size, bool)
    if isinstance(traj, LaneChange):  # omega_r' jumps at the ends of the manoeuvre
        ok &= (np.abs(t - traj.t_start) > 0.01) & (np.abs(t - traj.t_start - traj.duration) > 0.01)
    sel = ok[inner]
    # the path moves along its heading at v_r, turning at omega_r
    np.testing.assert_allclose(np.gradient(x, h)[inner], (v * np.cos(th))[inner], atol=1e-6)
    np.testing.assert_allclose(np.gradient(y, h)[inner], (v * np.sin(th))[inner], atol=1e-6)
    np.testing.assert_allclose(np.gradient(th, h)[inner][sel], w[inner][sel], atol=1e-6)
    np.testing.assert_allclose(np.gradient(v, h)[inner][sel], vd[inner][sel], atol=1e-5)
    np.testing.assert_allclose(np.gradient(w, h)[inner][sel], wd[inner][sel], atol=1e-4)
    # the reduced reference [s, theta] of guidance=none: ds/dt = v_r
    rv, rvd, _ = traj.evaluate(t)
    np.testing.assert_allclose(np.gradient(rv[:, 0], h)[inner], rvd[inner, 0], atol=1e-6)
    assert rv[0, 0] == 0.0 and np.all(v > 0)


def test_circle_and_lemniscate_closed_forms():
    c = CircleXY(radius=1.0, omega=0.5)
    p = c.evaluate_planar(np.array([0.0, math.pi]))
    np.testing.assert_allclose(p[0, :5], [0.0, 0.0, 0.0, 0.5, 0.5], atol=1e-15)
    np.testing.assert_allclose(p[1, :3], [1.0, 1.0, math.pi / 2], atol=1e-12)  # a quarter turn later
    g = LemniscateXY(a=1.5, omega=0.3)
    assert g.evaluate_planar(np.array([0.0]))[0, 2] == pytest.approx(math.pi / 4)
    lap = 2 * math.pi / 0.3
    np.testing.assert_allclose(g.evaluate_planar(np.array([lap]))[0, :2], [0.0, 0.0], atol=1e-12)


def test_line_step_jumps_laterally_only():
    ls = LineStep(speed=0.5, offset=0.2, t_step=5.0, heading=0.3)
    p = ls.evaluate_planar(np.array([4.999, 5.0]))
    jump = p[1, :2] - p[0, :2] - 0.001 * 0.5 * np.array([math.cos(0.3), math.sin(0.3)])
    np.testing.assert_allclose(jump, 0.2 * np.array([-math.sin(0.3), math.cos(0.3)]), atol=1e-12)
    assert np.all(p[:, 2] == 0.3) and np.all(p[:, 4] == 0.0)


def _result(x, y, th, xr, yr, thr):
    n = len(x)
    sig = {name: np.zeros(n) for name in SIGNALS}
    sig["time"] = np.linspace(0.0, 1.0, n)
    for k, v in dict(x=x, y=y, theta=th, x_ref=xr, y_ref=yr, theta_ref=thr).items():
        sig[k] = np.asarray(v, dtype=float)
    return SimulationResult(
        signals=sig,
        status="completed",
        reason="",
        t_end=1.0,
        dt=1.0 / (n - 1),
        duration=1.0,
        reduction="v_omega",
        controller="X",
        info={"planar": True},
    )


def test_planar_metrics_closed_form():
    n = 11
    # reference heading pi/2 (along +y); robot 3 cm behind and 4 cm to the right, 0.1 rad off
    res = _result(
        np.full(n, 0.04),
        np.full(n, -0.03),
        np.full(n, math.pi / 2 - 0.1),
        np.zeros(n),
        np.zeros(n),
        np.full(n, math.pi / 2),
    )
    m = planar_metrics(res)
    assert m["l2.pos"] == pytest.approx(0.05)
    assert m["l2.longitudinal"] == pytest.approx(0.03)
    assert m["l2.lateral"] == pytest.approx(0.04)
    assert m["l2.heading"] == pytest.approx(0.1)
    assert m["peak.pos"] == pytest.approx(0.05)


def _frame_rows():
    records = []
    for ctrl, pos in (("fosmc_rbf", 0.005), ("smc", 0.03)):
        for dt in ("0.001", "0.02"):
            for cpr in ("0", "1024"):
                broken = ctrl == "fosmc_rbf" and dt == "0.02" and cpr == "1024"
                params = {
                    "sim.control_dt": dt,
                    "measurement.encoder_cpr": cpr,
                    "robot.tau_limit": "None",
                    "trajectory": "eight_xy",
                }
                metrics = {
                    "l2.pos": pos,
                    "peak.pos": 2 * pos,
                    "sat_frac": 0.0,
                    "rms.frac2": 1.0,
                    "peak_tau": 2.0,
                    "energy": 1.0,
                    "l2.lateral": pos,
                    "l2.longitudinal": 0.0,
                    "l2.heading": 0.01,
                }
                records.append(
                    job_record(ctrl, metrics, status="diverged" if broken else "completed", sweep_params=params)
                )
    return frame_of(records)


def test_implementation_table_says_where_each_controller_breaks():
    frame = _frame_rows()
    assert rc.is_implementation(frame) and rc.is_planar(frame)
    table = rc.implementation_table(frame)
    assert len(table) == 8
    assert table["broken"].sum() == 1
    md = rc.implementation_markdown(table)
    assert "holds in 3 of 4 configurations; breaks at: 50 Hz, 1024 cpr, no limit" in md
    assert "holds in 4 of 4 configurations" in md


def test_cartesian_table_groups_by_trajectory_and_controller():
    frame = _frame_rows().drop(columns=["param.sim.control_dt", "param.measurement.encoder_cpr"])
    frame = frame[frame["status"] == "completed"]
    assert not rc.is_implementation(frame)
    table = rc.cartesian_table(frame)
    assert list(table["controller"]) == ["fosmc_rbf", "smc"]
    assert table.loc[0, "l2.pos"] == pytest.approx(0.005)


def test_the_xy_figure_has_the_paper_figures_style(tmp_path, saved_figures):
    t = np.linspace(0.0, 4.0, 200)
    paths = {}
    for traj, radius in (("eight_xy", 1.0), ("circle_xy", 2.0)):
        ref = {"t": t.tolist(), "x_ref": (radius * np.sin(t)).tolist(), "y_ref": (radius * np.cos(t)).tolist()}
        paths[traj] = {
            c: {**ref, "x": (radius * np.sin(t) + k * 0.01).tolist(), "y": (radius * np.cos(t)).tolist()}
            for k, c in enumerate(("fosmc_rbf", "smc_rbf"))
        }
    files = rc.xy_figure(paths, tmp_path, ["png", "pdf"])
    assert [p.name for p in files] == ["cartesian_xy.png", "cartesian_xy.pdf"]
    (figure,) = saved_figures
    assert_paper_style(figure, files, ["fosmc_rbf", "smc_rbf"])
    assert {"circle", "figure-eight"} <= set(figure["titles"])  # the references in words, in rows
    assert figure["size"][1] > figure["size"][0]


def _app(args, tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "nhmr_exp.app", "-m", *args, *QUIET],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]


@pytest.mark.slow  # end to end (sweeps, subprocesses, reports): CI runs it in make test-slow
def test_cartesian_experiment_end_to_end(tmp_path):
    from nhmr_exp.report import build_report

    sweep = tmp_path / "cart"
    _app(
        [
            "experiment=cartesian",
            "controller=fosmc_rbf,ctc_pd",
            "trajectory=eight_xy,line_step",
            "sim.duration=1.0",
            f"hydra.sweep.dir={sweep}",
        ],
        tmp_path,
    )
    recs = [json.loads(p.read_text()) for p in sorted(sweep.glob("*/metrics.json"))]
    assert len(recs) == 4 and all(r["status"] == "completed" for r in recs)
    assert all(len(r["path"]["x"]) == len(r["path"]["x_ref"]) > 100 for r in recs)
    report = build_report(sweep, formats=("png",))
    out = Path(report).parent
    md = (out / "cartesian.md").read_text()
    assert md.count("`eight_xy`") == 2 and md.count("`line_step`") == 2
    assert (out / "cartesian_xy.png").stat().st_size > 10_000
    assert "## Cartesian tracking" in Path(report).read_text()


@pytest.mark.slow  # end to end (sweeps, subprocesses, reports): CI runs it in make test-slow
def test_implementation_experiment_end_to_end(tmp_path):
    from nhmr_exp.report import build_report

    sweep = tmp_path / "impl"
    _app(
        [
            "experiment=implementation",
            "controller=fosmc_rbf,fosmc_rbf_hw,smc",
            "sim.control_dt=1e-3,2e-2",
            "batch.axes.measurement.encoder_cpr=[0,1024]",
            "batch.axes.sim.control_delay=[1]",
            "sim.duration=1.0",
            f"hydra.sweep.dir={sweep}",
        ],
        tmp_path,
    )
    recs = [json.loads(p.read_text()) for p in sorted(sweep.glob("*/metrics.json"))]
    assert len(recs) == 6 and all(len(r["runs"]) == 4 for r in recs)  # 2 encoders x 2 torque limits x 1 delay
    report = build_report(sweep, formats=("png",))
    md = (Path(report).parent / "implementation.md").read_text()
    assert md.count("| Proposed (RBF FO-SMC) |") == 8
    assert "Where each controller breaks" in md
    verdict = (Path(report).parent / "implementation_vs_baselines.md").read_text()
    assert "| Proposed, implementable (integral surface, Oustaloup, anti-windup) | 8 |" in verdict
    assert (Path(report).parent / "implementation_l2.png").is_file()
