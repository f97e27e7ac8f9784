"""Bad input: one line naming the key, the value and what is allowed; exit code 2; no traceback."""

from __future__ import annotations

import json

import pytest

BAD = [
    # (override, text the message must contain)
    ("controller=foo", "available: ctc_pd, fierro_lewis, fosmc_rbf, fosmc_rbf_hw, fosmc_rbf_nochi, smc, smc_rbf"),
    ("sim.dtt=0.001", "sim.dtt: unknown key under sim; allowed: dt, duration"),
    ("robot.mass=3", "robot.mass: unknown key under robot; allowed: reduction, m, inertia"),
    ("+controller.bogus=1", "controller.bogus: unknown key"),
    ("sim.dt=abc", "sim.dt=abc"),
    ("gains.alpha=1.5", "controller.alpha=1.5: must lie in the open interval (0, 1)"),
    ("gains.alpha=0", "controller.alpha=0"),
    ("sim.dt=0", "sim.dt=0.0: must be > 0"),
    ("sim.dt=0.0007", "must divide sim.duration=2.0 into a whole number of steps"),
    ("sim.duration=-1", "sim.duration=-1.0: must be > 0"),
    ("gains.k1=[-1,2]", "controller.k1=[-1, 2]: every entry must be > 0"),
    ("gains.lam=[0,1]", "controller.lam=[0, 1]: every entry must be > 0"),
    ("gains.rbf.n_nodes=0", "controller.rbf.n_nodes=0: must be >= 1"),
    ("gains.rbf.width=-1", "controller.rbf.width=-1: every width must be > 0"),
    ("trajectory.theta0=0.0", "y_theta singularity margin sim.sin_min=0.05"),
    ("gains.memory_s=100", "controller.memory_s=100: longer than the run"),
    ("gains.memory_s=0.0001", "controller.memory_s=0.0001: shorter than one step"),
    ("log.decimation=0", "log.decimation=0: must be an integer >= 1"),
    ("log.encoding=protobuf", "log.encoding='protobuf': must be one of json, cdr"),
    ("log.layout=flat", "log.layout='flat': must be one of families, step"),
    ("log.compression=lz4", "log.compression='lz4': must be one of zstd, none"),
    ("seed=-1", "seed=-1: must be an integer >= 0"),
    ("gains.definition=riemann", "controller.definition='riemann': must be one of gl, caputo, ramped, oustaloup"),
    ("gains.switching=sgn", "controller.switching='sgn': must be one of sign, sat, tanh"),
    ("robot.m=0", "robot.m=0.0: must be a finite number > 0"),
    ("trajectory=circle", "use robot=vomega"),
    ("sim.dt=0.1", "disturbance.cutoff_hz=5: must be below the Nyquist frequency"),
]


@pytest.mark.parametrize("override,expected", BAD, ids=[b[0] for b in BAD])
def test_bad_value_is_one_clear_line(cli, tmp_path, override, expected):
    res = cli("run", override, "sim=short")
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1, res.output
    assert lines[0].startswith("error: ")
    assert expected in lines[0]
    assert "Traceback" not in res.output
    # nothing ran: no run folder was created
    assert not (tmp_path / "runs").exists()


def test_one_invalid_job_in_a_sweep(cli, tmp_path):
    res = cli("sweep", "gains.alpha=0.5,1.5", "sim=short", "log=off", "hydra.sweep.dir=sw")
    assert res.exit_code == 1, res.output
    ok = json.loads((tmp_path / "sw/0/metrics.json").read_text())
    bad = json.loads((tmp_path / "sw/1/metrics.json").read_text())
    assert ok["status"] == "completed"
    assert bad["status"] == "failed" and "controller.alpha=1.5" in bad["reason"]
    assert "1 completed, 1 failed" in res.output
    md = (tmp_path / "sw/report/report.md").read_text()
    assert "failed" in md


def test_all_jobs_invalid_stops_before_running(cli, tmp_path):
    res = cli("sweep", "controller=fosmc_rbf,smc_rbf", "gains.k1=[-1,1]", "sim=short", "hydra.sweep.dir=sw")
    assert res.exit_code == 2
    assert "controller.k1=[-1, 1]" in res.output
    assert not (tmp_path / "sw").exists()


def test_invalid_values_on_a_value_axis_fail_their_jobs_only(cli, tmp_path):
    res = cli("sweep", "gains.alpha=1.5,0.5", "sim=short", "log=off", "hydra.sweep.dir=sw")
    assert res.exit_code == 1
    assert json.loads((tmp_path / "sw/0/metrics.json").read_text())["status"] == "failed"
    assert json.loads((tmp_path / "sw/1/metrics.json").read_text())["status"] == "completed"


