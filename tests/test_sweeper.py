"""The sweep plugins (hydra_plugins/nhmr_exp, nhmr_exp/sweeping.py): the composition cache
builds exactly Hydra's job configs, the pre-launch check still stops bad sweeps, and the
joblib launcher variant runs jobs like Hydra's."""

from __future__ import annotations

import json

import pytest
from hydra._internal.config_loader_impl import ConfigLoaderImpl
from hydra._internal.utils import create_config_search_path
from hydra.types import RunMode
from omegaconf import OmegaConf

from nhmr_exp import schema, sweeping
from nhmr_exp.paths import CONF_DIR


@pytest.fixture(scope="module")
def loaders():
    schema.register()
    hydra_loader = ConfigLoaderImpl(config_search_path=create_config_search_path(str(CONF_DIR)))
    master = hydra_loader.load_configuration(
        config_name="config", run_mode=RunMode.MULTIRUN,
        overrides=["hydra/launcher=nhmr_joblib", "hydra.launcher.n_jobs=2", "hydra.sweep.dir=sw",
                   "hydra/hydra_logging=disabled", "hydra/job_logging=disabled"])
    return hydra_loader, sweeping.CachingConfigLoader.wrap(hydra_loader), master


JOBS = [
    ["seed=0"],
    ["seed=7"],
    ["controller=smc_rbf", "seed=1"],
    ["controller=smc_rbf", "seed=2", "gains.alpha=0.5"],
    ["controller=smc_rbf", "gains.alpha=0.5", "seed=2"],          # order of config overrides
    ["controller=fosmc_rbf_nochi", "robot=nominal", "sim=short", "gains.alpha=0.55"],
    ["experiment=definitions"],
    ["experiment=definitions", "seed=3"],
    ["+extra_note=hello", "seed=4"],                               # append a key
    ["+extra_note=other"],                                         # ... with another value
    ["~measurement", "seed=5"],                                    # delete a node
    ["log=off", "initial.offset=[0.1,0.0]"],
    ["disturbance=none", "trajectory=circle", "controller=smc_rbf"],
    ["hydra.job.chdir=false", "seed=6"],                           # a hydra key: composed by Hydra
]


@pytest.mark.parametrize("overrides", JOBS, ids=[" ".join(j) for j in JOBS])
def test_cached_composition_equals_hydra(loaders, overrides):
    hydra_loader, caching, master = loaders
    expected = hydra_loader.load_sweep_config(master, list(overrides))
    # twice: the first may compose, the second is built from the cache
    for _ in range(2):
        got = caching.load_sweep_config(master, list(overrides))
        assert OmegaConf.to_yaml(got) == OmegaConf.to_yaml(expected)
        assert OmegaConf.is_struct(got) and not OmegaConf.is_readonly(got.hydra)
        assert OmegaConf.to_container(got.hydra.overrides) == OmegaConf.to_container(expected.hydra.overrides)


def test_cache_composes_once_per_group_combination(loaders):
    _, caching, master = loaders
    fresh = sweeping.CachingConfigLoader.wrap(loaders[0])  # a new token: an empty cache
    before = dict(sweeping.STATS)
    for c in ("smc_rbf", "fosmc_rbf"):
        for seed in range(5):
            fresh.load_sweep_config(master, [f"controller={c}", f"seed={seed}"])
    assert sweeping.STATS["composed"] - before["composed"] == 2
    assert sweeping.STATS["from_cache"] - before["from_cache"] == 8


def test_cached_configs_are_independent_copies(loaders):
    _, caching, master = loaders
    a = caching.load_sweep_config(master, ["seed=11"])
    a.seed = 99
    b = caching.load_sweep_config(master, ["seed=12"])
    assert b.seed == 12 and a.seed == 99


@pytest.mark.parametrize("bad, match", [
    ("seed=abc", "seed=abc"),
    ("gains.no_such_gain=1", "no_such_gain"),
    ("~no_such_node", "no_such_node"),
])
def test_cached_loader_raises_like_hydra(loaders, bad, match):
    from hydra.errors import ConfigCompositionException

    hydra_loader, caching, master = loaders
    with pytest.raises(ConfigCompositionException, match=match):
        hydra_loader.load_sweep_config(master, ["controller=smc_rbf", bad])
    with pytest.raises(ConfigCompositionException, match=match):
        caching.load_sweep_config(master, ["controller=smc_rbf", bad])


