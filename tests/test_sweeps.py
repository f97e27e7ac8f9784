"""Sweeps on Hydra's stock path: BasicSweeper, the basic and joblib launchers, the CLI's checks
before the first job, refusing a used sweep folder, and the progress watcher."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from nhmr_exp.report.plots import FIGURES

SHORT = ["sim.duration=0.5", "sim.steady_state_from=0.25", "log=off"]
BASIC_SWEEPER = "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"


def _jobs(folder):
    return sorted(Path(folder).glob("*/metrics.json"))


def _records(folder):
    return sorted(
        (r["controller"], r["seed"], r["status"], r["metrics"].get("l2.eta1"))
        for r in (json.loads(p.read_text()) for p in _jobs(folder))
    )


ROOT = Path(__file__).resolve().parent.parent


def _assert_no_project_plugin(saved) -> None:
    """The rule: the project registers no Hydra plugin, least of all under a name Hydra owns. The
    sweep's sweeper, launcher and callbacks are Hydra's own classes (their config says nothing of
    the project), and no ``hydra_plugins`` package that Hydra's plugin discovery scans comes from
    the project's sources. Paths in the saved config (search path, run folders) may name the
    checkout, whatever folder it was cloned into."""
    import hydra_plugins

    for node in ("sweeper", "launcher", "callbacks"):
        text = OmegaConf.to_yaml(saved.hydra.get(node) or {}).lower()
        assert "nhmr" not in text, f"hydra.{node} names the project:\n{text}"
    for target in OmegaConf.select(saved, "hydra.sweeper._target_"), OmegaConf.select(saved, "hydra.launcher._target_"):
        assert str(target).startswith(("hydra._internal.core_plugins.", "hydra_plugins.hydra_")), target
    sources = [ROOT / "nhmr_exp", ROOT / "hydra_plugins", ROOT / "conf"]
    for location in map(Path, hydra_plugins.__path__):
        assert not any(location.resolve().is_relative_to(src.resolve()) for src in sources), location
    assert not (ROOT / "hydra_plugins").exists()


def test_sweep_runs_on_hydras_basic_sweeper_and_launcher(cli, tmp_path):
    res = cli(
        "sweep",
        "--no-report",
        *SHORT,
        "controller=smc_rbf,fosmc_rbf",
        "seed=0,1",
        "+hydra.job.env_set.EXTRA_NOTE=x",  # a + where Hydra reads it (a root key nothing reads is refused)
        "hydra.sweep.dir=sw",
    )
    assert res.exit_code == 0, res.output
    saved = OmegaConf.load(tmp_path / "sw" / "multirun.yaml")
    assert saved.hydra.sweeper._target_ == BASIC_SWEEPER
    assert saved.hydra.launcher._target_.endswith("BasicLauncher")
    _assert_no_project_plugin(saved)
    recs = _records(tmp_path / "sw")
    assert len(recs) == 4 and {r[2] for r in recs} == {"completed"}
    for p in _jobs(tmp_path / "sw"):
        assert OmegaConf.load(p.parent / ".hydra" / "hydra.yaml").hydra.job.env_set.EXTRA_NOTE == "x"
    assert "sweep folder: sw  (4 jobs: 4 completed)" in res.output


@pytest.mark.slow  # end to end (sweeps, subprocesses, reports): CI runs it in make test-slow
def test_jobs_option_is_hydras_joblib_launcher_and_gives_the_serial_numbers(cli, tmp_path):
    args = ["--no-report", *SHORT, "controller=smc_rbf,fosmc_rbf_nochi,fosmc_rbf", "seed=0,1"]
    res = cli("sweep", "-j", "2", *args, "hydra.sweep.dir=par")
    assert res.exit_code == 0, res.output
    saved = OmegaConf.load(tmp_path / "par" / "multirun.yaml")
    assert saved.hydra.launcher._target_ == "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher"
    assert saved.hydra.launcher.n_jobs == 2 and saved.hydra.sweeper._target_ == BASIC_SWEEPER
    # every worker arms the parent watchdog as it starts (loky's initializer, through the launcher)
    assert dict(saved.hydra.launcher.initializer) == {
        "_target_": "hydra.utils.get_method",
        "path": "nhmr_exp.app.start_parent_watchdog",
    }
    # the workers wrote into the sweep folder the user named (the CLI hands Hydra its absolute path)
    assert Path(saved.hydra.sweep.dir) == (tmp_path / "par").resolve()
    assert cli("sweep", *args, "hydra.sweep.dir=ser").exit_code == 0
    assert _records(tmp_path / "par") == _records(tmp_path / "ser")
    assert len(_records(tmp_path / "par")) == 6


@pytest.mark.parametrize("extra", [["hydra/launcher=joblib"], ["hydra.launcher.n_jobs=2"]])
def test_jobs_option_conflicts_are_one_line(cli, extra):
    res = cli("sweep", "-j", "2", *SHORT, "seed=0,1", *extra)
    assert res.exit_code == 2
    assert res.output.startswith("error: --jobs 2") and "Traceback" not in res.output
    assert cli("sweep", "-j", "0", *SHORT, "seed=0,1").exit_code == 2


@pytest.mark.parametrize("bad", ["0", "two"])
def test_bad_launcher_parameter_is_one_line_before_anything_runs(cli, tmp_path, bad):
    res = cli(
        "sweep", *SHORT, "seed=0,1", "hydra/launcher=joblib", f"hydra.launcher.n_jobs={bad}", "hydra.sweep.dir=sw"
    )
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "n_jobs" in lines[0], res.output
    assert not (tmp_path / "sw").exists()


def test_bad_value_in_a_value_axis_stops_the_sweep_before_any_job(cli, tmp_path):
    res = cli("sweep", *SHORT, "controller=smc_rbf,fosmc_rbf", "seed=0,1,abc", "hydra.sweep.dir=sw")
    assert res.exit_code == 2, res.output
    assert res.output.startswith("error: seed=abc") and len(res.output.strip().splitlines()) == 1
    assert not (tmp_path / "sw").exists()


def test_key_missing_in_one_group_option_stops_the_sweep(cli, tmp_path):
    """controller.alpha exists for fosmc_rbf only: the smc_rbf jobs cannot be composed."""
    res = cli("sweep", *SHORT, "controller=fosmc_rbf,smc_rbf", "controller.alpha=0.5,0.6", "hydra.sweep.dir=sw")
    assert res.exit_code == 2, res.output
    assert "controller=smc_rbf" in res.output and "controller.alpha" in res.output
    assert not (tmp_path / "sw").exists()


def test_bad_sweeper_option_is_one_line(cli, tmp_path):
    res = cli("sweep", *SHORT, "seed=0,1", "hydra.sweeper.validate=sometimes", "hydra.sweep.dir=sw")
    assert res.exit_code == 2
    assert res.output.startswith("error: ") and "hydra.sweeper.validate" in res.output
    assert not (tmp_path / "sw").exists()


def test_a_used_sweep_folder_is_refused_without_resume(cli, tmp_path):
    assert cli("sweep", "--no-report", *SHORT, "seed=0,1", "hydra.sweep.dir=sw").exit_code == 0
    before = {p: p.read_text() for p in _jobs(tmp_path / "sw")}
    res = cli("sweep", "--no-report", *SHORT, "seed=2,3", "hydra.sweep.dir=sw")
    assert res.exit_code == 2
    assert res.output.strip() == (
        "error: hydra.sweep.dir=sw: it exists and holds job folders; use --resume sw "
        "to finish that sweep, or another folder"
    )
    assert {p: p.read_text() for p in _jobs(tmp_path / "sw")} == before
    # an empty folder is fine
    (tmp_path / "empty").mkdir()
    assert cli("sweep", "--no-report", *SHORT, "seed=0", "hydra.sweep.dir=empty").exit_code == 0


@pytest.mark.parametrize(
    "override, key",
    [
        ("hydra.sweep.subdir=../escaped", "hydra.sweep.subdir"),
        ("hydra.sweep.subdir=a/../../escaped", "hydra.sweep.subdir"),
        ("hydra.job.name=../../escaped", "hydra.job.name"),
    ],
)
def test_sweep_outputs_stay_inside_the_sweep_folder(cli, tmp_path, override, key):
    res = cli("sweep", *SHORT, "seed=0,1", "hydra.sweep.dir=sw/inner", override)
    assert res.exit_code == 2, res.output
    assert res.output.startswith(f"error: {key}=") and len(res.output.strip().splitlines()) == 1
    assert not (tmp_path / "sw").exists() and not (tmp_path / "escaped").exists()


def test_run_dir_that_climbs_out_of_its_folder_is_refused(cli, tmp_path):
    res = cli("run", *SHORT, "hydra.run.dir=out/../../elsewhere")
    assert res.exit_code == 2 and res.output.startswith("error: hydra.run.dir=")
    res = cli("run", *SHORT, "hydra.job.name=a/b", "hydra.run.dir=r")
    assert res.exit_code == 2 and res.output.startswith("error: hydra.job.name=")
    # a leading ../ is the folder the user named
    (tmp_path / "here").mkdir()
    os.chdir(tmp_path / "here")
    assert cli("run", *SHORT, "hydra.run.dir=../there").exit_code == 0
    assert json.loads((tmp_path / "there" / "metrics.json").read_text())["status"] == "completed"


def _read_only_dir(tmp_path: Path) -> Path:
    """A folder this process cannot create files in (root ignores permission bits: /sys)."""
    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        return ro / "out"
    probe = Path("/sys/nhmr-exp-probe")
    try:
        probe.mkdir()
    except OSError:
        return probe / "out"
    probe.rmdir()
    pytest.skip("no read-only folder available")


def test_a_read_only_output_folder_is_one_line_naming_it(cli, tmp_path):
    target = _read_only_dir(tmp_path)
    for cmd, key in (("run", "hydra.run.dir"), ("sweep", "hydra.sweep.dir")):
        res = cli(cmd, *SHORT, "seed=0,1" if cmd == "sweep" else "seed=0", f"{key}={target}")
        assert res.exit_code == 2, res.output
        lines = res.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"error: {key}={target}: cannot write there"), res.output


def test_progress_watcher_counts_the_job_records(tmp_path):
    from nhmr_exp.launch import SweepProgress

    sw = tmp_path / "sw"
    for i, status in enumerate(["completed", "diverged", "failed", "running"]):
        (sw / str(i)).mkdir(parents=True)
        (sw / str(i) / "metrics.json").write_text(json.dumps({"status": status}))
    (sw / "report").mkdir()
    (sw / "report" / "metrics.json").write_text(json.dumps({"status": "failed"}))  # not a job
    stream = io.StringIO()
    prog = SweepProgress(sw, 6, stream=stream, period_s=0.05)
    line = prog.line()
    assert line.startswith("progress: 3/6 done, 1 failed, 1 diverged, elapsed ")
    assert "ETA" not in line  # nothing finished since the watcher started
    (sw / "3" / "metrics.json").write_text(json.dumps({"status": "completed"}))
    assert "4/6 done" in prog.line() and "ETA" in prog.line()
    prog.start()
    import time

    time.sleep(0.3)
    prog.stop()
    out = stream.getvalue().splitlines()
    assert out and all(ln.startswith("progress: 4/6 done") for ln in out)
    assert len(out) == 1  # plain lines only when something changed


def test_sweep_prints_progress_lines(tmp_path):
    env = dict(os.environ)
    env.pop("NHMR_PROGRESS", None)
    code = textwrap.dedent("""
        import nhmr_exp.cli as c
        import nhmr_exp.launch as launch
        launch.SweepProgress.__init__.__kwdefaults__["period_s"] = 0.2
        c.main()
    """)
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            code,
            "sweep",
            "--no-report",
            *SHORT,
            "seed=0,1,2,3",
            "hydra.sweep.dir=sw",
            "hydra/hydra_logging=disabled",
            "hydra/job_logging=disabled",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("progress: ")]
    assert lines and lines[-1].startswith("progress: 4/4 done, 0 failed, 0 diverged"), proc.stderr
    assert "sweep folder: sw  (4 jobs: 4 completed)" in proc.stderr


def test_formats_option_picks_the_report_figure_formats(cli, tmp_path):
    logged = ["sim.duration=0.5", "sim.steady_state_from=0.25"]  # a run.mcap to plot
    res = cli("sweep", "--formats", ".SVG", *logged, "controller=smc_rbf,fosmc_rbf", "hydra.sweep.dir=sw")
    assert res.exit_code == 0, res.output
    report = tmp_path / "sw" / "report"
    first = next(iter(FIGURES))  # the paper's first figure
    assert (report / f"{first}.svg").is_file() and (report / "tradeoff.svg").is_file()
    assert not list(report.glob("*.png")) and not list(report.glob("*.pdf"))
    assert f"{first}.svg" in (report / "report.md").read_text(encoding="utf-8")
    res = cli("report", "sw", "--out", "again", "--formats", "png")
    assert res.exit_code == 0, res.output
    figs = sorted(p.suffix for p in (tmp_path / "again").glob("fig*"))
    assert figs == [".png"] * 8


def test_an_empty_run_or_job_folder_is_refused(cli, tmp_path):
    for args, needle in (
        (
            ["sweep", "seed=0,1", "hydra.sweep.dir=sw", "hydra.sweep.subdir="],
            "hydra.sweep.subdir='': must name a folder",
        ),
        (["run", "hydra.run.dir="], "hydra.run.dir='': must name a folder"),
    ):
        res = cli(*args, "sim=short", "log=off")
        assert res.exit_code == 2 and needle in res.output, res.output
    assert not (tmp_path / "sw").exists()


def test_a_sweep_folder_with_commas_equals_and_non_ascii_works(cli, tmp_path):
    res = cli("sweep", "seed=0,1", "sim=short", "log=off", "--no-report", "hydra.sweep.dir='ré,sults=1'")
    assert res.exit_code == 0, res.output
    assert sorted(p.parent.name for p in (tmp_path / "ré,sults=1").glob("*/metrics.json")) == ["0", "1"]


def test_a_second_sweep_into_a_folder_in_use_stops_at_once(cli, tmp_path):
    import fcntl

    from nhmr_exp.launch import LOCK_NAME

    sw = tmp_path / "sw"
    sw.mkdir()
    with open(sw / LOCK_NAME, "w") as fh:  # the first sweep holds the lock while it runs
        fh.write("pid 1 on elsewhere\n")
        fh.flush()
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        res = cli("sweep", "seed=0,1", "sim=short", "log=off", "hydra.sweep.dir=sw")
    assert res.exit_code == 2, res.output
    assert "another nhmr-exp command is writing into it (pid 1 on elsewhere)" in res.output
    assert not list(sw.glob("*/metrics.json"))


def test_a_parallel_sweep_prints_no_launcher_lines_at_the_default_verbosity(tmp_path):
    """Hydra's own lines (the joblib launcher's Parallel(...) repr, "Launching jobs" and the job
    list) are kept below the default verbosity: the progress line and the jobs' results remain."""
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "nhmr_exp.cli",
            "sweep",
            "-j",
            "2",
            "--no-report",
            *SHORT,
            "seed=0,1",
            "hydra.sweep.dir=sw",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Parallel(" not in proc.stderr and "Launching jobs" not in proc.stderr, proc.stderr
    assert "[job 0 " in proc.stderr and "sweep folder: sw  (2 jobs: 2 completed)" in proc.stderr


def test_only_the_joblib_launcher_gets_the_watchdog_initializer_and_a_users_own_wins():
    from omegaconf import OmegaConf

    from nhmr_exp.launch import _joblib_worker_overrides

    joblib_node = OmegaConf.create({"launcher": {"_target_": "hydra_plugins.hydra_joblib_launcher.x.JoblibLauncher"}})
    submitit_node = OmegaConf.create({"launcher": {"_target_": "hydra_plugins.hydra_submitit_launcher.x.Slurm"}})
    (added,) = _joblib_worker_overrides(joblib_node, ["seed=0,1"])
    assert added.startswith("++hydra.launcher.initializer=") and "nhmr_exp.app.start_parent_watchdog" in added
    assert _joblib_worker_overrides(submitit_node, ["seed=0,1"]) == []
    assert _joblib_worker_overrides(joblib_node, ["+hydra.launcher.initializer=null"]) == []
