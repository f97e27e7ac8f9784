"""Faster Hydra sweeps: a config loader that composes each combination of config-group
choices once, and a joblib job runner that sets Hydra's state once per worker.

Used by the plugins in ``hydra_plugins/nhmr_exp`` (``hydra/sweeper=nhmr``, the default, and
``hydra/launcher=nhmr_joblib``); kept here because Hydra re-executes plugin modules whenever
it rediscovers plugins, which would reset any state they hold.

Composition cache
-----------------

Every job of a Hydra sweep is composed twice from scratch (once by the sweeper to check the
batch, once by the launcher's worker to run it), ~0.09 s each on the reference machine --
more than a 20 s simulation on the compiled loop (docs/performance.md). Most jobs of a sweep
differ only in *config* overrides (``seed=3``, ``gains.alpha=0.5``), not in the configs the
defaults list chooses.

:class:`CachingConfigLoader` is Hydra's own ``ConfigLoaderImpl`` with one method replaced:
``load_sweep_config`` splits a job's overrides the way Hydra does
(``hydra._internal.defaults_list.Overrides``: an override whose key is a config group, and
whose value is not a dict, chooses a config; every other override is applied to the composed
config), composes the config for the job's *group* overrides once per process, and builds
each job from a copy of it:

1. apply the job's config overrides with Hydra's own function
   (``ConfigLoaderImpl._apply_overrides_to_config``), in the order Hydra applies them;
2. set what Hydra derives from the whole override list: ``hydra.overrides.task`` and
   ``hydra.overrides.hydra``, ``hydra.job.override_dirname``; copy the master config's
   resolver cache (``${now:...}``) as Hydra does.

The result equals Hydra's composition of the job (``tests/test_sweeper.py`` compares the
YAML of both for group, value, append, delete, experiment and hydra overrides). A job that
overrides a ``hydra.`` key itself (it could change how Hydra derives the fields above), and
every job of a sweep with ``hydra.searchpath`` set (extra config sources decide which keys
are groups), is composed by Hydra from scratch.

The cache lives in this module, one per process, keyed by a token of the loader that built
it (a new one per sweep).

Job runner
----------
Hydra's joblib launcher runs each job through ``execute_job``, which restores Hydra's global
state (``Singleton.set_state``) -- and with it rediscovers every plugin -- before every job:
~0.03 s a job in a worker. :func:`execute_job` does the same, once per worker process and
sweep (a token again); the rest (compose, ``HydraConfig``, ``run_job``) is Hydra's.
"""

from __future__ import annotations

import contextlib
import copy
import logging
import uuid
from typing import List

from hydra._internal.config_loader_impl import ConfigLoaderImpl, get_overrides_dirname
from hydra.core.utils import JobReturn
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import DictConfig, OmegaConf, open_dict

__all__ = ["CachingConfigLoader", "STATS", "SweepCheckError", "build_error", "check_jobs", "check_jobs_beside",
           "execute_job", "group_key", "launch", "PooledJobReturn", "pool_launch", "pool_workers", "split_overrides",
           "task_config", "warm_numba", "warm_up"]

#: (loader token, group overrides) -> composed config, for this process
_BASES: dict[tuple[str, tuple[str, ...]], DictConfig] = {}
#: the same compositions without their ``hydra`` node, for checking config overrides
_TASKS: dict[tuple[str, tuple[str, ...]], DictConfig] = {}
#: counts for tests and benchmarks: configs composed by Hydra, jobs built from a cached one,
#: jobs whose overrides were checked on a cached composition's task config (and of those, the
#: ones composed in full after all because the cheap path failed)
STATS = {"composed": 0, "from_cache": 0, "uncached": 0, "state_set": 0, "checked": 0, "checked_in_full": 0}
#: keep at most this many composed configs per process
MAX_BASES = 256


def task_config(cfg: DictConfig) -> DictConfig:
    """A copy of a job's composed config without its ``hydra`` node: what the task receives."""
    task = copy.deepcopy(cfg)
    with open_dict(task):
        del task["hydra"]
    return task