CHECKED = [
    *JOBS,
    ["controller=smc_rbf", "seed=abc"],                            # wrong type
    ["controller=smc_rbf", "gains.no_such_gain=1"],                # not in the struct
    ["~no_such_node"],                                             # delete what is not there
    ["seed=3", "+seed=4"],                                         # append what exists
    ["controller=smc_rbf", "controller.alpha=0.5"],                # a key of another option only
    ["initial.offset=[0.1,"],                                      # not an override
    ["hydra.job.chdir=maybe"],                                     # a hydra key: composed by Hydra
    ["hydra={job:{chdir:false}}", "seed=1"],                       # the hydra node as a dict
    ["+tag=${hydra.sweep.dir}", "~tag"],                           # deleting a value that needs hydra
    ["+tag=${hydra.job.chdir}", "+tag=[1]"],                       # appending over one
    ["seed=choice(1)"],                                            # sweep syntax in a job
]


@pytest.mark.parametrize("overrides", CHECKED, ids=[" ".join(j) for j in CHECKED])
def test_override_check_raises_what_composition_raises(loaders, overrides):
    """check_sweep_config (the sweep check's path for jobs whose composition is cached) fails
    exactly where Hydra's composition fails, with the same exception and message."""
    hydra_loader, _, master = loaders
    caching = sweeping.CachingConfigLoader.wrap(hydra_loader)
    caching.load_sweep_config(master, ["seed=0"])  # the cache holds the default composition ...
    caching.load_sweep_config(master, ["controller=smc_rbf"])  # ... and the smc_rbf one

    def outcome(fn):
        try:
            fn(master, list(overrides))
        except Exception as exc:  # noqa: BLE001 - compared, not swallowed
            return type(exc), str(exc)
        return None

    before = dict(sweeping.STATS)
    expected = outcome(hydra_loader.load_sweep_config)
    assert outcome(caching.check_sweep_config) == expected
    assert outcome(caching.check_sweep_config) == expected  # from the cached task config
    if not any(o.startswith("hydra") for o in overrides) and "[0.1," not in str(overrides):
        assert sweeping.STATS["checked"] > before["checked"]  # the cheap path was tried
    if expected is None and "${hydra" not in str(overrides):
        assert sweeping.STATS["checked_in_full"] == before["checked_in_full"]  # ... and was enough


def test_wrap_leaves_other_loaders_alone(loaders):
    class Other:
        pass

    other = Other()
    assert sweeping.CachingConfigLoader.wrap(other) is other
    caching = loaders[1]
    assert sweeping.CachingConfigLoader.wrap(caching) is caching


SHORT = ["sim.duration=0.5", "sim.steady_state_from=0.25", "log=off"]


def _jobs(folder):
    return sorted(folder.glob("*/metrics.json"))


def test_bad_value_in_a_value_axis_stops_the_sweep_before_any_job(cli, tmp_path):
    """The sweeper's check composes every job (from the cache) and catches the bad third
    value before a job runs."""
    res = cli("sweep", *SHORT, "controller=smc_rbf,fosmc_rbf", "seed=0,1,abc", "hydra.sweep.dir=sw")
    assert res.exit_code != 0
    assert "seed=abc" in res.output
    assert _jobs(tmp_path / "sw") == []


def test_key_missing_in_one_group_option_stops_the_sweep(tmp_path):
    """Straight through Hydra (no CLI pre-check): controller.alpha exists for fosmc_rbf only,
    so the smc_rbf jobs cannot be composed; the sweeper's check stops the sweep first."""
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "nhmr_exp.app", "-m", *SHORT, "controller=fosmc_rbf,smc_rbf",
         "controller.alpha=0.5,0.6", "hydra.sweep.dir=sw2", "hydra/hydra_logging=disabled",
         "hydra/job_logging=disabled"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0
    assert "controller.alpha" in proc.stderr
    assert _jobs(tmp_path / "sw2") == []