def test_report_on_a_folder_that_is_not_a_sweep(cli, tmp_path):
    (tmp_path / "empty").mkdir()
    res = cli("report", "empty")
    assert res.exit_code == 2
    assert res.output.startswith("error: ") and "empty" in res.output
    res = cli("report", "missing")
    assert res.exit_code == 2 and "missing" in res.output


@pytest.mark.parametrize(
    "command", [["paper", "--out", "p"], ["sweep", "seed=0,1", "hydra.sweep.dir=p"], ["report", "p"]]
)
def test_an_unknown_figure_format_is_one_line_before_anything_runs(cli, tmp_path, command):
    res = cli(*command[:1], "--formats", "png,bmpx", *command[1:])
    assert res.exit_code == 2, res.output
    (line,) = res.output.strip().splitlines()
    assert line.startswith("error: --formats=png,bmpx: unsupported figure format 'bmpx'; supported: ")
    assert "pdf" in line and "svg" in line
    assert not (tmp_path / "p").exists()  # no job ran, no folder was made
    assert cli(*command[:1], "--formats", " , ", *command[1:]).output.startswith(
        "error: --formats= , : no figure format"
    )


def test_inspect_on_a_file_that_is_not_mcap(cli, tmp_path):
    (tmp_path / "notes.mcap").write_text("hello\n")
    res = cli("inspect", "notes.mcap")
    assert res.exit_code == 2
    assert res.output.startswith("error: ") and "notes.mcap" in res.output
    assert cli("inspect", "nope.mcap").exit_code == 2


def test_unknown_option_inside_a_sweep_stops_it(cli, tmp_path):
    res = cli("sweep", "controller=smc_rbf,bogus", "sim=short", "hydra.sweep.dir=sw")
    assert res.exit_code == 2
    assert "controller=bogus" in res.output and "available: ctc_pd, fierro_lewis, fosmc_rbf" in res.output
    assert not (tmp_path / "sw").exists()


def test_interval_sweep_needs_an_optimising_sweeper(cli, tmp_path):
    res = cli("sweep", "gains.alpha=interval(0.2,0.8)", "sim=short")
    assert res.exit_code == 2 and "interval()/tag() sweeps need an optimising sweeper" in res.output
    assert "nhmr-exp fair" in res.output


def test_hydra_info_flag_does_not_swallow_overrides(tmp_path):
    # a fresh process: Hydra prints --info through logging, which earlier in-process runs reconfigure
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "nhmr_exp.cli", "run", "--info", "controller=smc_rbf"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Hydra" in proc.stdout + proc.stderr
    assert "smc_rbf" in proc.stdout + proc.stderr


def test_console_entry_point_exits_with_the_commands_status_and_flushes_everything(tmp_path):
    """The console entry point's exit status, and everything printed to a pipe; the job's lines
    go through Hydra's job logging (console and the job's app.log)."""
    import subprocess
    import sys

    def run(*args):
        return subprocess.run(
            [sys.executable, "-m", "nhmr_exp.cli", *args], cwd=tmp_path, capture_output=True, text=True, timeout=300
        )

    ok = run("run", "sim=short", "hydra.run.dir=r")
    assert ok.returncode == 0, ok.stderr
    assert "run folder: r" in ok.stderr and "[run fosmc_rbf] completed" in ok.stderr
    assert ok.stdout == ""  # stdout stays free for what a command prints as its result
    app_log = (tmp_path / "r" / "app.log").read_text()
    assert "[nhmr_exp][INFO] - [run fosmc_rbf] completed: L2[eta1]=" in app_log
    shown = run("inspect", "--json", "r/run.mcap")
    assert shown.returncode == 0, shown.stderr
    assert json.loads(shown.stdout)["complete"] is True  # the whole JSON document reached the pipe
    bad = run("run", "sim.dt=abc")
    assert bad.returncode == 2 and bad.stderr.startswith("error: ") and "Traceback" not in bad.stderr
    assert run("inspect", "missing.mcap").returncode == 2
    info = run("--help")
    assert info.returncode == 0 and "Usage" in info.stdout


def test_hydra_resolvers_in_values_are_checked_as_the_job_sees_them(cli, tmp_path):
    """${hydra:...} in a value resolves in the job; the checks before it must not choke on it."""
    res = cli(
        "sweep",
        "sim=short",
        "sim.duration=0.5",
        "sim.steady_state_from=0.25",
        "log=off",
        "seed=${hydra:job.num}",
        "controller=smc_rbf,fosmc_rbf",
        "hydra.sweep.dir=sw",
        "--no-report",
    )
    assert res.exit_code == 0, res.output
    seeds = sorted(json.loads(p.read_text())["seed"] for p in (tmp_path / "sw").glob("*/metrics.json"))
    assert seeds == [0, 1]
    res = cli(
        "run", "sim=short", "log=off", "gains.definition=${hydra:job.name}", "hydra.job.name=ramped", "hydra.run.dir=r"
    )
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "r" / "metrics.json").read_text())["status"] == "completed"