def split_overrides(loader, overrides: List[str]):
    """(group overrides, config overrides) of a list, split the way Hydra splits them: an
    override whose key is a config group of ``loader``'s repository, and whose value is not a
    dict, chooses a config; every other one is applied to the composed config."""
    groups, values = [], []
    for ov in OverridesParser.create().parse_overrides(list(overrides)):
        is_group = loader.repository.group_exists(ov.key_or_group) and not isinstance(ov.value(), dict)
        (groups if is_group else values).append(ov)
    return groups, values


class CachingConfigLoader(ConfigLoaderImpl):
    """``ConfigLoaderImpl`` whose ``load_sweep_config`` reuses group compositions."""

    _token: str = ""

    @classmethod
    def wrap(cls, loader):
        """A caching copy of Hydra's loader; any other loader is returned unchanged."""
        if isinstance(loader, cls) or type(loader) is not ConfigLoaderImpl:
            return loader
        new = cls.__new__(cls)
        new.__dict__.update(loader.__dict__)
        new._token = uuid.uuid4().hex
        return new

    def split(self, overrides: List[str]):
        """(group overrides, config overrides) of a list, split the way Hydra splits them."""
        return split_overrides(self, overrides)

    def load_sweep_config(self, master_config: DictConfig, sweep_overrides: List[str]) -> DictConfig:
        if master_config.hydra.get("searchpath"):
            # extra config sources: which keys are groups depends on them (Hydra adds them to
            # a copy of the repository per composition); let Hydra compose
            STATS["uncached"] += 1
            return super().load_sweep_config(master_config, sweep_overrides)
        groups, values = self.split(sweep_overrides)
        if any(ov.is_hydra_override() for ov in values):
            STATS["uncached"] += 1
            return super().load_sweep_config(master_config, sweep_overrides)
        key = (self._token, tuple(ov.input_line for ov in groups))
        base = self._base(master_config, key)
        cfg = copy.deepcopy(base)
        ConfigLoaderImpl._apply_overrides_to_config(values, cfg)
        # what Hydra's _load_configuration_impl derives from the whole list of overrides
        every = OverridesParser.create().parse_overrides(
            list(OmegaConf.to_container(master_config.hydra.overrides.hydra)) + list(sweep_overrides))
        app = [ov for ov in every if not ov.is_hydra_override()]
        cfg.hydra.overrides.hydra = [ov.input_line for ov in every if ov.is_hydra_override()]
        cfg.hydra.overrides.task = [ov.input_line for ov in app]
        dirname = cfg.hydra.job.config.override_dirname
        cfg.hydra.job.override_dirname = get_overrides_dirname(
            overrides=app, kv_sep=dirname.kv_sep, item_sep=dirname.item_sep,
            exclude_keys=dirname.exclude_keys)
        OmegaConf.copy_cache(from_config=master_config, to_config=cfg)
        return cfg

    def _base(self, master_config: DictConfig, key) -> DictConfig:
        """The cached composition of a group key (composed by Hydra on first use)."""
        base = _BASES.get(key)
        if base is None:
            base = super().load_sweep_config(master_config, list(key[1]))
            if len(_BASES) >= MAX_BASES:
                _BASES.clear()
                _TASKS.clear()
            _BASES[key] = base
            STATS["composed"] += 1
        else:
            STATS["from_cache"] += 1
        return base

    def check_sweep_config(self, master_config: DictConfig, sweep_overrides: List[str]) -> None:
        """Raise what :meth:`load_sweep_config` would raise for these overrides, at a fraction
        of its cost when their composition is cached: the overrides are parsed and split, and
        the config overrides applied to a copy of the composition without its ``hydra`` node
        (121 of the default composition's 275 nodes; a copy costs 2.8 ms instead of 8.8 ms).
        The cheap path only ever confirms: overrides that can reach the ``hydra`` node
        (``hydra.*``, ``hydra=...``) are composed by Hydra from the start, and if applying the
        overrides fails here (e.g. ``~key`` of a value that interpolates ``${hydra.x}``), Hydra
        composes the job, so that the error raised, if any, is Hydra's own."""
        if master_config.hydra.get("searchpath"):
            self.load_sweep_config(master_config, sweep_overrides)
            return
        groups, values = self.split(sweep_overrides)
        if any(ov.key_or_group.split(".")[0] == "hydra" for ov in values):
            super().load_sweep_config(master_config, sweep_overrides)
            return
        key = (self._token, tuple(ov.input_line for ov in groups))
        task = _TASKS.get(key)
        if task is None:
            task = _TASKS[key] = task_config(self._base(master_config, key))
        STATS["checked"] += 1
        try:
            ConfigLoaderImpl._apply_overrides_to_config(values, copy.deepcopy(task))
        except Exception:  # noqa: BLE001 - Hydra decides, with its own error
            STATS["checked_in_full"] += 1
            super().load_sweep_config(master_config, sweep_overrides)


