"""Hydra plugins of nhmr-exp: the basic sweeper composing less, and a joblib launcher that
restores Hydra's state once per worker (the work is done in :mod:`nhmr_exp.sweeping`).

Sweeper (``hydra/sweeper=basic``, Hydra's default)
-------------------------------------------------
This module registers :class:`NhmrBasicSweeperConf` as ``hydra/sweeper/basic`` in Hydra's
ConfigStore, replacing Hydra's entry of that name (Hydra discovers its core plugins first,
then ``hydra_plugins``), so every sweep of the project uses it unless a config selects
another sweeper (``experiment=tune_gains``: optuna). ``hydra/sweeper=hydra_basic``
(conf/hydra/sweeper/hydra_basic.yaml) selects Hydra's own class unchanged.

Hydra's ``BasicSweeper`` composes every job's config from scratch in the launching process
before it launches a batch (``validate_batch_is_legal``), serially, ~0.09 s a job on the
reference machine, and the launcher's worker composes it again to run it. Once a run
simulates in 0.04 s, composing is a large part of a sweep's wall time (for the 2430-job
robustness sweep, 2430 x 0.09 s = ~220 s before its first job starts) and it caps the
parallel speed-up (docs/performance.md; building the 2430 configs with the cache: 25.5 s).

:class:`NhmrBasicSweeper` is the basic sweeper (same grid syntax, ``params``, batches) with
one change: the Hydra context it hands to its launcher carries
:class:`nhmr_exp.sweeping.CachingConfigLoader`, which composes each combination of
config-group choices once per process and builds every job from a copy of it with Hydra's
own override functions (same config, checked by the tests). The check before launching
still checks every job -- an unknown key, a value of the wrong type, a bad ``+``/``~`` stops
the sweep before any job runs, as with Hydra -- but a 3 x 8 grid composes 3 configs instead
of 24 (the other jobs' overrides are applied to a copy of their combination's config), and
the workers compose each combination once instead of per job. When the sweep runs on
``nhmr_pool`` with two or more workers, the check runs in a forked process while the
launching process loads numba's code for the workers (one core each instead of one after the
other; :func:`nhmr_exp.sweeping.check_jobs_beside`).

Options (``hydra.sweeper.*``):

* ``validate``: ``all`` (default) or ``none``. ``all``: before the sweep folder is created,
  every job's config is composed (a job that cannot be composed stops the sweep) and the
  first job of every composition is built, every value checked (an invalid job is announced
  and recorded as failed when it runs; if every job was built and none is valid, the sweep
  stops): :func:`nhmr_exp.sweeping.check_jobs`, the check ``nhmr-exp sweep`` relies on;
* ``cache_compositions``: ``true`` (default) or ``false`` (Hydra's loader, every job composed
  from scratch, in the check and in the workers).

Launcher ``hydra/launcher=nhmr_pool`` (the fastest on one machine)
-------------------------------------------------------------------
``n_jobs`` worker processes forked from the launching process once it has checked the sweep
and loaded the compiled code: the workers inherit the imports, Hydra's state, the
composition cache and numba's compiled functions, so they start in milliseconds and a job
costs in a worker what it costs in-process. One job at a time per worker; results in job
order; ``n_jobs=1`` runs the jobs in-process. Needs ``fork`` (Linux); elsewhere it falls back
to the joblib path below.

Launcher ``hydra/launcher=nhmr_joblib``
---------------------------------------
Hydra's joblib launcher (``joblib.Parallel`` on loky processes, the same options:
``n_jobs``, ``batch_size``, ...) whose workers restore Hydra's global state once per sweep
instead of before every job (~0.03 s a job: Hydra rediscovers every plugin each time), read
the objects all jobs share (that state, the Hydra context, the master config) from one
pickle instead of receiving them with every job, and run each job in the launching
process's working directory.
"""


import logging
import time
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.config_store import ConfigStore
from hydra.plugins.launcher import Launcher
from hydra.types import HydraContext

log = logging.getLogger(__name__)

VALIDATE_MODES = ("all", "none")


@dataclass
class NhmrBasicSweeperConf:
    """``hydra.sweeper`` of the basic sweeper in this project (``--cfg hydra`` shows it)."""

    _target_: str = "hydra_plugins.nhmr_exp.NhmrBasicSweeper"
    max_batch_size: Optional[int] = None   # jobs per launch batch (None: all at once)
    params: Optional[Dict[str, str]] = None  # a grid in the config (experiment bundles set it)
    validate: str = "all"                  # all: build every job's config before launching | none
    cache_compositions: bool = True        # False: compose every job from scratch (Hydra's loader)


