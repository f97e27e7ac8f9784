"""Monte-Carlo robustness and sensitivity: plant mismatch, statistics, ranking, the bundles end to end."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from fake_runs import job_record, run_metrics, write_sweep

import nhmr_exp
from nhmr_exp.experiment import build
from nhmr_exp.model.robot import make_robot
from nhmr_exp.report.tables import (
    build_report,
    extra_outputs,
    find_jobs,
    metrics_frame,
    param_summary,
    ranking_table,
    robustness_table,
    t_interval,
)

TINY = ["sim.duration=1", "sim.steady_state_from=0.5"]
VARIANTS = ("smc_rbf", "fosmc_rbf_nochi", "fosmc_rbf")


def _compose(overrides):
    return nhmr_exp.compose(overrides)


# --------------------------------------------------------------------------
# plant mismatch: make_robot(mass_scale=, inertia_scale=, h_scale=)
# --------------------------------------------------------------------------


def test_scales_apply_to_the_base_parameters_and_to_the_payload_change():
    robot = make_robot(
        m=10.0,
        inertia=5.0,
        h=0.1,
        changes=[{"time": 10.0, "m": 12.0, "inertia": 6.0}],
        mass_scale=1.2,
        inertia_scale=0.8,
        h_scale=1.5,
    )
    p0, p1 = robot.params_at(0.0), robot.params_at(10.0)
    assert (p0.m, p0.inertia, p0.h) == pytest.approx((12.0, 4.0, 0.15))
    assert (p1.m, p1.inertia, p1.h) == pytest.approx((14.4, 4.8, 0.15))  # h unchanged by the payload
    assert (p0.r, p0.b) == (0.05, 0.5)  # geometry is not scaled
    default = make_robot(changes=[{"time": 10.0, "m": 12.0}])
    assert (default.params.m, default.changes[0].m) == (10.0, 12.0)


@pytest.mark.parametrize(
    "key,value", [("mass_scale", 0.0), ("inertia_scale", -1.0), ("h_scale", float("nan")), ("mass_scale", float("inf"))]
)
def test_scales_must_be_positive_and_the_error_names_the_key(key, value):
    with pytest.raises(ValueError) as err:
        make_robot(**{key: value})
    msg = str(err.value)
    assert msg.startswith(f"robot.{key}=") and "> 0" in msg and "\n" not in msg


def test_bad_scale_from_the_cli_is_one_line_exit_2(cli):
    res = cli("run", "experiment=robustness", "robot.mass_scale=-0.5", *TINY, "log=off")
    assert res.exit_code == 2
    assert "robot.mass_scale=-0.5: must be a finite number > 0" in res.output


def test_robustness_bundle_builds_a_mismatched_plant_with_random_offsets():
    cfg = _compose(["experiment=robustness", "robot.mass_scale=1.2", "robot.inertia_scale=0.8", "robot.h_scale=1.2"])
    exp = build(cfg)
    assert exp.robot.params.m == pytest.approx(12.0) and exp.robot.params.inertia == pytest.approx(4.0)
    assert exp.robot.params.h == pytest.approx(0.12)
    assert exp.robot.changes[0].m == pytest.approx(14.4) and exp.robot.changes[0].inertia == pytest.approx(4.8)
    assert exp.initial.offset_std == (0.02, 0.02)  # seeds also draw the initial offset
    assert not exp.log.mcap


@pytest.mark.parametrize(
    "bundle,axes,batched",
    [
        # robustness: 27 Hydra jobs (controller x amplitude x mass), each a batch of 90 simulations
        (
            "robustness",
            {"controller": 3, "disturbance.scale": 3, "robot.mass_scale": 3},
            {"seed": 10, "robot.inertia_scale": 3, "robot.h_scale": 3},
        ),
        ("alpha_sweep", {"controller": 3, "gains.alpha": 11, "seed": 3}, {}),
        ("nodes_sweep", {"controller": 3, "gains.rbf.n_nodes": 8, "seed": 3}, {}),
    ],
)
def test_bundles_sweep_the_documented_grid(compose, bundle, axes, batched):
    from hydra.core.override_parser.overrides_parser import OverridesParser

    cfg = compose([f"experiment={bundle}"], hydra=True)
    params = dict(cfg.hydra.sweeper.params)
    assert set(params) == set(axes)
    parsed = OverridesParser.create().parse_overrides([f"{k}={v}" for k, v in params.items()])
    sizes = {ov.get_key_element(): len(list(ov.sweep_string_iterator())) for ov in parsed}
    assert sizes == axes
    in_job = {k: len(v) for k, v in dict(cfg.batch.axes or {}).items()}
    assert in_job == batched
    total = math.prod(axes.values()) * math.prod(batched.values())
    if bundle == "robustness":
        assert total == 2430  # the full grid of the issue
    if bundle == "alpha_sweep":
        alphas = [float(a) for a in str(params["gains.alpha"]).split(",")]
        assert all(0 < a < 1 for a in alphas)  # the open interval the controllers accept


# --------------------------------------------------------------------------
# statistics
# --------------------------------------------------------------------------


def test_t_interval_matches_the_textbook_value():
    lo, hi = t_interval([1.0, 2.0, 3.0, 4.0, 5.0])
    half = 2.7764451051977987 * math.sqrt(2.5) / math.sqrt(5)  # t(0.975, 4) s / sqrt(n)
    assert (lo, hi) == pytest.approx((3.0 - half, 3.0 + half), rel=1e-12)
    assert t_interval([2.0, 2.0, 2.0]) == (2.0, 2.0)
    assert all(math.isnan(x) for x in t_interval([1.0]))
    assert t_interval([1.0, np.nan, 3.0]) == pytest.approx(t_interval([1.0, 3.0]))


def _record(ctrl, seed, l2, status="completed", params=None, peak=1.0):
    """A job of seed ``seed`` (swept) with L² = ``l2`` (no metrics when it is None)."""
    metrics = {} if l2 is None else run_metrics(l2, peak=peak, peak_left=-0.5 * peak, energy=1.0)
    return job_record(
        ctrl,
        metrics,
        status=status,
        reason="" if status == "completed" else status,
        seed=seed,
        sweep_params={"seed": str(seed), **(params or {})},
    )


# L2 per (scale, seed, controller): at scale 1 the paper's order holds on seeds 0 and 1 (both
# components), fails on eta2 at seed 2; at scale 2 smc_rbf diverges on seed 0 (ranking still holds:
# diverged = inf), fosmc_rbf diverges on seed 1 (fails), fosmc_rbf_nochi failed on seed 2 (excluded).
L2 = {
    ("1.0", 0): {"fosmc_rbf": (1.0, 1.0), "fosmc_rbf_nochi": (2.0, 2.0), "smc_rbf": (3.0, 3.0)},
    ("1.0", 1): {"fosmc_rbf": (1.5, 1.0), "fosmc_rbf_nochi": (2.5, 2.0), "smc_rbf": (3.5, 3.0)},
    ("1.0", 2): {"fosmc_rbf": (1.0, 2.5), "fosmc_rbf_nochi": (2.0, 2.0), "smc_rbf": (3.0, 3.0)},
    ("2.0", 0): {"fosmc_rbf": (2.0, 2.0), "fosmc_rbf_nochi": (4.0, 4.0), "smc_rbf": "diverged"},
    ("2.0", 1): {"fosmc_rbf": "diverged", "fosmc_rbf_nochi": (4.0, 4.0), "smc_rbf": (6.0, 6.0)},
    ("2.0", 2): {"fosmc_rbf": (2.0, 2.0), "fosmc_rbf_nochi": "failed", "smc_rbf": (6.0, 6.0)},
}


def _robustness_records():
    out = []
    for (scale, seed), per in L2.items():
        for ctrl in VARIANTS:
            v = per[ctrl]
            params = {"disturbance.scale": scale, "robot.mass_scale": "1.2"}
            if isinstance(v, str):
                out.append(_record(ctrl, seed, None, status=v, params=params))
            else:
                out.append(_record(ctrl, seed, v, params=params, peak=v[0] * 10))
    return out


@pytest.fixture
def robust_frame(tmp_path):
    return metrics_frame(find_jobs(write_sweep(tmp_path / "sw", _robustness_records())))


def test_robustness_table_statistics_per_variant_and_condition(robust_frame):
    table = robustness_table(robust_frame)
    assert list(table["param.disturbance.scale"]) == ["1.0"] * 3 + ["2.0"] * 3  # constant params are no condition
    assert list(table["controller"]) == list(VARIANTS) * 2
    row = table[(table["param.disturbance.scale"] == "1.0") & (table["controller"] == "fosmc_rbf")].iloc[0]
    v = np.array([1.0, 1.5, 1.0])
    assert (row["n_runs"], row["n"], row["n_diverged"], row["diverged_frac"]) == (3, 3, 0, 0.0)
    assert row["L2_eta1_mean"] == pytest.approx(v.mean())
    assert row["L2_eta1_std"] == pytest.approx(v.std(ddof=1))
    assert row["L2_eta1_median"] == pytest.approx(1.0)
    assert (row["L2_eta1_ci_low"], row["L2_eta1_ci_high"]) == pytest.approx(t_interval(v))
    assert row["peak_tau_mean"] == pytest.approx(10 * v.mean())  # max(|right|, |left|)
    row = table[(table["param.disturbance.scale"] == "2.0") & (table["controller"] == "smc_rbf")].iloc[0]
    assert (row["n_runs"], row["n"], row["n_diverged"]) == (3, 2, 1)
    assert row["diverged_frac"] == pytest.approx(1 / 3)
    assert row["L2_eta2_mean"] == pytest.approx(6.0) and row["L2_eta2_std"] == 0.0
    row = table[(table["param.disturbance.scale"] == "2.0") & (table["controller"] == "fosmc_rbf_nochi")].iloc[0]
    assert (row["n"], row["n_diverged"], row["n_other"], row["diverged_frac"]) == (2, 0, 1, 0.0)


def test_ranking_counts_diverged_as_infinite_and_excludes_failed(robust_frame):
    rank = ranking_table(robust_frame).set_index("param.disturbance.scale")
    one, two, total = rank.loc["1.0"], rank.loc["2.0"], rank.loc["all"]
    assert (one["n_compared"], one["holds_eta1"], one["holds_eta2"], one["holds_both"]) == (3, 3, 2, 2)
    assert one["holds_both_frac"] == pytest.approx(2 / 3)
    assert (two["n_compared"], two["n_excluded"], two["holds_both"]) == (2, 1, 1)
    assert (total["n_compared"], total["n_excluded"], total["holds_both"]) == (5, 1, 3)
    assert total["holds_eta1_frac"] == pytest.approx(4 / 5)


def test_ranking_needs_all_three_variants(robust_frame):
    assert ranking_table(robust_frame[robust_frame["controller"] != "smc_rbf"]) is None


def test_param_summary_pools_seeds_and_other_conditions(robust_frame):
    summary = param_summary(robust_frame, "disturbance.scale")
    row = summary[(summary["value"] == 2.0) & (summary["controller"] == "fosmc_rbf")].iloc[0]
    assert (row["n_runs"], row["n"], row["L2_eta1_mean"]) == (3, 2, 2.0)
    with pytest.raises(ValueError, match="gains.alpha"):
        param_summary(robust_frame, "gains.alpha")


# --------------------------------------------------------------------------
# the report: extra outputs only for the sweeps that call for them
# --------------------------------------------------------------------------


def test_report_of_a_robustness_sweep_has_the_tables_and_figures(tmp_path):
    root = write_sweep(tmp_path / "sw", _robustness_records())
    md = build_report(root, formats=("png",))
    out = root / "report"
    for name in (
        "robustness.csv",
        "robustness.md",
        "ranking.csv",
        "ranking.md",
        "robustness_box.png",
        "l2_vs_disturbance_scale.png",
        "table1.md",
    ):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    text = md.read_text()
    for heading in (
        "## Robustness (Monte-Carlo over seeds)",
        "## How often the paper's ranking holds",
        "![robustness_box](robustness_box.png)",
        "![l2_vs_disturbance_scale](l2_vs_disturbance_scale.png)",
    ):
        assert heading in text
    assert "`robot.mass_scale=1.2`" in text  # the constant condition is stated
    assert "| **all** | 5 | 1 | 0.80 (4/5) |" in (out / "ranking.md").read_text()
    back = pd.read_csv(out / "robustness.csv")
    assert len(back) == 6 and {"L2_eta1_ci_low", "peak_tau_median", "diverged_frac"} <= set(back.columns)
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]


def test_a_table1_sweep_with_seeds_gets_no_extra_outputs(tmp_path):
    records = [_record(c, s, (1.0 + s, 2.0)) for c in VARIANTS for s in (0, 1, 2)]
    root = write_sweep(tmp_path / "sw", records)
    frame = metrics_frame(find_jobs(root))
    assert extra_outputs(frame) == {"robustness": False, "figures": {}}
    md = build_report(root, formats=("png",))
    names = {p.name for p in (root / "report").iterdir()}
    assert names == {"table1.csv", "table1.md", "table1.tex", "report.md", "tradeoff.csv", "tradeoff.png"}
    assert "Robustness" not in md.read_text()


@pytest.mark.parametrize(
    "param,values,stem",
    [
        ("gains.alpha", ("0.2", "0.8"), "sensitivity_alpha"),
        ("gains.rbf.n_nodes", ("3", "7", "15"), "sensitivity_nodes"),
    ],
)
def test_a_sensitivity_sweep_gets_its_figure_only(tmp_path, param, values, stem):
    records = [_record(c, 0, (1.0 + i, 2.0), params={param: v}) for c in VARIANTS for i, v in enumerate(values)]
    root = write_sweep(tmp_path / "sw", records)
    assert extra_outputs(metrics_frame(find_jobs(root))) == {"robustness": False, "figures": {param: stem}}
    md = build_report(root, formats=("png", "pdf"))
    out = root / "report"
    assert (out / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / f"{stem}.pdf").read_bytes()[:5] == b"%PDF-"
    assert f"![{stem}]({stem}.png)" in md.read_text()
    assert not (out / "robustness.md").exists()


# --------------------------------------------------------------------------
# the three bundles end to end through the CLI (tiny sizes)
# --------------------------------------------------------------------------


@pytest.mark.slow  # end to end with reports (~30-80 s): CI runs it in make test-slow
def test_robustness_bundle_end_to_end(cli, tmp_path):
    res = cli(
        "sweep",
        "experiment=robustness",
        "seed=0,1",
        "disturbance.scale=0.5,2.0",
        "robot.mass_scale=1.2",
        "robot.inertia_scale=1.0",
        "robot.h_scale=0.8",
        *TINY,
        "hydra.sweep.dir=rob",
    )
    assert res.exit_code == 0, res.output
    jobs = find_jobs(tmp_path / "rob")
    assert len(jobs) == 12 and {j.status for j in jobs} == {"completed"}
    # seeds give different disturbance realisations and initial offsets: same variant and condition, other seed
    frame = metrics_frame(jobs)
    sub = frame[(frame["controller"] == "fosmc_rbf") & (frame["param.disturbance.scale"] == "2.0")]
    assert sub["l2.eta1"].nunique() == 2
    rob = pd.read_csv(tmp_path / "rob" / "report" / "robustness.csv")
    assert len(rob) == 6 and (rob["n"] == 2).all()
    stronger = rob.groupby("param.disturbance.scale")["L2_eta1_mean"].mean()
    assert stronger[2.0] > stronger[0.5]  # a larger disturbance gives a larger error
    rank = pd.read_csv(tmp_path / "rob" / "report" / "ranking.csv")
    assert rank["n_compared"].iloc[-1] == 4
    for name in ("robustness_box.png", "l2_vs_disturbance_scale.png", "report.md"):
        assert (tmp_path / "rob" / "report" / name).is_file()


@pytest.mark.slow  # end to end with reports (~30-80 s): CI runs it in make test-slow
def test_alpha_and_nodes_bundles_end_to_end(cli, tmp_path):
    res = cli(
        "sweep",
        "experiment=alpha_sweep",
        "gains.alpha=0.2,0.4",
        "seed=0",
        "controller=smc_rbf,fosmc_rbf",
        *TINY,
        "hydra.sweep.dir=alpha",
    )
    assert res.exit_code == 0, res.output
    frame = metrics_frame(find_jobs(tmp_path / "alpha"))
    assert len(frame) == 4 and set(frame["status"]) == {"completed"}
    smc = frame[frame["controller"] == "smc_rbf"]["l2.eta1"].to_numpy()
    fo = frame[frame["controller"] == "fosmc_rbf"]["l2.eta1"].to_numpy()
    assert smc[0] == smc[1]  # alpha is not an input of the integer-order stand-in
    assert fo[0] != fo[1]
    assert (tmp_path / "alpha" / "report" / "sensitivity_alpha.png").is_file()
    res = cli(
        "sweep",
        "experiment=nodes_sweep",
        "gains.rbf.n_nodes=1,9",
        "seed=0",
        "controller=fosmc_rbf",
        *TINY,
        "hydra.sweep.dir=nodes",
    )
    assert res.exit_code == 0, res.output
    assert (tmp_path / "nodes" / "report" / "sensitivity_nodes.png").is_file()
    assert not (tmp_path / "nodes" / "report" / "robustness.md").exists()