def group_key(loader, overrides: List[str]) -> tuple[str, ...]:
    """The overrides of a job that choose configs (``controller=smc_rbf``): jobs with the same
    key share one composition."""
    return tuple(ov.input_line for ov in split_overrides(loader, overrides)[0])


from hydra.errors import CompactHydraException  # noqa: E402


class SweepCheckError(CompactHydraException):
    """A sweep stopped by its check before any job ran; the message is one line (Hydra's own
    entry point prints it as such, without a traceback)."""


def build_error(cfg: DictConfig) -> str | None:
    """Build a job's config (with its ``hydra`` node) as its task will see it: Hydra's config
    set (so ``${hydra:...}`` values resolve), the task's copy without ``hydra``. Returns the
    one-line :class:`~nhmr_exp.experiment.ConfigError` message, or None if the config is valid
    or cannot be checked before the job runs (then the job builds again and reports it)."""
    from hydra.core.hydra_config import HydraConfig

    from nhmr_exp.experiment import ConfigError, build

    HydraConfig.instance().set_config(cfg)
    try:
        build(task_config(cfg))
    except ConfigError as exc:
        return str(exc)
    except Exception:  # noqa: BLE001 - e.g. a resolver that needs the job's own run
        return None
    return None


def check_jobs(loader, master: DictConfig, jobs: List[List[str]], *, out=None) -> int:
    """The check a sweep runs before its first job (``hydra.sweeper.validate=all``).

    Every job is checked as Hydra's ``validate_batch_is_legal`` does, by composing it (with a
    :class:`CachingConfigLoader`: the first job of every combination of group choices is
    composed, the others have their config overrides checked on that composition,
    :meth:`CachingConfigLoader.check_sweep_config`): a job that cannot be composed at all
    (unknown group option, key or type) stops the sweep. The first job of
    every composition is also built (``experiment.build``: every value checked): an invalid one
    is reported on ``out`` (default stderr) and will be recorded as failed while the others
    run, unless every job was built and every one is invalid, which stops the sweep. Other
    jobs' values are checked when they run. Raises :class:`SweepCheckError` with one line;
    returns the number of jobs built.
    """
    import sys

    from hydra.core.hydra_config import HydraConfig

    from nhmr_exp.hydra_errors import describe_compose_error

    errors: list[str] = []
    seen: set[tuple[str, ...]] = set()
    hydra_config = HydraConfig.instance()
    previous = hydra_config.cfg
    try:
        check = getattr(loader, "check_sweep_config", None)
        for idx, job in enumerate(jobs):
            job = list(job)
            label = " ".join(job) or "(defaults)"
            try:
                key = group_key(loader, job)
                if key in seen and check is not None:  # composition cached: check the overrides only
                    check(master, job)
                    continue
                cfg = loader.load_sweep_config(master, job)
            except Exception as exc:
                raise SweepCheckError(f"{label}: {describe_compose_error(exc, job)}") from exc
            if key in seen:
                continue
            seen.add(key)
            with open_dict(cfg):  # the job's id and number, as the launcher sets them
                cfg.hydra.job.id = f"{cfg.hydra.job.name}_{idx}"
                cfg.hydra.job.num = idx
            error = build_error(cfg)
            if error is not None:
                errors.append(f"{label}: {error}")
    finally:
        hydra_config.cfg = previous
    if errors and len(errors) == len(seen) == len(jobs):
        raise SweepCheckError(errors[0])
    for e in errors:
        print(f"warning: invalid job, it will be recorded as failed: {e}", file=out or sys.stderr, flush=True)
    return len(seen)


