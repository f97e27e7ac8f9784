"""Fault injection: divergence inside a sweep, SIGINT, SIGKILL, resume, determinism across processes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import QUIET
from processes import alive, children

SHORT = ["sim=short", "log=off"]


def _metrics(folder: Path) -> dict:
    return json.loads((folder / "metrics.json").read_text())


def _spawn(args, cwd):
    env = dict(os.environ)
    env.pop("NHMR_RESUME", None)
    return subprocess.Popen(
        [sys.executable, "-m", "nhmr_exp.cli", *args],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for_messages(path: Path, n_min: int, timeout: float = 60.0) -> None:
    from nhmr_exp.recording import read_run

    t0 = time.time()
    while time.time() - t0 < timeout:
        if path.exists():
            try:
                log = read_run(path)
                if log.message_counts() and min(log.message_counts().values()) >= n_min:
                    return
            except Exception:
                pass
        time.sleep(0.2)
    raise AssertionError(f"{path} did not reach {n_min} messages per channel")


def test_diverging_gains_inside_a_sweep(cli, tmp_path):
    # K1 dt / M_bar >> 2: the sampled-data loop is unstable and blows up
    res = cli("sweep", *SHORT, "gains.k1=[50,50],[100000,100000]", "hydra.sweep.dir=sw")
    assert res.exit_code == 0, res.output  # diverged is a result, not a failure of the tool
    ok, bad = _metrics(tmp_path / "sw/0"), _metrics(tmp_path / "sw/1")
    assert ok["status"] == "completed"
    assert bad["status"] == "diverged"
    assert bad["t_end"] < 2.0 and bad["reason"]
    table = (tmp_path / "sw/report/table1.md").read_text()
    assert "diverged" in table and "nan" not in table.lower()
    assert "1 completed, 1 diverged" in res.output


# The runs below use the Python reference loop (~0.1 ms per step): a 120 s run then lasts long
# enough for the signal to arrive mid-run on any machine (the compiled loop would finish first).


def test_sigint_finishes_the_mcap_and_exits_nonzero(tmp_path):
    from nhmr_exp.recording import read_run

    proc = _spawn(["run", "sim.duration=120", "sim.engine=reference", "hydra.run.dir=out", *QUIET], tmp_path)
    try:
        _wait_for_messages(tmp_path / "out/run.mcap", 2000)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    m = _metrics(tmp_path / "out")
    assert m["status"] == "interrupted" and "SIGINT" in m["reason"]
    assert 1.0 < m["t_end"] < 120.0
    log = read_run(tmp_path / "out/run.mcap")
    assert log.complete
    assert log.metadata["status"]["status"] == "interrupted"
    n = log.message_counts()["/step"]
    assert abs(n - (round(m["t_end"] * 1000) + 1)) <= 1


@pytest.mark.slow  # a parallel sweep in a subprocess: CI runs it in make test-slow
def test_sigterm_of_a_sweep_exits_130_like_ctrl_c(tmp_path):
    args = ["sweep", "-j", "2", "seed=0,1", "sim.duration=120", "sim.engine=reference", "log=off", "hydra.sweep.dir=sw"]
    proc = _spawn([*args, "--no-report", *QUIET], tmp_path)
    try:
        deadline = time.monotonic() + 120
        while not list((tmp_path / "sw").glob("*/metrics.json")) and time.monotonic() < deadline:
            time.sleep(0.2)  # a job has started
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted" in err


def test_sigkill_leaves_a_readable_log(cli, tmp_path):
    proc = _spawn(["run", "sim.duration=120", "sim.engine=reference", "hydra.run.dir=out", *QUIET], tmp_path)
    try:
        _wait_for_messages(tmp_path / "out/run.mcap", 3000)
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=30)
    finally:
        proc.kill()
    res = cli("inspect", "out/run.mcap")
    assert res.exit_code == 0, res.output
    assert "INCOMPLETE" in res.output
    from nhmr_exp.recording import read_run

    log = read_run(tmp_path / "out/run.mcap")
    assert not log.complete and log.message_counts()["/step"] >= 3000
    assert _metrics(tmp_path / "out")["status"] == "running"
    res = cli("report", "out")
    assert res.exit_code == 0, res.output
    md = (tmp_path / "out/report/report.md").read_text()
    assert "incomplete" in md


@pytest.mark.slow  # end to end with reports (~30-80 s): CI runs it in make test-slow
def test_resume_skips_completed_jobs(cli, tmp_path):
    args = [*SHORT, "controller=smc_rbf,fosmc_rbf_nochi,fosmc_rbf"]
    assert cli("sweep", *args, "hydra.sweep.dir=sw").exit_code == 0
    sw = tmp_path / "sw"
    before0 = (sw / "0/metrics.json").read_text()
    # job 1 "crashed" (killed worker), job 2 never wrote its final record
    rec = _metrics(sw / "1")
    rec["status"] = "running"
    (sw / "1/metrics.json").write_text(json.dumps(rec))
    (sw / "2/metrics.json").unlink()
    res = cli("sweep", *args, "--resume", "sw")
    assert res.exit_code == 0, res.output
    assert res.output.count("skipped: already completed") == 1
    assert (sw / "0/metrics.json").read_text() == before0
    assert _metrics(sw / "1")["status"] == "completed"
    assert _metrics(sw / "2")["status"] == "completed"
    # no overrides: the saved ones, and every job is complete now
    res = cli("sweep", "--resume", "sw")
    assert res.exit_code == 0 and res.output.count("skipped: already completed") == 3, res.output
    # another config into the sweep's folder is refused in one line, nothing rewritten
    res = cli("sweep", *args, "gains.k2=[0.6,0.6]", "--resume", "sw")
    assert res.exit_code == 2 and "the sweep was started with" in res.output and "gains.k2" in res.output
    assert (sw / "0/metrics.json").read_text() == before0


def test_resume_needs_a_sweep_folder(cli, tmp_path):
    (tmp_path / "nothing").mkdir()
    res = cli("sweep", *SHORT, "--resume", "nothing")
    assert res.exit_code == 2 and "not a sweep folder" in res.output


def test_same_config_and_seed_bit_identical_across_processes(tmp_path):
    outs = []
    for name in ("a", "b"):
        proc = _spawn(["run", *SHORT, "disturbance=noise", "seed=7", f"hydra.run.dir={name}", *QUIET], tmp_path)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
        outs.append(_metrics(tmp_path / name))
    assert outs[0]["metrics"] == outs[1]["metrics"]
    assert outs[0]["config_hash"] == outs[1]["config_hash"]


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()[:160]
    except OSError:
        return "?"


def _sigkill_launcher_when_a_job_runs(args: list[str], tmp_path: Path, *, within_s: float) -> Path:
    """Start ``nhmr-exp sweep ARGS``, SIGKILL it as soon as one job is running, and assert that
    every process it had started (loky's workers and resource tracker) is gone ``within_s``
    later.  Returns the sweep folder."""
    proc = _spawn([*args, "hydra.sweep.dir=sw"], tmp_path)
    sw = tmp_path / "sw"
    try:
        t0 = time.time()
        while time.time() - t0 < 120:
            if any('"running"' in p.read_text() for p in sw.glob("*/metrics.json")):
                break
            time.sleep(0.2)
        else:
            raise AssertionError("no job started")
        kids = children(proc.pid)
        assert kids, "the joblib launcher started no worker process"
        proc.send_signal(signal.SIGKILL)
        t_kill = time.time()
        while time.time() - t_kill < within_s and any(alive(k) for k in kids):
            time.sleep(0.2)
        left = {k: _cmdline(k) for k in kids if alive(k)}
        assert not left, f"alive {within_s:.0f} s after the launcher was killed: {left}"
        proc.communicate(timeout=10)  # nothing holds its pipes any more
    finally:
        proc.kill()
        proc.communicate()
    return sw


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from /proc")
def test_sigkill_of_a_parallel_sweep_leaves_no_worker_and_resume_finishes_it(tmp_path):
    """SIGKILL of the launcher of `sweep -j 2`: every process it started is gone within ~10 s (the
    parent watchdog every worker arms as it starts: a running job stops at its next block and
    records ``interrupted``), and `--resume` with the same overrides runs what did not complete
    and skips what did."""
    args = [
        "sweep",
        "-j",
        "2",
        "--no-report",
        "seed=0,1,2,3",
        "sim.duration=12",
        "sim.engine=reference",
        "log=off",
        *QUIET,
    ]
    sw = _sigkill_launcher_when_a_job_runs(args, tmp_path, within_s=20)
    statuses = {p.parent.name: _metrics(p.parent)["status"] for p in sw.glob("*/metrics.json")}
    assert "running" not in statuses.values(), statuses  # the watchdog let each job record its end
    done_before = [name for name, s in statuses.items() if s == "completed"]
    res = _spawn([*args, "--resume", "sw"], tmp_path)
    out, err = res.communicate(timeout=600)
    assert res.returncode == 0, err
    assert "4 jobs: 4 completed" in err
    assert (out + err).count("skipped: already completed") == len(done_before)


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from /proc")
def test_a_worker_that_never_got_a_job_ends_with_its_killed_launcher(tmp_path):
    """One job on two workers: the second worker never gets a job, so no job arms its watchdog;
    it must end with its launcher all the same (joblib's idle timeout alone would keep it for
    minutes)."""
    args = ["sweep", "-j", "2", "--no-report", "seed=0", "sim.duration=12", "sim.engine=reference", "log=off", *QUIET]
    sw = _sigkill_launcher_when_a_job_runs(args, tmp_path, within_s=20)
    assert _metrics(sw / "0")["status"] == "interrupted"


@pytest.mark.slow
def test_a_full_disk_is_one_line_and_exit_1(tmp_path):
    """The log fills a 300 kB tmpfs mid-run: one error line naming the cause, exit 1, no traceback
    (app.log's own failure included), and metrics.json left whole (the last record written)."""
    import shutil
    import subprocess
    import sys

    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("needs root and mount(8) to make a small full file system (tmpfs)")
    disk = tmp_path / "disk"
    disk.mkdir()
    made = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(disk)], capture_output=True, text=True
    )
    if made.returncode != 0:
        pytest.skip(f"mount -t tmpfs failed: {made.stderr.strip().splitlines()[:1]}")
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "nhmr_exp.cli", "run", "sim.duration=20", f"hydra.run.dir={disk / 'r'}"],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert proc.returncode == 1, proc.stderr
        lines = [line for line in proc.stderr.splitlines() if line.strip()]
        assert lines == [lines[0]] and "No space left on device" in lines[0], proc.stderr[-2000:]
        assert "Traceback" not in proc.stderr
        json.loads((disk / "r" / "metrics.json").read_text())  # whole, not a part
    finally:
        subprocess.run(["umount", str(disk)], capture_output=True)