@pytest.mark.parametrize("extra", [
    [],                                                   # nhmr sweeper, cache on
    ["hydra.sweeper.cache_compositions=false"],           # nhmr sweeper, Hydra's loader
    ["hydra/sweeper=hydra_basic"],                        # Hydra's own sweeper class
])
def test_sweeps_give_the_same_jobs_either_way(cli, tmp_path, extra):
    res = cli("sweep", "--no-report", *SHORT, "controller=smc_rbf,fosmc_rbf", "seed=0,1",
              "+extra_note=x", "hydra.sweep.dir=sw", *extra)
    assert res.exit_code == 0, res.output
    recs = [json.loads(p.read_text()) for p in _jobs(tmp_path / "sw")]
    assert len(recs) == 4 and all(r["status"] == "completed" for r in recs)
    got = sorted((r["controller"], r["seed"], r["metrics"]["l2.eta1"]) for r in recs)
    ref_dir = tmp_path / "ref"
    res = cli("sweep", "--no-report", *SHORT, "controller=smc_rbf,fosmc_rbf", "seed=0,1",
              "+extra_note=x", f"hydra.sweep.dir={ref_dir}", "hydra/sweeper=hydra_basic",
              "hydra.sweeper.max_batch_size=1")
    assert res.exit_code == 0, res.output
    ref = sorted((r["controller"], r["seed"], r["metrics"]["l2.eta1"])
                 for r in (json.loads(p.read_text()) for p in _jobs(ref_dir)))
    assert got == ref
    for p in _jobs(tmp_path / "sw"):
        saved = OmegaConf.load(p.parent / ".hydra" / "config.yaml")
        assert saved.extra_note == "x"


def test_nhmr_joblib_launcher_runs_jobs_in_two_workers(cli, tmp_path):
    res = cli("sweep", "--no-report", *SHORT, "controller=smc_rbf,fosmc_rbf_nochi,fosmc_rbf",
              "seed=0,1", "hydra/launcher=nhmr_joblib", "hydra.launcher.n_jobs=2", "hydra.sweep.dir=sw")
    assert res.exit_code == 0, res.output
    recs = [json.loads(p.read_text()) for p in _jobs(tmp_path / "sw")]
    assert len(recs) == 6 and all(r["status"] == "completed" for r in recs)
    # the job folders are Hydra's (overrides.yaml per job), the shared state file is gone
    for p in _jobs(tmp_path / "sw"):
        ovr = OmegaConf.load(p.parent / ".hydra" / "overrides.yaml")
        assert any(str(o).startswith("controller=") for o in ovr)
    assert not list((tmp_path / "sw").glob(".launcher_state_*"))


def test_bad_sweeper_option_is_one_line(cli):
    res = cli("sweep", *SHORT, "seed=0,1", "hydra.sweeper.validate=sometimes")
    assert res.exit_code != 0
    assert "hydra.sweeper.validate" in res.output