def test_an_untrusted_callback_target_is_one_line_before_hydra_runs(tmp_path):
    import subprocess
    import sys

    for cmd in (["run"], ["sweep", "seed=0,1"]):
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "nhmr_exp.cli",
                *cmd,
                "sim=short",
                "log=off",
                "+hydra.callbacks.p._target_=nomod.P",
                "hydra/hydra_logging=disabled",
                "hydra/job_logging=disabled",
            ],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert proc.returncode == 2, (cmd, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and "hydra.callbacks.p._target_=nomod.P: not in a trusted module" in lines[0], lines
        assert not (tmp_path / "runs").exists()


@pytest.mark.slow  # end to end (sweeps, subprocesses, reports): CI runs it in make test-slow
def test_console_entry_point_survives_closed_output_streams(tmp_path):
    import subprocess
    import sys

    for closed in ("stdout", "stderr"):
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "nhmr_exp.cli",
                "run",
                "sim=short",
                "log=off",
                f"hydra.run.dir=r_{closed}",
                "hydra/hydra_logging=disabled",
                "hydra/job_logging=disabled",
            ],
            cwd=tmp_path,
            timeout=300,
            stderr=subprocess.PIPE if closed == "stdout" else None,
            preexec_fn=_closer(1 if closed == "stdout" else 2),
        )  # `>&-` / `2>&-`
        assert proc.returncode == 0, (closed, proc.stderr)
        assert json.loads((tmp_path / f"r_{closed}" / "metrics.json").read_text())["status"] == "completed"


def _closer(fd):
    def close():
        import os

        os.close(fd)

    return close


def test_hydra_entry_point_runs_the_task(tmp_path):
    """`python -m nhmr_exp.app` is Hydra's own entry point for the task (no checks of ours)."""
    import subprocess
    import sys

    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "nhmr_exp.app",
            "-m",
            "sim=short",
            "log=off",
            "seed=0,1",
            "hydra.sweep.dir=e",
            "hydra/hydra_logging=disabled",
            "hydra/job_logging=disabled",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert sorted(json.loads(p.read_text())["seed"] for p in (tmp_path / "e").glob("*/metrics.json")) == [0, 1]


@pytest.mark.parametrize(
    "args, expected",
    [
        (["--config-name", "nosuch"], "error: --config-name=nosuch: no such config"),
        (["--config-dir", "missing_dir"], "error: --config-dir=missing_dir: no such folder"),
        (["--config-path", "/nonexistent/conf"], "error: "),
    ],
)
def test_hydra_config_source_errors_are_one_line(cli, tmp_path, args, expected):
    res = cli("run", *args, "sim=short", "hydra.run.dir=r")
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(expected), res.output
    assert "Traceback" not in res.output


def test_config_dir_adds_a_config_group_option(cli, tmp_path):
    extra = tmp_path / "mine" / "controller"
    extra.mkdir(parents=True)
    (extra / "stiff.yaml").write_text("defaults:\n  - smc_rbf\n  - _self_\n")
    res = cli(
        "run", "--config-dir", str(tmp_path / "mine"), "controller=stiff", "sim=short", "log=off", "hydra.run.dir=r"
    )
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "r" / "metrics.json").read_text())["status"] == "completed"
    res = cli("run", "--config-dir", str(tmp_path / "mine"), "controller=nosuch", "sim=short", "hydra.run.dir=r2")
    assert res.exit_code == 2 and "stiff" in res.output


@pytest.mark.slow  # end to end (sweeps, subprocesses, reports): CI runs it in make test-slow
def test_debug_shows_the_traceback_of_an_error_during_the_run(tmp_path):
    import subprocess
    import sys

    cmd = [
        sys.executable,
        "-m",
        "nhmr_exp.cli",
        "run",
        "sim=short",
        "log=off",
        # trusted (Hydra's own package) but missing: Hydra fails when the job starts, not the checks
        "+hydra.callbacks.p._target_=hydra.experimental.callbacks.NoSuchCallback",
        "hydra.run.dir=r",
    ]
    plain = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert plain.returncode == 1 and "Traceback" not in plain.stderr
    debug = subprocess.run(cmd[:4] + ["--debug"] + cmd[4:], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert debug.returncode == 1 and "Traceback" in debug.stderr
