"""The fair comparison (the flow nhmr_exp.tuning, its report nhmr_exp.report.fair): the cost, the
statistics, the search spaces on Optuna's API, the same budget for every controller, resume,
determinism for a fixed sampler seed, the `nhmr-exp fair` command, and (slow) the reduced budget
through worker processes that die with the flow."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import assert_paper_style
from processes import alive, children

from nhmr_exp import tuning
from nhmr_exp.model.metrics import objective
from nhmr_exp.report.fair import heldout_table, mean_ci, ranking_frequency

# --------------------------------------------------------------------------
# the cost J = L2[eta1] + L2[eta2] + w * energy
# --------------------------------------------------------------------------


def _run(l1, l2, energy, status="completed"):
    return {"status": status, "metrics": {"l2.eta1": l1, "l2.eta2": l2, "energy": energy, "peak_tau": 1.0}}


def test_objective_formula_on_a_hand_made_record():
    rec = dict(_run(0.01, 0.02, 5.0), overrides=["log=off"])
    assert objective(rec) == pytest.approx(0.03, rel=1e-15)  # the default: the L2 sum alone
    rec["overrides"] = ["objective.energy_weight=0.002", "sim=short"]
    assert objective(rec) == pytest.approx(0.03 + 0.002 * 5.0, rel=1e-15)  # the job's own weight
    assert objective(rec, energy_weight=0.1) == pytest.approx(0.03 + 0.5, rel=1e-15)  # explicit wins
    assert objective(rec, energy_weight=0.0) == pytest.approx(0.03, rel=1e-15)
    assert objective(dict(rec, status="diverged")) == math.inf
    with pytest.raises(ValueError, match=r"objective.energy_weight=-1.0: must be a finite number >= 0"):
        objective(rec, energy_weight=-1.0)


def test_objective_of_a_batch_is_the_mean_with_the_jobs_weight():
    runs = [_run(0.01, 0.02, 5.0), _run(0.03, 0.01, 1.0)]
    batch = {"status": "completed", "overrides": ["objective.energy_weight=0.01"], "runs": runs, "metrics": {}}
    expected = ((0.03 + 0.05) + (0.04 + 0.01)) / 2
    assert objective(batch) == pytest.approx(expected, rel=1e-14)
    batch["runs"] = [runs[0], _run(0.03, 0.01, 1.0, status="diverged")]
    assert objective(batch) == math.inf


# --------------------------------------------------------------------------
# statistics on synthetic data
# --------------------------------------------------------------------------


def test_mean_ci_is_the_student_t_interval():
    mean, lo, hi, n = mean_ci([1.0, 2.0, 3.0, 4.0, 5.0, math.inf, math.nan])
    # t_{0.975, 4} = 2.7764451051977987, s = sqrt(2.5): half width 2.7764451 * 1.5811388 / sqrt(5)
    half = 2.7764451051977987 * math.sqrt(2.5) / math.sqrt(5.0)
    assert (mean, n) == (3.0, 5)
    assert lo == pytest.approx(3.0 - half, rel=1e-9) and hi == pytest.approx(3.0 + half, rel=1e-9)
    assert math.isnan(mean_ci([2.0])[1]) and mean_ci([])[3] == 0


def _frame(values: dict) -> pd.DataFrame:
    """values: (gains, seed, scale) -> {controller: L2_eta1}; L2_eta2 = reversed ranking, J = L2_eta1."""
    rows = []
    for (g, seed, scale), per in values.items():
        for c, v in per.items():
            rows.append(
                {
                    "gains": g,
                    "controller": c,
                    "seed": seed,
                    "scale": scale,
                    "status": "completed" if math.isfinite(v) else "diverged",
                    "L2_eta1": v,
                    "L2_eta2": -v if math.isfinite(v) else math.inf,
                    "energy": 1.0,
                    "J": v,
                }
            )
    return pd.DataFrame(rows)


def test_ranking_frequency_counts_the_conditions_where_the_paper_order_holds():
    P, N, S = "fosmc_rbf", "fosmc_rbf_nochi", "smc_rbf"
    frame = _frame(
        {
            ("tuned", 0, 0.5): {P: 1.0, N: 2.0, S: 3.0},  # holds
            ("tuned", 1, 0.5): {P: 2.0, N: 1.0, S: 3.0},  # proposed loses to Delta = 0
            ("tuned", 0, 2.0): {P: 1.0, N: 2.0, S: 3.0},  # holds
            ("tuned", 1, 2.0): {P: math.inf, N: 1.0, S: 2.0},  # proposed diverged: counts as the worst
            ("tuned", 2, 2.0): {P: 1.0, N: 2.0},  # stand-in missing: not a condition
            ("paper", 0, 0.5): {P: 1.0, N: 1.0, S: 3.0},  # a tie is not "better"
            ("paper", 0, 2.0): {P: 1.0, N: 2.0, S: 3.0, "smc": 0.1},  # other controllers do not matter
        }
    )
    r = ranking_frequency(frame).set_index(["gains", "scale"])
    assert r.loc[("tuned", "all"), "conditions"] == 4
    assert r.loc[("tuned", "all"), "holds.L2_eta1"] == 2 and r.loc[("tuned", "all"), "freq.L2_eta1"] == 0.5
    assert r.loc[("tuned", 0.5), "holds.J"] == 1 and r.loc[("tuned", 2.0), "holds.J"] == 1
    assert r.loc[("tuned", 2.0), "conditions"] == 2
    assert r.loc[("tuned", "all"), "holds.L2_eta2"] == 0  # the reversed order never holds
    assert r.loc[("paper", "all"), "holds.L2_eta1"] == 1 and r.loc[("paper", "all"), "conditions"] == 2
    # a flow of some controllers only (--controllers fosmc_rbf): no condition has the whole order
    assert ranking_frequency(frame[frame["controller"] != N]).empty


def test_heldout_table_means_only_completed_runs():
    frame = _frame(
        {("tuned", 0, 1.0): {"smc": 1.0}, ("tuned", 1, 1.0): {"smc": 3.0}, ("tuned", 2, 1.0): {"smc": math.inf}}
    )
    row = heldout_table(frame).iloc[0]
    assert (row["n"], row["completed"]) == (3, 2)
    assert row["L2_eta1_mean"] == 2.0
    half = 12.706204736174698 * math.sqrt(2.0) / math.sqrt(2.0)  # t_{0.975, 1}
    assert row["L2_eta1_hi"] == pytest.approx(2.0 + half, rel=1e-9)


def test_the_heldout_figure_has_the_paper_figures_style(tmp_path, saved_figures):
    from nhmr_exp.report.fair import heldout_figure

    frame = _frame(
        {
            (g, seed, 1.0): {"smc_rbf": 1.0 + seed, "fosmc_rbf": 0.5 + seed}
            for g in ("tuned", "paper")
            for seed in (0, 1, 2)
        }
    )
    files = heldout_figure(heldout_table(frame), tmp_path, formats=("png", "pdf"))
    assert [p.name for p in files] == ["fair_heldout.png", "fair_heldout.pdf"]
    (figure,) = saved_figures
    assert_paper_style(figure, files, ["smc_rbf", "fosmc_rbf"])
    assert "L² η1 [m]" in figure["titles"]


# --------------------------------------------------------------------------
# search spaces on Optuna's public API
# --------------------------------------------------------------------------


def test_spaces_become_optuna_distributions_with_shared_ranges():
    from optuna.distributions import FloatDistribution

    d = tuning.distributions(tuning.SPACES["fosmc_rbf"])
    assert d["gains.lam.0"] == FloatDistribution(0.5, 6.0)
    assert d["gains.k1.1"] == FloatDistribution(5.0, 200.0, log=True)
    assert d["gains.compensator.gamma_phi"] == FloatDistribution(0.5, 50.0, log=True)
    # a shared gain has the same range in every space that has it
    ranges: dict[str, set] = {}
    for space in tuning.SPACES.values():
        for k, v in space.items():
            ranges.setdefault(k, set()).add(v)
    assert all(len(v) == 1 for v in ranges.values())
    assert set(tuning.SPACES["ctc_pd"]) == {"gains.ctc.kp.0", "gains.ctc.kp.1", "gains.ctc.kd.0", "gains.ctc.kd.1"}


@pytest.mark.parametrize(
    "expr",
    ["choice(1, 2)", "interval(2, 1)", "tag(log, interval(0.0, 1.0))", "tag(log, interval(1, 2)", "interval(a, 2)"],
)
def test_a_range_that_is_not_an_interval_is_a_one_line_error(expr):
    with pytest.raises(tuning.FairError) as err:
        tuning.distributions({"gains.alpha": expr})
    assert str(err.value).startswith(f"space.gains.alpha={expr}: must be interval(low, high)")


# --------------------------------------------------------------------------
# a tiny flow, run for real in this process (~2 s of simulation)
# --------------------------------------------------------------------------

TINY = dict(
    trials=2,
    startup_trials=1,
    train_seeds=(0,),
    train_scales=(1.0, 1.5),
    eval_seeds=(1000,),
    eval_scales=(0.5, 1.0),  # a batch of two held-out conditions
    duration=0.3,
)


@pytest.fixture(scope="module")
def tiny_flow(tmp_path_factory):
    out = tmp_path_factory.mktemp("fair") / "flow"
    lines: list[str] = []
    md = tuning.main(out, **TINY, formats=("png",), say=lines.append)
    return out, md, lines


def test_every_controller_gets_the_same_budget_read_back_from_its_trials(tiny_flow):
    out, md, _ = tiny_flow
    budgets = {c: tuning.study_budget(out / "tune" / c) for c in tuning.CONTROLLERS}
    first = budgets["fosmc_rbf"]
    assert first["trials"] == 2 and first["n_trials"] == [2] and first["sampler_seed"] == [0]
    assert first["startup_trials"] == [1] and first["simulations"] == 2 * 2
    assert first["energy_weight"] == [0.001] and first["durations"] == [0.3]
    assert json.loads(first["axes"][0]) == {"seed": [0], "disturbance.scale": [1.0, 1.5]}
    assert all(b == first for b in budgets.values())
    for c in tuning.CONTROLLERS:  # each study tuned its own gains, no others, inside their ranges
        trial = json.loads((out / "tune" / c / "1" / "metrics.json").read_text())
        assert {k for k in trial["sweep_params"] if k.startswith("gains.")} == set(tuning.SPACES[c])
        suggested = json.loads((out / "tune" / c / "1" / "trial.json").read_text())
        for k, d in tuning.distributions(tuning.SPACES[c]).items():
            assert d.low <= suggested["params"][k] <= d.high
            assert f"{k}={suggested['params'][k]!r}" in trial["overrides"]  # the float itself
        assert suggested["value"] == pytest.approx(objective(trial), rel=1e-12)  # the job's own cost
    text = md.read_text()
    assert "Every controller had the same budget" in text and "fair_heldout.png" in text
    assert "How often the paper's ranking holds" in text and "Sampler: Optuna " in text


def test_the_best_trial_is_the_lowest_cost_and_its_gains_reach_the_tuned_evaluation(tiny_flow):
    out, _, _ = tiny_flow
    for c in tuning.CONTROLLERS:
        gains, best = tuning.tuned_gains(out / "tune" / c)
        values = [objective(json.loads((out / "tune" / c / str(n) / "metrics.json").read_text())) for n in (0, 1)]
        assert math.isfinite(best) and best == pytest.approx(min(values), rel=1e-12)
        tuned = json.loads((out / "eval" / "tuned" / c / "metrics.json").read_text())
        paper = json.loads((out / "eval" / "paper" / c / "metrics.json").read_text())
        assert all(f"{k}={v!r}" in tuned["overrides"] for k, v in gains.items())
        assert not any(o.startswith("gains.") for o in paper["overrides"])
        assert tuned["status"] == paper["status"] == "completed" and tuned["batch"]["axes"]["seed"] == [1000]
        assert "experiment=fair_eval" in tuned["overrides"]
    ranking = pd.read_csv(out / "fair_ranking.csv")
    assert set(ranking["gains"]) == {"tuned", "paper"}
    table = pd.read_csv(out / "fair.csv")
    assert len(table) == 2 * len(tuning.CONTROLLERS) and np.isfinite(table["J_mean"]).all()
    gains = pd.read_csv(out / "fair_gains.csv")
    assert set(gains["controller"]) == set(tuning.CONTROLLERS) and gains["paper"].notna().all()
    manifest = json.loads((out / "fair.json").read_text())
    assert manifest["settings"]["trials"] == 2 and manifest["spaces"] == tuning.SPACES


def test_a_rerun_keeps_finished_steps_and_reruns_an_unfinished_study(tiny_flow, tmp_path):
    import shutil

    src, _, _ = tiny_flow
    out = tmp_path / "flow, x=1 ü"  # no path reaches Hydra's override parser
    shutil.copytree(src, out)
    stamps = {c: (out / "tune" / c / "optimization_results.yaml").stat().st_mtime_ns for c in tuning.CONTROLLERS}
    (out / "tune" / "smc" / "optimization_results.yaml").unlink()  # as if interrupted
    (out / "tune" / "smc" / "7").mkdir()  # a leftover trial folder
    lines: list[str] = []
    tuning.main(out, **TINY, controllers=("smc", "ctc_pd"), formats=(), say=lines.append)  # two of the five
    assert "tune smc: unfinished study found, running it again from its start" in lines
    assert [line for line in lines if "done before, kept" in line] == [
        f"tune ctc_pd: done before, kept ({out / 'tune' / 'ctc_pd'})"
    ]
    assert not (out / "tune" / "smc" / "7").exists()
    for c in set(tuning.CONTROLLERS) - {"smc"}:
        assert (out / "tune" / c / "optimization_results.yaml").stat().st_mtime_ns == stamps[c]
    # the study ran again from its start with the same seed: the same best gains
    assert tuning.tuned_gains(out / "tune" / "smc") == tuning.tuned_gains(src / "tune" / "smc")
    assert (
        "skipped: already completed with the same config" in (out / "eval" / "paper" / "smc" / "eval.log").read_text()
    )
    with pytest.raises(tuning.FairError, match=r"tune/smc_rbf holds a finished study with other settings"):
        tuning.main(out, **dict(TINY, trials=3), check=False, say=lambda m: None)
    assert json.loads((out / "fair.json").read_text())["settings"]["trials"] == 2  # left as it was


def test_a_fixed_sampler_seed_gives_the_same_study_and_another_seed_another(tmp_path):
    s = tuning.FairSettings(**dict(TINY, trials=4, startup_trials=2, controllers=("smc",))).check()

    def study(out, settings):
        (out / "tune" / "smc").mkdir(parents=True)
        res = tuning.run_study(out, settings, "smc", threads=1)
        trials = [json.loads((out / "tune" / "smc" / str(n) / "trial.json").read_text()) for n in range(4)]
        return res, [(t["params"], t["value"]) for t in trials]

    first, again = study(tmp_path / "a", s), study(tmp_path / "b", s)
    assert first == again  # every suggestion and every cost, bit for bit
    assert len({json.dumps(p, sort_keys=True) for p, _ in first[1]}) == 4  # four different suggestions
    other = study(tmp_path / "c", tuning.FairSettings(**dict(TINY, trials=4, startup_trials=2, sampler_seed=1)))
    assert other[1][0][0] != first[1][0][0]


# --------------------------------------------------------------------------
# bad input: one line, before anything is written
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"trials": 0}, "trials=0: must be an integer >= 1"),
        ({"eval_seeds": (1, 1000)}, "eval_seeds=[1,1000]: must be held out: [1] are training seeds too"),
        ({"train_scales": (0.0,)}, "train_scales=[0.0]: must be a non-empty list of numbers > 0"),
        ({"controllers": ("pid",)}, "controllers=pid: must be one of smc_rbf, fosmc_rbf_nochi"),
        ({"energy_weight": -1.0}, "energy_weight=-1.0: must be a finite number >= 0"),
        ({"sampler_seed": -1}, "sampler_seed=-1: must be an integer in [0, 2**32)"),
        ({"overrides": ("hydra.sweeper.n_trials=9",)}, "override=hydra.sweeper.n_trials=9: must be key=value"),
        ({"jobs": 0}, "jobs=0: must be an integer >= 1"),
    ],
)
def test_bad_settings_are_one_line_errors(tmp_path, kwargs, message):
    with pytest.raises(tuning.FairError) as err:
        tuning.main(tmp_path / "f", **kwargs, check=False)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)
    assert not (tmp_path / "f").exists()  # refused before anything was written


def test_a_bad_override_is_refused_by_the_compose_check(tmp_path):
    for bad, key in (("robot.mass_scale=-1", "mass_scale"), ("controller.bogus=1", "bogus")):
        with pytest.raises(tuning.FairError) as err:
            tuning.main(tmp_path / "f", **TINY, controllers=("smc",), overrides=(bad,))
        assert key in str(err.value) and "\n" not in str(err.value)
    assert not (tmp_path / "f").exists()


# --------------------------------------------------------------------------
# the `nhmr-exp fair` command (Typer options, like run and sweep)
# --------------------------------------------------------------------------


def test_the_command_has_the_clis_own_help(cli):
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "nhmr_exp.cli", "fair", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.startswith("Usage: nhmr-exp fair [OPTIONS] {OUT} [OVERRIDES]...")
    res = cli("fair", "--help")
    assert res.exit_code == 0
    for option in ("--reduced", "--trials", "--train-seeds", "--controllers", "--jobs", "OVERRIDES"):
        assert option in res.output
    assert "[default: 150; --reduced: 3]" in " ".join(res.output.split())  # from the flow's two budgets


def test_the_command_passes_its_options_and_the_overrides_after_the_double_dash(cli, tmp_path, monkeypatch):
    seen = {}

    def fake_main(out, **kw):
        seen.update(kw, out=out)
        return out / "fair.md"

    monkeypatch.setattr(tuning, "main", fake_main)
    res = cli(
        "fair", "flow", "--reduced", "--trials", "5", "--train-seeds", "3,4", "-j", "2", "--",
        "robot.mass_scale=1.2", "gains.ramp_s=0.2",
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert seen["out"] == Path("flow") and seen["overrides"] == ["robot.mass_scale=1.2", "gains.ramp_s=0.2"]
    assert (seen["trials"], seen["train_seeds"], seen["jobs"]) == (5, (3, 4), 2)
    assert (seen["duration"], seen["eval_seeds"]) == (tuning.REDUCED.duration, tuning.REDUCED.eval_seeds)
    assert seen["formats"] == ["png", "pdf"]
    res = cli("fair", "flow")
    assert (seen["trials"], seen["duration"], seen["overrides"]) == (150, 20.0, [])


@pytest.mark.parametrize(
    "args, message",
    [
        (["--trials", "0"], "error: trials=0: must be an integer >= 1\n"),
        (["--trials", "many"], "error: trials=many: must be an integer\n"),
        (["--train-seeds", "a,b"], "error: train_seeds=a,b: must be integers separated by commas\n"),
        (["-j", "0"], "error: jobs=0: must be an integer >= 1\n"),
        (["--formats", "bmpx"], "error: --formats=bmpx: "),
        (["--", "hydra.run.dir=x"], "error: override=hydra.run.dir=x: must be key=value, not of hydra.*"),
    ],
)
def test_the_command_keeps_one_line_errors_and_exit_2(cli, tmp_path, args, message):
    res = cli("fair", "flow", *args)
    assert res.exit_code == 2 and res.output.startswith(message) and res.output.count("\n") == 1
    assert not (tmp_path / "flow").exists()


# --------------------------------------------------------------------------
# slow: the reduced budget through worker processes, and SIGKILL of the flow
# --------------------------------------------------------------------------


@pytest.mark.slow
def test_reduced_budget_in_worker_processes_gives_the_results_of_one_process(tmp_path):
    one = tuning.main(tmp_path / "one", **_reduced(), jobs=1, say=lambda m: None).parent
    two = tuning.main(tmp_path / "two", **_reduced(), jobs=2, say=lambda m: None).parent
    for name in ("fair.csv", "fair_gains.csv", "fair_ranking.csv"):
        assert (one / name).read_text() == (two / name).read_text(), name


def _reduced() -> dict:
    s = tuning.REDUCED
    return dict(
        trials=s.trials,
        train_seeds=s.train_seeds,
        train_scales=s.train_scales,
        eval_seeds=s.eval_seeds,
        eval_scales=s.eval_scales,
        duration=s.duration,
        startup_trials=s.startup_trials,
    )


def _start_flow_and_wait_for_workers(tmp_path):
    """`nhmr-exp fair --reduced --trials 50 -j 2` in a subprocess, once its workers run trials."""
    import subprocess
    import sys
    import time

    cmd = [
        sys.executable,
        "-m",
        "nhmr_exp.cli",
        "fair",
        str(tmp_path / "flow"),
        "--reduced",
        "--trials",
        "50",
        "-j",
        "2",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and not list((tmp_path / "flow" / "tune").glob("*/0/metrics.json")):
        if proc.poll() is not None:
            raise AssertionError(proc.stderr.read() if proc.stderr else "the flow ended")
        time.sleep(0.5)
    workers = children(proc.pid)
    assert workers, "no worker process found"
    return proc, workers


def _gone(workers, timeout=30.0) -> bool:
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and any(alive(w) for w in workers):
        time.sleep(0.5)
    return not any(alive(w) for w in workers)


@pytest.mark.slow
def test_sigkill_of_the_flow_ends_its_worker_processes(tmp_path):
    proc, workers = _start_flow_and_wait_for_workers(tmp_path)
    try:
        proc.kill()
        proc.wait()
        assert _gone(workers), "workers outlived the flow"
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.slow
def test_sigterm_of_the_flow_stops_it_with_130_and_its_jobs_record_interrupted(tmp_path):
    import signal

    proc, workers = _start_flow_and_wait_for_workers(tmp_path)
    try:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 130
        err = proc.stderr.read() if proc.stderr else ""
        assert "interrupted; finished steps are kept in" in err and "Traceback" not in err
        assert _gone(workers, timeout=5.0)
        statuses = {json.loads(p.read_text())["status"] for p in (tmp_path / "flow" / "tune").glob("*/*/metrics.json")}
        assert "interrupted" in statuses and "running" not in statuses
    finally:
        if proc.poll() is None:
            proc.kill()