def _set_parent_death_signal(sig) -> None:
    """In a forked process: receive ``sig`` when the parent dies (Linux ``PR_SET_PDEATHSIG``),
    so that no child outlives a killed sweep. Elsewhere a no-op."""
    try:
        import ctypes

        ctypes.CDLL(None).prctl(1, int(sig))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def check_jobs_beside(loader, master: DictConfig, jobs: List[List[str]], warm, *, out=None) -> int:
    """:func:`check_jobs` in a forked process while this one runs ``warm()`` (loading numba's
    code, which the pool's workers then inherit): used when a sweep has two or more workers,
    so that the check and the warm-up take one core each instead of running one after the
    other. Same outcome as :func:`check_jobs` -- its warnings printed here, in order, its
    :class:`SweepCheckError` raised here -- and the compositions the check made are added to
    this process's cache (the jobs use them). If the child fails in any other way, the check
    runs here. Linux (``fork``) only; the caller decides."""
    import io
    import os
    import pickle
    import signal
    import sys

    token = getattr(loader, "_token", None)
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: check, send the outcome, leave without any teardown
        code = 1
        try:
            os.close(read_fd)
            _set_parent_death_signal(signal.SIGKILL)
            text = io.StringIO()
            try:
                built = check_jobs(loader, master, jobs, out=text)
                bases = {k: v for k, v in _BASES.items() if k[0] == token}
                payload = ("ok", built, text.getvalue(), bases)
            except SweepCheckError as exc:
                payload = ("error", str(exc), text.getvalue(), {})
            data = pickle.dumps(payload)
            with os.fdopen(write_fd, "wb") as f:
                f.write(data)
            code = 0
        finally:
            os._exit(code)
    os.close(write_fd)
    try:
        warm()
        with os.fdopen(read_fd, "rb") as f:
            data = f.read()
        _, status = os.waitpid(pid, 0)
    except BaseException:
        try:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        except (ProcessLookupError, ChildProcessError):
            pass
        raise
    try:
        kind, value, warnings, bases = pickle.loads(data)
    except Exception:  # noqa: BLE001 - the child died or sent nothing usable: check here
        logging.getLogger("hydra_plugins.nhmr_exp").debug(
            "check in a child process failed (status %s); checking here", status)
        return check_jobs(loader, master, jobs, out=out)
    if warnings:
        print(warnings, end="", file=out or sys.stderr, flush=True)
    if kind == "error":
        raise SweepCheckError(value)
    for key, cfg in bases.items():
        if len(_BASES) >= MAX_BASES:
            break
        _BASES.setdefault(key, cfg)
    return value


def _warm(cfg: DictConfig) -> None:
    """Build ``cfg`` and simulate 100 of its steps, and run both MCAP encoders once: what a
    job loads on first use (numba's compiled code from its cache, the modules)."""
    import dataclasses

    import numpy as np

    from nhmr_exp.experiment import build
    from nhmr_exp.mcap_encode import Layout, encode_block, encode_block_cdr
    from nhmr_exp.model.simulate import simulate

    exp = build(cfg)
    sim = dataclasses.replace(exp.sim, duration=100 * exp.sim.dt)
    simulate(robot=exp.robot, controller=exp.controller, trajectory=exp.trajectory,
             disturbance=exp.disturbance, sim=sim, initial=exp.initial,
             measurement=exp.measurement, rng=np.random.default_rng(0))
    for encode in (encode_block, encode_block_cdr):
        encode(Layout([(1, ["a"])]), [np.zeros((1, 2))], np.zeros(1, np.int64), np.zeros(1, np.int64), 0)
    import nhmr_exp.recording  # noqa: F401


