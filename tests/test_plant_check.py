"""nhmr_exp.report.plant_check: the plant check's table, rankings and report section on a
synthetic sweep (the ranking logic, no simulation)."""

from __future__ import annotations

import math

from fake_runs import frame_of, job_record

from nhmr_exp.report import plant_check as pc
from nhmr_exp.report.section import Section, Sweep


def _frame(values):
    """rows: (plant, friction or nan, controller, l2.eta1, l2.eta2, l2.pos or nan, status)."""
    records = []
    for plant, fr, ctrl, e1, e2, pos, status in values:
        metrics = {
            "plant.friction": fr,
            "l2.eta1": e1,
            "l2.eta2": e2,
            "l2.pos": pos,
            "slip.right_rms": 0.0,
            "slip.left_rms": 0.0,
        }
        records.append(job_record(ctrl, metrics, status=status, sweep_params={"plant": plant}))
    return frame_of(records)


def test_plant_check_says_which_ranking_survives(tmp_path):
    nan = math.nan
    paper = [
        ("lagrange", nan, "fosmc_rbf", 0.01, 0.006, nan, "completed"),
        ("lagrange", nan, "fosmc_rbf_nochi", 0.012, 0.007, nan, "completed"),
        ("lagrange", nan, "smc_rbf", 0.02, 0.011, nan, "completed"),
        ("mujoco", 1.0, "fosmc_rbf", 0.01, 0.008, nan, "completed"),  # eta2 order broken
        ("mujoco", 1.0, "fosmc_rbf_nochi", 0.012, 0.007, nan, "completed"),
        ("mujoco", 1.0, "smc_rbf", 0.02, 0.011, nan, "completed"),
    ]
    eight = [
        ("lagrange", nan, "fosmc_rbf", 0.01, 0.01, 0.005, "completed"),
        ("lagrange", nan, "ctc_pd", 0.01, 0.01, 0.012, "completed"),
        ("mujoco", 1.0, "fosmc_rbf", 0.01, 0.01, 0.006, "completed"),
        ("mujoco", 1.0, "ctc_pd", 0.01, 0.01, 0.013, "completed"),
        ("mujoco_mu01", 0.1, "fosmc_rbf", 0.01, 0.01, 0.5, "diverged"),  # a diverged run ranks last
        ("mujoco_mu01", 0.1, "ctc_pd", 0.01, 0.01, 0.3, "completed"),
    ]
    frame = _frame(paper + eight)
    table = pc.plant_check_table(frame)
    ranks = {(r["scenario"], r["plant"]): r["holds"] for r in pc.rankings(table)}
    assert ranks == {
        ("paper", "lagrange"): True,
        ("paper", "mujoco"): False,
        ("figure-eight", "lagrange"): True,
        ("figure-eight", "mujoco"): True,
        ("figure-eight", "mujoco_mu01"): False,
    }
    text = pc.report_section(Sweep(frame=frame, out=tmp_path)).markdown
    assert "Plant check" in text and (tmp_path / "plant_check.csv").is_file()
    md = (tmp_path / "plant_check.md").read_text()
    assert "**does not survive** on mujoco, μ = 1." in md  # Table 1's order
    assert "survives on mujoco, μ = 1; **does not survive** on mujoco_mu01, μ = 0.1." in md  # the Cartesian order
    assert (tmp_path / "plant_check_friction.png").is_file()
    assert pc.report_section(Sweep(frame=frame.assign(**{"param.plant": "lagrange"}), out=tmp_path / "x")) == Section()
