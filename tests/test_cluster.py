"""Scale-out for real: a 2-job sweep on a one-node SLURM (scripts/slurm-local.sh) and on a local Ray
(in its own virtualenv, scripts/ray-venv.sh).

The sweep tests are slow and never hang: every subprocess has a timeout, runs in its own session and
writes to files (a grandchild holding a pipe cannot block the test), and what a test started it
stops by pid. Where a machine cannot provide SLURM or Ray, the test skips and names the command
and its first error line. The set-up is done by `.ci/run` (`make slurm-up ray-venv`); the tests
do it themselves only where ``CI`` or ``NHMR_CLUSTER_INSTALL=1`` is set (apt-get needs root, the
Ray venv ~430 MB), else they skip and say which make target to run.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SLURM_SCRIPT = ROOT / "scripts" / "slurm-local.sh"
RAY_SCRIPT = ROOT / "scripts" / "ray-venv.sh"
SLURM_DIR = Path(os.environ.get("NHMR_SLURM_DIR", "/tmp/nhmr-slurm"))
SLURM_CONF = SLURM_DIR / "slurm.conf"
RAY_VENV = Path(os.environ.get("NHMR_RAY_VENV", ROOT / ".venv-ray"))
TINY = ["sim.duration=1", "sim.steady_state_from=0.5", "log=off"]
QUIET = ["hydra/hydra_logging=disabled", "hydra/job_logging=disabled"]
INSTALL_TIMEOUT = 1500  # [s] apt-get install / building .venv-ray, only where the tests may install
SWEEP_TIMEOUT = (
    300  # [s] a 2-job sweep takes ~15 s (SLURM) / ~10 s (Ray) here; without accounting a lost job would wait forever
)


def _may_install() -> bool:
    return os.environ.get("CI", "") not in ("", "0", "false") or os.environ.get("NHMR_CLUSTER_INSTALL", "") == "1"


def _run(
    cmd: list[str], *, timeout: float, cwd: Path | None = None, env: dict | None = None, log: Path | None = None
) -> tuple[int | None, str]:
    """Run `cmd` in its own session with its output in a file; on timeout kill its process group.

    Returns
    -------
    (returncode or None on timeout, combined stdout+stderr text)
    """
    fd, name = tempfile.mkstemp(prefix="nhmr-cluster-", suffix=".log") if log is None else (None, str(log))
    out = open(name, "wb") if fd is None else os.fdopen(fd, "wb")
    try:
        proc = subprocess.Popen(
            cmd,
            cwd=cwd,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        try:
            rc: int | None = proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
            rc = None
        except BaseException:  # pytest-timeout, Ctrl-C: leave nothing running behind
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
            raise
    finally:
        out.close()
    text = Path(name).read_text(errors="replace")
    if log is None:
        os.unlink(name)
    return rc, text


def _first_error(text: str) -> str:
    lines = [ln for ln in text.splitlines() if ln.strip()]
    for ln in lines:
        if ln.startswith(("slurm-local:", "ray-venv:", "error", "ERROR", "E:")):
            return ln
    return lines[0] if lines else "(no output)"


# --------------------------------------------------------------------------
# SLURM
# --------------------------------------------------------------------------


def test_slurm_conf_fits_this_machine_without_cgroups(tmp_path):
    """The slurm.conf `up` writes (`conf` prints it; bash only, no SLURM needed): no cgroup plugins, a
    per-CPU memory default so that two tasks share the node, the node as this machine, state in the scratch folder."""
    res = subprocess.run(
        ["bash", str(SLURM_SCRIPT), "conf"],
        env=dict(os.environ, NHMR_SLURM_DIR=str(tmp_path)),
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert res.returncode == 0, res.stderr
    lines = [ln for ln in res.stdout.splitlines() if ln and not ln.startswith("#")]
    conf = dict(ln.split("=", 1) for ln in lines if " " not in ln)
    assert conf["ProctrackType"] == "proctrack/linuxproc" and conf["TaskPlugin"] == "task/none"
    assert conf["JobAcctGatherType"] == "jobacct_gather/none"
    assert conf["SelectType"] == "select/cons_tres" and conf["SelectTypeParameters"] == "CR_CPU_Memory"
    assert int(conf["DefMemPerCPU"]) > 0
    for key in ("StateSaveLocation", "SlurmdSpoolDir", "SlurmctldPidFile", "SlurmdPidFile"):
        assert Path(conf[key]).is_relative_to(tmp_path), key
    host = subprocess.run(["hostname", "-s"], capture_output=True, text=True, timeout=10).stdout.strip()
    assert conf["SlurmctldHost"] == host
    (node,) = [dict(kv.split("=", 1) for kv in ln.split()) for ln in lines if ln.startswith("NodeName=")]
    mem_total_mb = int(Path("/proc/meminfo").read_text().split("MemTotal:")[1].split()[0]) // 1024
    assert node["NodeName"] == host and int(node["CPUs"]) == os.cpu_count()
    assert 0.5 * mem_total_mb < int(node["RealMemory"]) < mem_total_mb
    (part,) = [ln for ln in lines if ln.startswith("PartitionName=")]
    assert "PartitionName=debug " in part and "Default=YES" in part and f"Nodes={host}" in part
    assert not list(tmp_path.iterdir())  # `conf` writes nothing


def test_slurm_down_stops_only_the_pids_up_recorded(tmp_path):
    """`down` stops the daemons by the pids `up` recorded, and nothing else (here: stand-in processes)."""
    recorded = subprocess.Popen(["sleep", "300"], start_new_session=True)
    other = subprocess.Popen(["sleep", "300"], start_new_session=True)
    try:
        (tmp_path / "slurmd.pid").write_text(f"{recorded.pid}\n")
        res = subprocess.run(
            ["bash", str(SLURM_SCRIPT), "down"],
            env=dict(os.environ, NHMR_SLURM_DIR=str(tmp_path)),
            capture_output=True,
            text=True,
            timeout=30,
        )
        assert res.returncode == 0, res.stderr
        assert recorded.wait(timeout=10) == -signal.SIGTERM
        assert other.poll() is None
        assert not (tmp_path / "slurmd.pid").exists()
        assert f"stopped slurmd (pid {recorded.pid})" in res.stdout
    finally:
        for proc in (recorded, other):
            proc.kill()
            proc.wait(timeout=10)


def _slurm_env() -> dict:
    return dict(os.environ, SLURM_CONF=str(SLURM_CONF))


def _slurm_answers() -> bool:
    if not SLURM_CONF.is_file() or shutil.which("sinfo") is None:
        return False
    try:
        res = subprocess.run(["sinfo", "-h", "-o", "%T"], env=_slurm_env(), capture_output=True, text=True, timeout=3)
    except subprocess.TimeoutExpired:  # a stale slurm.conf: sinfo retries a dead slurmctld for ~10 s
        return False
    return res.returncode == 0 and res.stdout.strip() in ("idle", "mixed", "allocated", "completing")


@pytest.fixture(scope="module")
def slurm():
    """A one-node SLURM answering at $SLURM_CONF: reused if up, else started by the script (and stopped after)."""
    if _slurm_answers():
        yield SLURM_CONF
        return
    if shutil.which("slurmctld") is None or shutil.which("munged") is None:
        if not _may_install():
            pytest.skip(
                "SLURM not installed: run `make slurm-up` (scripts/slurm-local.sh install && up; needs root), "
                "or set NHMR_CLUSTER_INSTALL=1"
            )
        rc, text = _run(["bash", str(SLURM_SCRIPT), "install"], timeout=INSTALL_TIMEOUT)
        if rc != 0:
            pytest.skip(f"`scripts/slurm-local.sh install` failed: {_first_error(text)}")
    rc, text = _run(["bash", str(SLURM_SCRIPT), "up"], timeout=90)
    try:
        if rc != 0:
            pytest.skip(
                f"`scripts/slurm-local.sh up` failed ({'timeout' if rc is None else f'exit {rc}'}): "
                f"{_first_error(text)}"
            )
        yield SLURM_CONF
    finally:
        _run(["bash", str(SLURM_SCRIPT), "down"], timeout=60)


def _scontrol_tasks(array_id: str, settle: float) -> list[dict[str, str]]:
    """The array's tasks as `scontrol -o show job` lists them (key=value), once none is still
    RUNNING/COMPLETING or after `settle` seconds: submitit returns as soon as a task has written its
    result, a moment before SLURM records the task as ended."""
    deadline = time.monotonic() + settle
    while True:
        res = subprocess.run(
            ["scontrol", "-o", "show", "job", array_id], env=_slurm_env(), capture_output=True, text=True, timeout=30
        )
        assert res.returncode == 0, res.stderr
        tasks = [
            dict(kv.split("=", 1) for kv in line.split() if "=" in kv)
            for line in res.stdout.splitlines()
            if line.strip()
        ]
        if time.monotonic() > deadline or not {t.get("JobState") for t in tasks} & {"PENDING", "RUNNING", "COMPLETING"}:
            return tasks
        time.sleep(0.5)


def _cancel_array(sweep: Path) -> None:
    """After a timed-out sweep: scancel the arrays it submitted (their ids are submitit's folder names)."""
    ids = {p.name.split("_")[0] for p in (sweep / ".submitit").glob("*") if p.name.split("_")[0].isdigit()}
    for job_id in ids:
        subprocess.run(["scancel", job_id], env=_slurm_env(), capture_output=True, timeout=30)


@pytest.mark.slow
@pytest.mark.timeout(INSTALL_TIMEOUT + SWEEP_TIMEOUT + 200)  # the module's fixture may install SLURM first
@pytest.mark.parametrize("entry", ["app", "cli"])
def test_slurm_sweep_runs_two_jobs_as_a_slurm_array(slurm, tmp_path, entry):
    """`hydra/launcher=slurm` through submitit's sbatch, for real: two completed jobs with their metrics,
    which SLURM ran as the two tasks of one job array on this node. `app` is Hydra's own entry point
    (``python -m nhmr_exp.app -m``), `cli` is ``nhmr-exp sweep`` (which also builds the report)."""
    sweep = tmp_path / "sw"
    args = [
        "controller=smc_rbf,fosmc_rbf",
        *TINY,
        "hydra/launcher=slurm",
        "hydra.launcher.partition=debug",
        "hydra.launcher.timeout_min=5",
        "hydra.launcher.mem_gb=1",
        f"hydra.sweep.dir={sweep}",
        *QUIET,
    ]
    if entry == "app":
        cmd = [sys.executable, "-m", "nhmr_exp.app", "-m", *args]
    else:
        cmd = [str(Path(sys.executable).with_name("nhmr-exp")), "sweep", *args]
    t0 = time.perf_counter()
    rc, out = _run(cmd, cwd=tmp_path, env=_slurm_env(), timeout=SWEEP_TIMEOUT)
    wall = time.perf_counter() - t0
    if rc is None:
        _cancel_array(sweep)
    print(f"\nSLURM 2-job sweep via {entry}: {wall:.1f} s")
    assert rc == 0, f"sweep {'timed out' if rc is None else f'exit {rc}'}:\n{out[-3000:]}"
    jobs = {int(p.parent.name): json.loads(p.read_text()) for p in sweep.glob("*/metrics.json")}
    assert sorted(jobs) == [0, 1]
    assert {j["controller"] for j in jobs.values()} == {"smc_rbf", "fosmc_rbf"}
    for job in jobs.values():
        assert job["status"] == "completed"
        assert job["metrics"]["l2.eta1"] > 0 and job["metrics"]["l2.eta2"] > 0
    assert (
        "hydra_submitit_launcher.submitit_launcher.SlurmLauncher" in (sweep / "0" / ".hydra" / "hydra.yaml").read_text()
    )
    # SLURM ran them: submitit's folders are named by the array's job id, each task's log has
    # submitit's JobEnvironment with that SLURM job id, and scontrol knows both tasks as completed
    task_dirs = sorted(
        p.name for p in (sweep / ".submitit").iterdir() if p.is_dir() and re.fullmatch(r"\d+_\d+", p.name)
    )
    assert len(task_dirs) == 2, sorted(p.name for p in (sweep / ".submitit").iterdir())
    array_id = task_dirs[0].split("_")[0]
    assert task_dirs == [f"{array_id}_0", f"{array_id}_1"]
    for d in task_dirs:
        log_out = next((sweep / ".submitit" / d).glob("*_log.out")).read_text()
        assert f"JobEnvironment(job_id={d}," in log_out
    tasks = _scontrol_tasks(array_id, settle=60)
    assert sorted(t["ArrayTaskId"] for t in tasks) == ["0", "1"]
    assert {t["ArrayJobId"] for t in tasks} == {array_id}
    assert {t["JobState"] for t in tasks} == {"COMPLETED"}
    assert {t["Partition"] for t in tasks} == {"debug"}
    if entry == "cli":
        assert (sweep / "report" / "table1.md").is_file()


# --------------------------------------------------------------------------
# Ray (in .venv-ray: hydra-ray-launcher pins cloudpickle < 3 and pulls ray 2.x)
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ray_python() -> Path:
    py = RAY_VENV / "bin" / "python"
    stamp = RAY_VENV / ".installed-stamp"
    if not stamp.is_file():
        if not _may_install():
            pytest.skip(
                f"no Ray virtualenv at {RAY_VENV}: run `make ray-venv` (scripts/ray-venv.sh), "
                "or set NHMR_CLUSTER_INSTALL=1"
            )
        rc, text = _run(["bash", str(RAY_SCRIPT), str(RAY_VENV)], timeout=INSTALL_TIMEOUT, cwd=ROOT)
        if rc != 0:
            pytest.skip(
                f"`scripts/ray-venv.sh` failed ({'timeout' if rc is None else f'exit {rc}'}): {_first_error(text)}"
            )
    return py


def _pids_with_marker(marker: str) -> list[int]:
    """The processes whose environment carries `marker` (every process the sweep started inherits it)."""
    found = []
    needle = marker.encode()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            if needle in (entry / "environ").read_bytes():
                found.append(int(entry.name))
        except OSError:
            continue
    return found


def _stop_pids(pids: list[int], grace: float = 10.0) -> None:
    for pid in pids:
        try:
            os.kill(pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
    deadline = time.monotonic() + grace
    while time.monotonic() < deadline and any(Path(f"/proc/{p}").exists() for p in pids):
        time.sleep(0.2)
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


@pytest.mark.slow
@pytest.mark.timeout(INSTALL_TIMEOUT + SWEEP_TIMEOUT + 120)  # the fixture may build .venv-ray first
def test_ray_sweep_runs_two_jobs_on_a_local_ray(ray_python, tmp_path):
    """`hydra/launcher=ray_local` in .venv-ray: the launcher starts Ray in-process (2 CPUs, no dashboard,
    no usage stats), the two jobs run in Ray workers and write the usual sweep layout; afterwards no
    process the sweep started is left (those still alive are stopped by pid, and the test fails)."""
    sweep = tmp_path / "sw"
    marker = f"NHMR_CLUSTER_TEST={uuid.uuid4().hex}"
    ray_tmp = Path(
        tempfile.mkdtemp(prefix="nr", dir="/tmp")
    )  # short: Ray's unix sockets live below it (108-byte limit)
    # current Ray turns token authentication on; with RAY_AUTH_TOKEN_PATH set the file must exist (mode 600),
    # and the machine's ~/.ray stays untouched
    token = ray_tmp / "auth_token"
    token.write_text(secrets.token_hex(32) + "\n")
    token.chmod(0o600)
    env = dict(
        os.environ,
        RAY_USAGE_STATS_ENABLED="0",
        RAY_TMPDIR=str(ray_tmp),
        RAY_AUTH_TOKEN_PATH=str(token),
        NHMR_CLUSTER_TEST=marker.split("=", 1)[1],
    )
    env.pop("VIRTUAL_ENV", None)
    cmd = [
        str(ray_python),
        "-m",
        "nhmr_exp.app",
        "-m",
        "controller=smc_rbf,fosmc_rbf",
        *TINY,
        "hydra/launcher=ray_local",
        f"hydra.sweep.dir={sweep}",
        *QUIET,
    ]
    t0 = time.perf_counter()
    try:
        rc, out = _run(cmd, cwd=tmp_path, env=env, timeout=SWEEP_TIMEOUT)
        wall = time.perf_counter() - t0
        print(f"\nRay 2-job sweep: {wall:.1f} s")
        time.sleep(1.0)  # Ray's atexit shutdown reaps its own processes
        left = _pids_with_marker(marker)
    finally:
        _stop_pids(_pids_with_marker(marker))
        shutil.rmtree(ray_tmp, ignore_errors=True)
    assert rc == 0, f"sweep {'timed out' if rc is None else f'exit {rc}'}:\n{out[-3000:]}"
    jobs = {int(p.parent.name): json.loads(p.read_text()) for p in sweep.glob("*/metrics.json")}
    assert sorted(jobs) == [0, 1]
    assert {j["controller"] for j in jobs.values()} == {"smc_rbf", "fosmc_rbf"}
    for job in jobs.values():
        assert job["status"] == "completed"
        assert job["metrics"]["l2.eta1"] > 0
    assert (
        "hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher"
        in (sweep / "0" / ".hydra" / "hydra.yaml").read_text()
    )
    # the jobs ran in Ray worker processes, not in the driver: Ray forwards their stderr prefixed with the worker's pid
    assert re.search(r"\(\w+ pid=\d+\).*\[job 0 smc_rbf\] completed", out), out[-3000:]
    assert left == [], f"processes of the sweep still alive 1 s after it ended: {left}"