def warm_numba(master: DictConfig) -> None:
    """Load numba's compiled code in this process by building the sweep's master config (the
    defaults and the fixed overrides) and simulating 100 steps of it (:func:`_warm`). Best
    effort: nothing is reported if it fails (the jobs load what they need)."""
    try:
        _warm(task_config(master))
    except Exception as exc:  # noqa: BLE001
        logging.getLogger("hydra_plugins.nhmr_exp").debug("warm-up from the master config skipped: %s", exc)


def _n_workers(launcher, n_jobs_total: int) -> int:
    """``hydra.launcher.n_jobs`` for a sweep of ``n_jobs_total`` jobs: -1 is one per CPU, and
    never more workers than jobs."""
    import os

    n = int(launcher.n_jobs)
    if n <= 0:
        n = os.cpu_count() or 1
    return max(1, min(n, n_jobs_total))


def _can_fork() -> bool:
    """Whether ``nhmr_pool`` forks its workers here (Linux; not macOS, where it is unsafe)."""
    import multiprocessing as mp
    import sys

    return "fork" in mp.get_all_start_methods() and sys.platform != "darwin"


def pool_workers(launcher, n_jobs_total: int) -> int:
    """How many worker processes ``nhmr_pool`` will fork for a sweep of ``n_jobs_total`` jobs
    (0: it will run the jobs in the launching process, or without ``fork``)."""
    n = _n_workers(launcher, n_jobs_total)
    return n if n > 1 and _can_fork() else 0


#: (token, (hydra_context, config, task_function)) of the sweep this process holds (job runner)
_STATE: list = [None, None]


def _sweep_state(token: str, state_file: str):
    """This sweep's (hydra_context, config, task_function), restoring Hydra's global state
    from ``state_file`` the first time this process sees the sweep."""
    if _STATE[0] != token:
        import pickle

        from hydra.core.singleton import Singleton
        from hydra.core.utils import setup_globals

        with open(state_file, "rb") as f:
            singleton_state, shared = pickle.load(f)
        setup_globals()
        Singleton.set_state(singleton_state)
        _STATE[:] = [token, shared]
        STATS["state_set"] += 1
    return _STATE[1]