ConfigStore.instance().store(group="hydra/sweeper", name="basic", node=NhmrBasicSweeperConf,
                             provider="nhmr_exp")


class NhmrBasicSweeper(BasicSweeper):
    """``BasicSweeper`` with a composition cache and a configurable pre-launch check."""

    def __init__(self, max_batch_size: Optional[int] = None,
                 params: Optional[Dict[str, str]] = None, validate: str = "all",
                 cache_compositions: bool = True) -> None:
        super().__init__(max_batch_size=max_batch_size, params=params)
        if validate not in VALIDATE_MODES:
            raise ValueError(f"hydra.sweeper.validate={validate!r}: must be one of "
                             f"{', '.join(VALIDATE_MODES)}")
        if not isinstance(cache_compositions, bool):
            raise ValueError(f"hydra.sweeper.cache_compositions={cache_compositions!r}: "
                             "must be true or false")
        self.validate = validate
        self.cache_compositions = cache_compositions
        self._checked = False

    def setup(self, *, hydra_context: HydraContext, task_function, config) -> None:
        if self.cache_compositions:
            from nhmr_exp.sweeping import CachingConfigLoader

            hydra_context = HydraContext(
                config_loader=CachingConfigLoader.wrap(hydra_context.config_loader),
                callbacks=hydra_context.callbacks)
        super().setup(hydra_context=hydra_context, task_function=task_function, config=config)

    def sweep(self, arguments: List[str]):
        if self.validate == "all":
            self._check(arguments)
        return super().sweep(arguments)

    def _check(self, arguments: List[str]) -> None:
        """Every job of the sweep checked (:func:`nhmr_exp.sweeping.check_jobs`) before the
        sweep folder is created and before the first batch is launched."""
        from hydra.core.override_parser.overrides_parser import OverridesParser

        from nhmr_exp.sweeping import check_jobs, check_jobs_beside, pool_workers, warm_numba

        tic = time.perf_counter()
        params_conf = self._parse_config() + list(arguments)
        parser = OverridesParser.create(config_loader=self.hydra_context.config_loader)
        batches = self.split_arguments(parser.parse_overrides(params_conf), None)
        jobs = [job for batch in batches for job in batch]
        launcher = getattr(self, "launcher", None)
        if isinstance(launcher, NhmrPoolLauncher) and pool_workers(launcher, len(jobs)) >= 2:
            # two cores or more: the check in a forked process, numba's start here meanwhile
            built = check_jobs_beside(self.hydra_context.config_loader, self.config, jobs,
                                      lambda: warm_numba(self.config))
        else:
            built = check_jobs(self.hydra_context.config_loader, self.config, jobs)
        self._checked = True
        log.debug("checked the configs of %d jobs (%d built) before launching in %.2f s",
                  len(jobs), built, time.perf_counter() - tic)

    def validate_batch_is_legal(self, batch: Sequence[Sequence[str]]) -> None:
        if self.validate == "none" or self._checked:
            return
        super().validate_batch_is_legal(batch)


try:
    from hydra_plugins.hydra_joblib_launcher.joblib_launcher import JoblibLauncher
except ImportError:  # pragma: no cover - hydra-joblib-launcher is a dependency
    JoblibLauncher = None

if JoblibLauncher is not None:

    class NhmrJoblibLauncher(JoblibLauncher):
        """Hydra's joblib launcher, restoring Hydra's state once per worker and sweep."""

        def launch(self, job_overrides, initial_job_idx):
            from nhmr_exp.sweeping import launch

            return launch(self, job_overrides, initial_job_idx)


class NhmrPoolLauncher(Launcher):
    """Jobs on ``n_jobs`` processes forked from the launching process (``hydra/launcher=nhmr_pool``)."""

    def __init__(self, n_jobs: int = -1) -> None:
        if isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or n_jobs == 0 or n_jobs < -1:
            raise ValueError(f"hydra.launcher.n_jobs={n_jobs!r}: must be a positive int, or -1 "
                             "(one worker per CPU)")
        self.n_jobs = n_jobs
        self.config = None
        self.task_function = None
        self.hydra_context = None

    def setup(self, *, hydra_context: HydraContext, task_function, config) -> None:
        self.config = config
        self.task_function = task_function
        self.hydra_context = hydra_context

    def launch(self, job_overrides, initial_job_idx):
        from nhmr_exp.sweeping import pool_launch

        return pool_launch(self, job_overrides, initial_job_idx)