def test_default_sweeper_is_ours_and_experiments_can_replace_it(tmp_path):
    import subprocess
    import sys

    def sweeper(*args):
        proc = subprocess.run([sys.executable, "-m", "nhmr_exp.app", *args, "--cfg", "hydra"],
                              cwd=tmp_path, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        return OmegaConf.create(proc.stdout).hydra.sweeper

    assert sweeper()._target_ == "hydra_plugins.nhmr_exp.NhmrBasicSweeper"
    assert sweeper("hydra/sweeper=hydra_basic")._target_.endswith("core_plugins.basic_sweeper.BasicSweeper")
    assert "optuna" in sweeper("experiment=tune_gains")._target_


# --------------------------------------------------------------------------- nhmr_pool launcher


def _records(folder):
    return sorted((r["controller"], r["seed"], r["status"], r["metrics"].get("l2.eta1"))
                  for r in (json.loads(p.read_text()) for p in _jobs(folder)))


@pytest.mark.parametrize("workers", [1, 2])
def test_nhmr_pool_gives_the_jobs_of_the_basic_launcher(cli, tmp_path, workers):
    grid = ["controller=smc_rbf,fosmc_rbf_nochi,fosmc_rbf", "seed=0,1"]
    res = cli("sweep", "--no-report", *SHORT, *grid, "hydra/launcher=nhmr_pool",
              f"hydra.launcher.n_jobs={workers}", "hydra.sweep.dir=pool")
    assert res.exit_code == 0, res.output
    res = cli("sweep", "--no-report", *SHORT, *grid, "hydra.sweep.dir=basic")
    assert res.exit_code == 0, res.output
    pool, basic = _records(tmp_path / "pool"), _records(tmp_path / "basic")
    assert len(pool) == 6 and all(r[2] == "completed" for r in pool)
    assert pool == basic
    for p in _jobs(tmp_path / "pool"):
        assert (p.parent / ".hydra" / "config.yaml").is_file()


def test_nhmr_pool_workers_return_hydras_job_returns(cli, tmp_path, monkeypatch):
    """What the pool's workers send back (PooledJobReturn: the configs unpickled on first
    access) equals the JobReturns of the same jobs run in the launching process."""
    from hydra.core.utils import JobStatus

    got = {}
    real = sweeping.pool_launch

    def spy(launcher, job_overrides, initial_job_idx):
        rets = real(launcher, job_overrides, initial_job_idx)
        got[int(launcher.n_jobs)] = rets
        return rets

    monkeypatch.setattr(sweeping, "pool_launch", spy)
    for workers in (2, 1):
        res = cli("sweep", "--no-report", *SHORT, "controller=smc_rbf,fosmc_rbf", "seed=0,1",
                  "hydra/launcher=nhmr_pool", f"hydra.launcher.n_jobs={workers}", f"hydra.sweep.dir=sw{workers}")
        assert res.exit_code == 0, res.output
    pooled, local = got[2], got[1]
    assert [type(r) for r in pooled] == [sweeping.PooledJobReturn] * 4
    assert all(type(r) is not sweeping.PooledJobReturn for r in local)
    assert all(r._loaded is None for r in pooled)  # nothing unpickled by the sweep itself
    for p, q in zip(pooled, local):
        assert p.status == q.status == JobStatus.COMPLETED
        assert p.return_value == q.return_value and p.task_name == q.task_name
        assert list(p.overrides) == list(q.overrides)
        assert p.working_dir == q.working_dir.replace("sw1", "sw2")
        assert OmegaConf.to_yaml(p.cfg) == OmegaConf.to_yaml(q.cfg)
        assert p.hydra_cfg.hydra.job.num == q.hydra_cfg.hydra.job.num
        same = {"sw2": "sw1", "n_jobs: 2": "n_jobs: 1", "n_jobs=2": "n_jobs=1"}  # the two sweeps' differences
        text = OmegaConf.to_yaml(p.hydra_cfg)
        for a, b in same.items():
            text = text.replace(a, b)
        assert text == OmegaConf.to_yaml(q.hydra_cfg)
    # settable like a JobReturn's fields
    pooled[0].cfg = None
    assert pooled[0].cfg is None and pooled[0].hydra_cfg is not None


def test_nhmr_pool_workers_run_with_the_inherited_objects_frozen(cli, tmp_path, monkeypatch):
    """The workers' collector ignores what they inherit (gc.freeze before the fork); the
    launching process is unfrozen again once the sweep returns."""
    import gc
    import os

    real = sweeping._run_one

    def spy(*args, **kwargs):
        (tmp_path / f"freeze_{os.getpid()}_{args[3]}").write_text(str(gc.get_freeze_count()))
        return real(*args, **kwargs)

    monkeypatch.setattr(sweeping, "_run_one", spy)
    assert gc.get_freeze_count() == 0
    res = cli("sweep", "--no-report", *SHORT, "seed=0,1,2,3", "-j", "2", "hydra.sweep.dir=sw")
    assert res.exit_code == 0, res.output
    counts = [int(p.read_text()) for p in tmp_path.glob("freeze_*")]
    assert len(counts) == 4 and min(counts) > 10_000  # the modules, numba's code, Hydra's state
    assert gc.get_freeze_count() == 0


def test_gc_frozen_leaves_an_existing_freeze_alone(monkeypatch):
    import gc

    calls = []
    real_freeze, real_unfreeze = gc.freeze, gc.unfreeze
    monkeypatch.setattr(gc, "freeze", lambda: (calls.append("freeze"), real_freeze())[1])
    monkeypatch.setattr(gc, "unfreeze", lambda: (calls.append("unfreeze"), real_unfreeze())[1])
    real_freeze()
    try:
        with sweeping._gc_frozen():
            assert gc.get_freeze_count() > 0
        assert calls == [] and gc.get_freeze_count() > 0  # someone else's freeze: untouched
    finally:
        real_unfreeze()
    with sweeping._gc_frozen():
        assert gc.get_freeze_count() > 0
    assert calls == ["freeze", "unfreeze"] and gc.get_freeze_count() == 0


def test_pooled_job_return_of_a_failed_job_reraises_and_behaves_as_a_job_return():
    import copy
    import dataclasses
    import pickle

    import cloudpickle
    from hydra.core.utils import JobReturn, JobStatus

    cfg, hydra_cfg = OmegaConf.create({"seed": 3}), OmegaConf.create({"hydra": {"job": {"num": 7}}})
    failed = JobReturn(overrides=["seed=3"], cfg=cfg, hydra_cfg=hydra_cfg, working_dir="sw/7",
                       task_name="app", status=JobStatus.FAILED, _return_value=ValueError("boom"))
    got = pickle.loads(cloudpickle.dumps(sweeping.PooledJobReturn.of(failed)))  # as pool_launch gets it
    assert got._loaded is None and got.status == JobStatus.FAILED
    with pytest.raises(ValueError, match="boom"):
        got.return_value
    assert got.cfg == cfg and got.hydra_cfg == hydra_cfg and got.overrides == ["seed=3"]
    assert got.working_dir == "sw/7" and got.task_name == "app"
    # once loaded, the blob is gone: pickling it again carries the configs once
    assert got._configs is None and pickle.loads(cloudpickle.dumps(got)).cfg == cfg
    # Hydra's dataclass interface
    done = dataclasses.replace(got, status=JobStatus.COMPLETED, _return_value=0.5)
    assert type(done) is sweeping.PooledJobReturn and done.return_value == 0.5 and done.cfg == cfg
    assert dataclasses.asdict(got)["hydra_cfg"] == {"hydra": {"job": {"num": 7}}}
    assert [f.name for f in dataclasses.fields(got)] == [f.name for f in dataclasses.fields(JobReturn)]
    assert copy.deepcopy(got).cfg == cfg
    empty = sweeping.PooledJobReturn(status=JobStatus.COMPLETED, _return_value=1.0)
    assert empty.cfg is None and empty.hydra_cfg is None and empty.return_value == 1.0


def test_nhmr_pool_records_an_invalid_job_and_runs_the_others(cli, tmp_path):
    res = cli("sweep", "--no-report", *SHORT, "controller=smc_rbf", "gains.k1=1.0,-1.0",
              "hydra/launcher=nhmr_pool", "hydra.launcher.n_jobs=2", "hydra.sweep.dir=sw")
    assert res.exit_code == 1, res.output
    statuses = sorted(json.loads(p.read_text())["status"] for p in _jobs(tmp_path / "sw"))
    assert statuses == ["completed", "failed"]


@pytest.mark.parametrize("bad", ["0", "-2", "two"])
def test_nhmr_pool_bad_n_jobs_is_one_line(cli, bad):
    res = cli("sweep", *SHORT, "seed=0,1", "hydra/launcher=nhmr_pool", f"hydra.launcher.n_jobs={bad}")
    assert res.exit_code != 0
    assert "n_jobs" in res.output and "Traceback" not in res.output


def _children(pid):
    """PIDs of the live child processes of ``pid`` (from /proc)."""
    import os

    kids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                kids.append(int(entry))
    return kids


def _alive(pid):
    import os

    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False
    return bool(os)


def _ignore_sigint():
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _start_long_pool_sweep(tmp_path, n_jobs=4, sigint_ignored=False):
    """A sweep of long jobs (reference loop, 120 s each) on 2 workers, started in its own
    process group; returns (process, the two jobs' folders once both are running)."""
    import os
    import subprocess
    import sys
    import time

    env = dict(os.environ)
    env.pop("NHMR_RESUME", None)
    proc = subprocess.Popen(
        [sys.executable, "-m", "nhmr_exp.cli", "sweep", "--no-report", "sim.duration=120",
         "sim.engine=reference", "log=off", f"seed=range(0,{n_jobs})", "hydra/launcher=nhmr_pool",
         "hydra.launcher.n_jobs=2", "hydra.sweep.dir=sw", "hydra/hydra_logging=disabled",
         "hydra/job_logging=disabled"],
        cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True, preexec_fn=_ignore_sigint if sigint_ignored else None)
    t0 = time.time()
    while time.time() - t0 < 120:
        running = [p for p in _jobs(tmp_path / "sw")
                   if json.loads(p.read_text() or "{}").get("status") == "running"]
        if len(running) == 2:
            time.sleep(1.0)
            return proc
        time.sleep(0.2)
    proc.kill()
    raise AssertionError("the two first jobs did not start")


def _statuses(tmp_path):
    return sorted(json.loads(p.read_text())["status"] for p in _jobs(tmp_path / "sw"))


@pytest.mark.parametrize("target, sigint_ignored", [("group", False), ("parent", False), ("group", True),
                                                    ("parent", True)])
def test_nhmr_pool_ctrl_c_stops_running_jobs_and_starts_no_queued_one(tmp_path, target, sigint_ignored):
    """Ctrl-C in a terminal (SIGINT to the process group) or SIGINT to the launching process
    alone: the two running jobs finish their records as interrupted, the two queued ones never
    start, nothing hangs, no worker is left, the exit code is non-zero. The same when the sweep
    was started with SIGINT ignored (a background job of a script): the jobs stop on SIGINT
    regardless (their own handler), so must the launcher."""
    import os
    import signal

    proc = _start_long_pool_sweep(tmp_path, sigint_ignored=sigint_ignored)
    workers = _children(proc.pid)
    try:
        if target == "group":
            os.killpg(proc.pid, signal.SIGINT)
        else:
            os.kill(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode != 0, err
    assert _statuses(tmp_path) == ["interrupted", "interrupted"], err
    assert not [w for w in workers if _alive(w)]


def test_nhmr_pool_survives_a_killed_worker(tmp_path):
    """A worker killed with SIGKILL (the OOM killer, a user): the sweep stops with an error
    instead of hanging, the other running job is interrupted, no queued job starts."""
    import os
    import signal

    proc = _start_long_pool_sweep(tmp_path)
    workers = _children(proc.pid)
    assert len(workers) >= 2
    try:
        os.kill(workers[0], signal.SIGKILL)
        _, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode != 0, err
    statuses = _statuses(tmp_path)
    assert len(statuses) == 2 and "interrupted" in statuses, (statuses, err)  # the other is stale 'running'
    assert not [w for w in workers if _alive(w)]


def test_nhmr_pool_workers_do_not_outlive_a_terminated_launcher(tmp_path):
    import os
    import signal
    import time

    proc = _start_long_pool_sweep(tmp_path)
    workers = _children(proc.pid)
    try:
        os.kill(proc.pid, signal.SIGTERM)
        proc.communicate(timeout=90)
        t0 = time.time()
        while [w for w in workers if _alive(w)] and time.time() - t0 < 30:
            time.sleep(0.2)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert not [w for w in workers if _alive(w)]
    assert "completed" not in _statuses(tmp_path)


def test_cache_defers_to_hydra_when_the_search_path_adds_config_groups(tmp_path):
    """With hydra.searchpath, which keys are config groups depends on the extra sources:
    the cache lets Hydra compose (a group from the extra source composed like Hydra does)."""
    extra = tmp_path / "extra_conf" / "extra"
    extra.mkdir(parents=True)
    (extra / "a.yaml").write_text("# @package _global_\nseed: 41\n")
    schema.register()
    hydra_loader = ConfigLoaderImpl(config_search_path=create_config_search_path(str(CONF_DIR)))
    master = hydra_loader.load_configuration(
        config_name="config", run_mode=RunMode.MULTIRUN,
        overrides=[f"hydra.searchpath=[file://{tmp_path / 'extra_conf'}]", "hydra.sweep.dir=sw"])
    caching = sweeping.CachingConfigLoader.wrap(hydra_loader)
    expected = hydra_loader.load_sweep_config(master, ["+extra=a"])
    got = caching.load_sweep_config(master, ["+extra=a"])
    assert expected.seed == 41 and "extra" not in expected
    assert OmegaConf.to_yaml(got) == OmegaConf.to_yaml(expected)


def test_sweep_jobs_option_runs_the_pool(cli, tmp_path):
    res = cli("sweep", "--no-report", "-j", "2", *SHORT, "seed=0,1,2", "hydra.sweep.dir=sw")
    assert res.exit_code == 0, res.output
    assert len(_jobs(tmp_path / "sw")) == 3
    assert "NhmrPoolLauncher" in (tmp_path / "sw" / "multirun.yaml").read_text()


@pytest.mark.parametrize("extra", [["hydra/launcher=joblib"], ["hydra.launcher.n_jobs=2"]])
def test_sweep_jobs_option_conflicts_are_one_line(cli, extra):
    res = cli("sweep", "-j", "2", *SHORT, "seed=0,1", *extra)
    assert res.exit_code == 2
    assert "--jobs" in res.output and "Traceback" not in res.output
    res = cli("sweep", "-j", "0", *SHORT, "seed=0,1")
    assert res.exit_code == 2


# ------------------------------------------------------------------ the CLI's one-composition path
def _hydra_files(job_dir):
    """A job's .hydra/*.yaml, without the two absolute paths that differ between folders."""
    out = {}
    for name in ("config.yaml", "overrides.yaml", "hydra.yaml"):
        cfg = OmegaConf.load(job_dir / ".hydra" / name)
        if name == "hydra.yaml":
            cfg.hydra.runtime.output_dir = "<out>"
            cfg.hydra.runtime.cwd = "<cwd>"
        out[name] = OmegaConf.to_yaml(cfg)
    return out


def test_cli_sweep_gives_the_job_configs_of_hydras_entry_point(tmp_path):
    """`nhmr-exp sweep` composes the master config once and lets the sweeper check the jobs
    (cli._direct); `python -m nhmr_exp.app -m` is Hydra's own entry point. Same job configs,
    same Hydra configs, same overrides."""
    import subprocess
    import sys

    args = [*SHORT, "controller=smc_rbf,fosmc_rbf", "seed=0,3", "gains.alpha=0.6",
            "hydra.sweep.dir=sw", "hydra/hydra_logging=disabled", "hydra/job_logging=disabled"]
    for where, cmd in (("cli", ["-m", "nhmr_exp.cli", "sweep", "--no-report"]), ("hydra", ["-m", "nhmr_exp.app", "-m"])):
        (tmp_path / where).mkdir()
        proc = subprocess.run([sys.executable, *cmd, *args], cwd=tmp_path / where, capture_output=True,
                              text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
    jobs = sorted(p.parent.name for p in (tmp_path / "cli" / "sw").glob("*/metrics.json"))
    assert jobs == ["0", "1", "2", "3"]
    for job in jobs:
        assert _hydra_files(tmp_path / "cli" / "sw" / job) == _hydra_files(tmp_path / "hydra" / "sw" / job)
    assert (OmegaConf.to_yaml(OmegaConf.load(tmp_path / "cli" / "sw" / "multirun.yaml")).replace(str(tmp_path / "cli"), "")
            == OmegaConf.to_yaml(OmegaConf.load(tmp_path / "hydra" / "sw" / "multirun.yaml")).replace(str(tmp_path / "hydra"), ""))


def test_cli_sweep_checks_in_the_sweeper_and_falls_back_for_other_sweepers(cli, tmp_path, monkeypatch):
    """With the project's sweeper the CLI does not pre-compose the jobs (the sweeper checks them
    on its own compositions); with Hydra's class it still does."""
    from nhmr_exp import cli as cli_mod

    calls = []
    real = cli_mod._validate
    monkeypatch.setattr(cli_mod, "_validate", lambda *a, **k: (calls.append(a), real(*a, **k))[1])
    res = cli("sweep", "--no-report", *SHORT, "seed=0,1", "hydra.sweep.dir=a")
    assert res.exit_code == 0, res.output
    assert calls == []
    res = cli("sweep", "--no-report", *SHORT, "seed=0,1", "hydra/sweeper=hydra_basic", "hydra.sweep.dir=b")
    assert res.exit_code == 0, res.output
    assert len(calls) == 1
    assert len(_jobs(tmp_path / "a")) == len(_jobs(tmp_path / "b")) == 2


def test_sweeper_check_warns_about_an_invalid_composition_and_runs_the_rest(cli, tmp_path):
    """One job per composition is built before launching: an invalid one is announced (and
    recorded as failed when it runs); the valid ones run."""
    res = cli("sweep", "--no-report", *SHORT, "controller=smc_rbf,fosmc_rbf", "gains.memory_s=100",
              "hydra.sweep.dir=sw")
    # gains.memory_s is used by the fractional controller only: smc_rbf is valid
    assert "warning: invalid job" in res.output and "controller.memory_s=100" in res.output
    recs = {json.loads(p.read_text())["status"] for p in _jobs(tmp_path / "sw")}
    assert recs == {"completed", "failed"}, res.output
    assert res.exit_code == 1


# ------------------------------------------------ the check beside numba's start (two or more workers)

GRID = [[f"controller={c}", f"seed={s}"] for c in ("smc_rbf", "fosmc_rbf") for s in range(3)]


def test_check_beside_gives_the_check_and_fills_this_process_cache(loaders):
    """check_jobs_beside (the check in a forked child while this process runs warm()) returns
    what check_jobs returns, prints its warnings here and leaves the child's compositions in
    this process's cache, so the workers forked next need not compose them."""
    import io

    hydra_loader, _, master = loaders
    jobs = [[*j, "gains.memory_s=100"] for j in GRID]  # invalid for fosmc_rbf only: a warning
    here = sweeping.CachingConfigLoader.wrap(hydra_loader)
    out_here = io.StringIO()
    built = sweeping.check_jobs(here, master, jobs, out=out_here)

    beside = sweeping.CachingConfigLoader.wrap(hydra_loader)
    warmed = []
    out_beside = io.StringIO()
    assert sweeping.check_jobs_beside(beside, master, jobs, lambda: warmed.append(1), out=out_beside) == built == 2
    assert warmed == [1]
    assert out_beside.getvalue() == out_here.getvalue() and "controller.memory_s=100" in out_here.getvalue()
    keys = {k[1] for k in sweeping._BASES if k[0] == beside._token}
    assert keys == {("controller=smc_rbf",), ("controller=fosmc_rbf",)}
    before = dict(sweeping.STATS)
    cfg = beside.load_sweep_config(master, ["controller=smc_rbf", "seed=7"])
    assert sweeping.STATS["composed"] == before["composed"]  # from the child's composition
    assert OmegaConf.to_yaml(cfg) == OmegaConf.to_yaml(
        hydra_loader.load_sweep_config(master, ["controller=smc_rbf", "seed=7"]))


def test_check_beside_raises_the_check_error_and_survives_a_failed_child(loaders, monkeypatch):
    import os

    hydra_loader, _, master = loaders
    bad = [*GRID, ["controller=smc_rbf", "seed=abc"]]
    with pytest.raises(sweeping.SweepCheckError, match="seed=abc"):
        sweeping.check_jobs_beside(sweeping.CachingConfigLoader.wrap(hydra_loader), master, bad, lambda: None)
    # a child that dies before it reports: the check runs in this process instead
    parent, real = os.getpid(), sweeping.check_jobs

    def dies_in_child(*args, **kwargs):
        if os.getpid() != parent:
            os._exit(3)
        return real(*args, **kwargs)

    monkeypatch.setattr(sweeping, "check_jobs", dies_in_child)
    assert sweeping.check_jobs_beside(sweeping.CachingConfigLoader.wrap(hydra_loader), master, GRID,
                                      lambda: None) == 2
    with pytest.raises(sweeping.SweepCheckError, match="seed=abc"):
        sweeping.check_jobs_beside(sweeping.CachingConfigLoader.wrap(hydra_loader), master, bad, lambda: None)


def test_pool_sweeps_check_beside_the_warm_up(cli, tmp_path, monkeypatch):
    """With nhmr_pool and two workers the sweeper checks beside numba's start: a bad value
    stops the sweep with one line before any job, an invalid composition is announced, and
    one worker keeps the check in-process."""
    calls = []
    real = sweeping.check_jobs_beside
    monkeypatch.setattr(sweeping, "check_jobs_beside", lambda *a, **k: (calls.append(1), real(*a, **k))[1])
    res = cli("sweep", "--no-report", "-j", "2", *SHORT, "seed=0,1,abc", "hydra.sweep.dir=bad")
    assert res.exit_code == 2 and "seed=abc" in res.output and "Traceback" not in res.output
    assert _jobs(tmp_path / "bad") == [] and len(calls) == 1
    res = cli("sweep", "--no-report", "-j", "2", *SHORT, "controller=smc_rbf,fosmc_rbf",
              "gains.memory_s=100", "hydra.sweep.dir=warn")
    assert res.exit_code == 1 and "warning: invalid job" in res.output and len(calls) == 2
    res = cli("sweep", "--no-report", "-j", "1", *SHORT, "seed=0,1", "hydra.sweep.dir=one")
    assert res.exit_code == 0 and len(calls) == 2


def test_no_config_of_ours_sets_the_run_mode(loaders):
    """cli._direct appends hydra.mode=RUN|MULTIRUN as Hydra's _run_app does when the composed
    config leaves hydra.mode unset; that holds for the root config and every experiment."""
    hydra_loader = loaders[0]
    options = [None] + hydra_loader.get_group_options("experiment")
    for exp in options:
        cfg = hydra_loader.load_configuration(config_name="config", run_mode=RunMode.MULTIRUN,
                                              overrides=[f"experiment={exp}"] if exp else [],
                                              validate_sweep_overrides=False)
        assert cfg.hydra.mode is None, exp


def test_cli_run_gives_the_configs_of_hydras_entry_point(tmp_path):
    """`nhmr-exp run` composes once (cli._direct); `python -m nhmr_exp.app` is Hydra's entry
    point: the same .hydra/*.yaml, the same metrics."""
    import subprocess
    import sys

    args = [*SHORT, "controller=smc_rbf", "seed=4", "hydra.run.dir=r", "hydra/hydra_logging=disabled",
            "hydra/job_logging=disabled"]
    for where, cmd in (("cli", ["-m", "nhmr_exp.cli", "run"]), ("hydra", ["-m", "nhmr_exp.app"])):
        (tmp_path / where).mkdir()
        proc = subprocess.run([sys.executable, *cmd, *args], cwd=tmp_path / where, capture_output=True,
                              text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
    assert _hydra_files(tmp_path / "cli" / "r") == _hydra_files(tmp_path / "hydra" / "r")
    m = [json.loads((tmp_path / w / "r" / "metrics.json").read_text()) for w in ("cli", "hydra")]
    assert m[0]["metrics"] == m[1]["metrics"] and m[0]["config_hash"] == m[1]["config_hash"]