def _run_one(hydra_context, config, task_function, idx, overrides):
    """One job, as Hydra's joblib ``execute_job`` runs it once Hydra's state is in place."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.core.utils import run_job
    from omegaconf import open_dict

    sweep_config = hydra_context.config_loader.load_sweep_config(config, list(overrides))
    with open_dict(sweep_config):
        sweep_config.hydra.job.id = f"{sweep_config.hydra.job.name}_{idx}"
        sweep_config.hydra.job.num = idx
    HydraConfig.instance().set_config(sweep_config)
    return run_job(hydra_context=hydra_context, config=sweep_config, task_function=task_function,
                   job_dir_key="hydra.sweep.dir", job_subdir_key="hydra.sweep.subdir")


def _start(launcher):
    """What both launchers do first (as Hydra's joblib launcher): globals, logging, the sweep
    folder. Returns (logger, sweep folder)."""
    from pathlib import Path

    from hydra.core.utils import configure_log, setup_globals

    setup_globals()
    configure_log(launcher.config.hydra.hydra_logging, launcher.config.hydra.verbose)
    sweep_dir = Path(str(launcher.config.hydra.sweep.dir))
    sweep_dir.mkdir(parents=True, exist_ok=True)
    return logging.getLogger("hydra_plugins.nhmr_exp"), sweep_dir


def execute_job(idx, overrides, token, state_file, cwd):
    """Hydra joblib launcher's ``execute_job``; the sweep's shared objects and Hydra's global
    state come from ``state_file``, read once per worker process and sweep. The job runs in
    the launching process's working directory ``cwd`` (relative ``hydra.sweep.dir`` values
    resolve there): loky keeps its workers alive between sweeps of one process, started in
    whatever directory the first sweep ran from."""
    import os

    if os.getcwd() != cwd:
        os.chdir(cwd)
    return _run_one(*_sweep_state(token, state_file), idx, overrides)


def launch(launcher, job_overrides, initial_job_idx):
    """Hydra joblib launcher's ``launch`` (same options, logging and results), running the
    jobs through :func:`execute_job`: the objects every job shares (Hydra's global state, the
    Hydra context, the master config, the task function) are pickled once into the sweep
    folder (``.launcher_state_*.pkl``, removed when the launcher returns), not once per job."""
    import os
    import tempfile

    import cloudpickle
    from hydra.core.singleton import Singleton
    from hydra.core.utils import filter_overrides
    from joblib import Parallel, delayed

    from hydra_plugins.hydra_joblib_launcher._core import process_joblib_cfg

    log, sweep_dir = _start(launcher)
    joblib_cfg = dict(launcher.joblib)
    joblib_cfg["backend"] = "loky"  # as Hydra's: the threading backend is incompatible with Hydra
    process_joblib_cfg(joblib_cfg)
    log.info("Joblib.Parallel(%s) is launching %d jobs",
             ",".join(f"{k}={v}" for k, v in joblib_cfg.items()), len(job_overrides))
    log.info("Launching jobs, sweep output dir : %s", sweep_dir)
    for idx, overrides in enumerate(job_overrides):
        log.info("\t#%d : %s", idx, " ".join(filter_overrides(overrides)))
    token = uuid.uuid4().hex
    fd, state_file = tempfile.mkstemp(prefix=".launcher_state_", suffix=".pkl", dir=sweep_dir.resolve())
    try:
        with os.fdopen(fd, "wb") as f:
            cloudpickle.dump((Singleton.get_state(), (launcher.hydra_context, launcher.config,
                                                      launcher.task_function)), f)
        runs = Parallel(**joblib_cfg)(
            delayed(execute_job)(initial_job_idx + idx, overrides, token, state_file, os.getcwd())
            for idx, overrides in enumerate(job_overrides))
    finally:
        try:
            os.unlink(state_file)
        except OSError:
            pass
    return list(runs)


# ---------------------------------------------------------------------------- fork pool launcher
#: (hydra_context, config, task_function) of the sweep being launched; set in the launching
#: process right before the workers are forked, so they inherit it (with Hydra's global state,
#: the imported modules, the loaded numba caches and the composition cache)
_POOL_SWEEP: list = [None]


class JobSkipped(RuntimeError):
    """A queued job not started because the sweep is stopping (Ctrl-C, a dead worker, or the
    launching process is gone)."""


#: [stop event, pid of the launching process], inherited by the forked workers
_POOL_CONTROL: list = [None, None]


def _pool_worker_init() -> None:
    """In each forked worker: die with the launching process (Linux ``PR_SET_PDEATHSIG``: a
    SIGTERM, which a running job turns into an orderly stop), and ignore Ctrl-C while idle
    (a running job installs its own handler; the launching process decides what stops)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _set_parent_death_signal(signal.SIGTERM)


class PooledJobReturn(JobReturn):
    """The ``JobReturn`` of a job run by a pool worker, as the launching process receives it:
    every field as Hydra's, but ``cfg`` and ``hydra_cfg`` travel as one cloudpickled blob,
    unpickled on first access (:meth:`of`). Built with Hydra's fields (the dataclass
    ``__init__``, ``dataclasses.replace``) it holds them as a ``JobReturn`` does.

    Unpickling a job's two configs cost the launching process ~6 ms a job (timed around
    ``pickle.loads`` there: 0.17 s for a 24-job sweep, against 6 ms now), on a core the
    workers need, while Hydra's sweepers read only ``status`` and ``return_value``
    (``tests/test_sweeper.py`` checks the configs equal those of the same jobs run in-process)."""

    _configs: bytes | None = None  # the cloudpickled (cfg, hydra_cfg), until first accessed
    _loaded: list | None = None    # [cfg, hydra_cfg] once accessed or set

    @classmethod
    def of(cls, ret: JobReturn) -> "PooledJobReturn":
        import cloudpickle

        new = cls.__new__(cls)
        new.overrides = ret.overrides
        new.working_dir = ret.working_dir
        new.task_name = ret.task_name
        new.status = ret.status
        new._return_value = ret._return_value
        new._configs = cloudpickle.dumps((ret.cfg, ret.hydra_cfg))
        return new

    def _configs_loaded(self) -> list:
        if self._loaded is None:
            if self._configs is None:
                self._loaded = [None, None]
            else:
                import pickle

                self._loaded = list(pickle.loads(self._configs))
                self._configs = None
        return self._loaded

    def _set(self, i: int, value) -> None:
        self._configs_loaded()[i] = value

    cfg = property(lambda self: self._configs_loaded()[0], lambda self, v: self._set(0, v))
    hydra_cfg = property(lambda self: self._configs_loaded()[1], lambda self, v: self._set(1, v))


def _pool_job(idx, overrides, pickled: bool = False):
    """One job, as Hydra's joblib ``execute_job`` runs it; in a worker it comes back as a
    cloudpickled :class:`PooledJobReturn`. A queued job does not start once the sweep is
    stopping."""
    import os

    stop, parent = _POOL_CONTROL
    if pickled and ((stop is not None and stop.is_set()) or os.getppid() != parent):
        raise JobSkipped(f"job {idx} not started: the sweep is stopping")
    ret = _run_one(*_POOL_SWEEP[0], idx, overrides)
    if pickled:
        import cloudpickle

        return cloudpickle.dumps(PooledJobReturn.of(ret))
    return ret


def _stop_pool(pool, futures, stop, grace_s: float = 10.0) -> None:
    """Stop a sweep in progress: no queued job starts, running jobs get SIGINT (they finish
    their records as interrupted at the next block) and up to ``grace_s`` to do so, then
    every worker still there is killed. Never waits longer on a worker that does not return
    (after a worker died, the pool's own clean-up can leave the others blocked)."""
    import os
    import signal
    import time

    stop.set()
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        if p.is_alive():
            try:
                os.kill(p.pid, signal.SIGINT)
            except OSError:
                pass
    broken = bool(getattr(pool, "_broken", False))
    deadline = time.monotonic() + grace_s
    while time.monotonic() < deadline:
        if not any(p.is_alive() for p in procs):
            break
        # a healthy pool: done once every job has returned (idle workers do not exit by
        # themselves); a broken one: its futures have all failed already, wait for the workers
        if not broken and all(f.done() for f in futures):
            break
        time.sleep(0.05)
    for p in procs:
        if p.is_alive():
            p.kill()
    for p in procs:
        p.join(timeout=5.0)
    pool.shutdown(wait=False, cancel_futures=True)


@contextlib.contextmanager
def _gc_frozen():
    """Python's garbage collector ignores every object alive on entry (``gc.freeze``) until
    exit; entered right before the pool's workers are forked. What they inherit -- modules,
    numba's code, Hydra's state -- is never garbage, yet each full collection in a worker
    walked all of it and, by writing to each object's header, copied the memory pages the
    worker shares with the launching process (``gc.freeze``'s documentation). Objects freed by
    reference counting are freed as before. A no-op where something else froze objects.
    (Jobs run in the launching process, ``n_jobs=1``, measured no faster with it.)"""
    import gc

    if gc.get_freeze_count():
        yield
        return
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def warm_up(hydra_context, config, overrides) -> None:
    """Load, in this process, what a job loads on first use -- numba's compiled loop for the
    job's controller (from numba's cache), the MCAP encoder, the modules -- by building the
    first job and simulating 100 of its steps (:func:`_warm`), so that workers forked
    afterwards start warm. Best effort: if that job's config is invalid, its own run reports it."""
    try:
        _warm(hydra_context.config_loader.load_sweep_config(config, list(overrides)))
    except Exception as exc:  # the job itself will say what is wrong
        logging.getLogger("hydra_plugins.nhmr_exp").debug("warm-up skipped: %s", exc)


def pool_launch(launcher, job_overrides, initial_job_idx):
    """Run the jobs on ``n_jobs`` worker processes forked from the launching process.

    The workers inherit everything the launching process has already paid for -- imports,
    Hydra's state, the composition cache filled by the sweeper's check, numba's compiled
    code (loaded once by :func:`warm_up` before the fork) -- so a worker starts in
    milliseconds and each job costs what it costs in-process. Jobs are handed out one at a
    time; results come back in job order. Ctrl-C, SIGTERM or a worker that dies stop the sweep:
    queued jobs do not start, running ones finish their records as interrupted, no worker
    outlives the launching process (:func:`_stop_pool`, :func:`_pool_worker_init`). With one worker the jobs run in the launching
    process, one after the other (as joblib does for ``n_jobs=1``). Where ``fork`` is not available (Windows, and
    macOS where it is unsafe) the jobs go through :func:`launch` (the joblib path) instead.
    """
    import multiprocessing as mp
    import os
    import pickle
    import signal
    from concurrent.futures import ProcessPoolExecutor

    from hydra.core.utils import filter_overrides

    log, sweep_dir = _start(launcher)
    n_jobs = _n_workers(launcher, len(job_overrides))
    log.info("nhmr_pool is launching %d jobs on %d worker(s), sweep output dir : %s",
             len(job_overrides), n_jobs, sweep_dir)
    for idx, overrides in enumerate(job_overrides):
        log.info("\t#%d : %s", idx, " ".join(filter_overrides(overrides)))
    _POOL_SWEEP[0] = (launcher.hydra_context, launcher.config, launcher.task_function)
    try:
        if n_jobs == 1:
            return [_pool_job(initial_job_idx + i, ovs) for i, ovs in enumerate(job_overrides)]
        if not _can_fork():
            launcher.joblib = {"n_jobs": n_jobs}
            return launch(launcher, job_overrides, initial_job_idx)
        warm_up(launcher.hydra_context, launcher.config, job_overrides[0])
        with _gc_frozen():  # entered before the workers are forked (on the first submit)
            ctx = mp.get_context("fork")
            stop = ctx.Event()
            _POOL_CONTROL[:] = [stop, os.getpid()]
            pool = ProcessPoolExecutor(max_workers=n_jobs, mp_context=ctx, initializer=_pool_worker_init)
            futures = []
            previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}

            def on_signal(signum, frame):  # SIGTERM, or SIGINT even where it was inherited ignored
                raise KeyboardInterrupt

            # the jobs stop on SIGINT whatever the launching environment did with it (their own
            # handler, experiment._StopFlag): so does the launcher, or a script that started the
            # sweep in the background (SIGINT ignored) would see its jobs stop and new ones start
            for sig in previous:
                signal.signal(sig, on_signal)
            try:
                futures = [pool.submit(_pool_job, initial_job_idx + i, ovs, True)
                           for i, ovs in enumerate(job_overrides)]
                results = [pickle.loads(f.result()) for f in futures]
            except BaseException:
                _stop_pool(pool, futures, stop)
                raise
            finally:
                for sig, handler in previous.items():
                    signal.signal(sig, signal.SIG_DFL if handler is None else handler)  # None: set from C
            pool.shutdown(wait=True)
            return results
    finally:
        _POOL_SWEEP[0] = None
        _POOL_CONTROL[:] = [None, None]
