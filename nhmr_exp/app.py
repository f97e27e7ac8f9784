"""The Hydra task: one job = one closed-loop run (``@hydra.main``).

``python -m nhmr_exp.app [OVERRIDES]`` is Hydra's own entry point for the task; ``nhmr-exp run``
and ``nhmr-exp sweep`` (:mod:`nhmr_exp.cli`) check the overrides first and then call the same
:func:`main`, so that Hydra's stock sweeper, every stock launcher and every Hydra flag work.

The job's lines (progress, result, errors) go to the ``nhmr_exp`` logger: Hydra's job logging
writes them to the job's ``app.log`` and to its console handler.  With Hydra's job logging off
(``hydra/job_logging=disabled``) they are printed to stderr instead.

Parent watchdog
---------------
A job that runs in a worker process of the launching process (joblib's loky workers,
submitit's local executor) watches its parent: if the launching process dies (SIGKILL, the
terminal closed), the worker would otherwise go on with jobs whose results nobody collects
and wait for more.  :func:`start_parent_watchdog` sends the worker SIGTERM (the job stops at its
next block boundary and records ``interrupted``; between jobs SIGTERM ends the process) and
repeats it until the process is gone.  A job arms it; so does every worker of the joblib launcher
as it starts (the CLI makes it loky's ``initializer``), so that a worker that never got a job
does not outlive its launcher either.  It is armed only in a direct child of the process named
by ``NHMR_LAUNCHER_PID`` on the host ``NHMR_LAUNCHER_HOST`` (both set by the CLI), or in a
worker of that host that takes a queued job after the launcher died; a job on a cluster node or
in a Ray worker is never touched.
"""

from __future__ import annotations

import logging
import math
import os
import signal
import socket
import sys
import threading
import time
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from nhmr_exp import schema
from nhmr_exp.paths import CONF_DIR

schema.register()
log = logging.getLogger("nhmr_exp")

#: environment variable naming the launching process (set by the CLI for the jobs it starts)
LAUNCHER_PID_ENV = "NHMR_LAUNCHER_PID"
#: environment variable naming the host of the launching process
LAUNCHER_HOST_ENV = "NHMR_LAUNCHER_HOST"
#: environment variable that makes a job skip itself when already completed (``--resume``)
RESUME_ENV = "NHMR_RESUME"
#: [s] how often the watchdog looks at the parent process, and re-sends SIGTERM
WATCHDOG_PERIOD_S = 1.0

_watchdog_lock = threading.Lock()
_watchdog_started = False


def debug_enabled() -> bool:
    """Whether ``--debug`` / ``NHMR_DEBUG=1`` asks for tracebacks."""
    return os.environ.get("NHMR_DEBUG", "") not in ("", "0")


def _say(level: int, msg: str) -> None:
    """One job line: to the ``nhmr_exp`` logger when logging is configured (Hydra's job logging:
    console and ``app.log``), else to stderr."""
    if log.hasHandlers() and not log.disabled and log.isEnabledFor(level):
        log.log(level, msg)
    else:
        print(msg, file=sys.stderr, flush=True)


def _watch_parent(parent: int, period_s: float) -> None:
    while os.getppid() == parent:
        time.sleep(period_s)
    # the launching process is gone: stop, and keep asking until this process ends
    while True:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5 * period_s)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def start_parent_watchdog(period_s: float = WATCHDOG_PERIOD_S) -> bool:
    """Start (once per process) a daemon thread that ends this worker when its launcher dies.

    Armed in a direct child of the launching process named by ``NHMR_LAUNCHER_PID`` on the host
    ``NHMR_LAUNCHER_HOST``, and in a worker of that host whose launcher is already gone (a queued
    job taken after the launcher died): the job then stops at once, recorded ``interrupted``.

    Returns
    -------
    bool
        True if this process is now watched; False otherwise (the launching process itself, a job
        on another host, no CLI).
    """
    global _watchdog_started
    try:
        parent = int(os.environ.get(LAUNCHER_PID_ENV, ""))
    except ValueError:
        return False
    if parent <= 1 or parent == os.getpid() or os.environ.get(LAUNCHER_HOST_ENV) != socket.gethostname():
        return False
    if os.getppid() != parent and _alive(parent):
        return False  # not a worker of the launcher (e.g. a Ray worker): nothing to watch
    with _watchdog_lock:
        if not _watchdog_started:
            threading.Thread(
                target=_watch_parent, args=(parent, period_s), name="nhmr-parent-watchdog", daemon=True
            ).start()
            _watchdog_started = True
    return True


def task(cfg: DictConfig) -> float:
    """Run one job into Hydra's output dir.

    Returns
    -------
    float
        The sweep objective (:func:`nhmr_exp.model.metrics.objective`; inf unless completed).
    """
    from nhmr_exp.experiment import ConfigError, completed_record, run_job
    from nhmr_exp.model.metrics import objective

    # A log line that cannot be written (app.log on a full disk) must not print a traceback
    # over the one-line error: logging's public switch for handler errors, in this job's process.
    logging.raiseExceptions = False

    start_parent_watchdog()
    hc = HydraConfig.get()
    out_dir = Path(hc.runtime.output_dir)
    choices = {k: str(v) for k, v in hc.runtime.choices.items() if not k.startswith("hydra") and v is not None}
    overrides = list(hc.overrides.task)
    multirun = hc.mode == RunMode.MULTIRUN
    tag = f"job {hc.job.num}" if multirun else "run"
    label = choices.get("controller", "?")
    if os.environ.get(RESUME_ENV, "") == "1":
        done = completed_record(out_dir, cfg)
        if done is not None:
            _say(logging.INFO, f"[{tag} {label}] skipped: already completed with the same config ({out_dir})")
            return objective(done, energy_weight=_energy_weight(cfg))
    try:
        record = run_job(
            cfg,
            out_dir,
            choices=choices,
            overrides=overrides,
            progress=lambda msg: _say(logging.INFO, f"[{tag} {label}] {msg}"),
        )
    except ConfigError as exc:
        _say(logging.ERROR, f"error: {exc}")
        if debug_enabled():
            raise
        if multirun:
            return math.inf
        raise SystemExit(2) from None
    except KeyboardInterrupt:
        _say(logging.WARNING, f"[{tag} {label}] interrupted; partial log kept in {out_dir}")
        raise SystemExit(130) from None
    except Exception as exc:
        _say(logging.ERROR, f"error: {tag} ({label}) failed: {type(exc).__name__}: {exc}  (details: set NHMR_DEBUG=1)")
        if debug_enabled():
            raise
        if multirun:
            return math.inf
        raise SystemExit(1) from None
    m = record["metrics"]
    status = record["status"]
    extra = f" ({record['reason']})" if record["reason"] else ""
    if m:
        _say(
            logging.INFO,
            f"[{tag} {label}] {status}{extra}: L2[eta1]={m['l2.eta1']:.4g} "
            f"L2[eta2]={m['l2.eta2']:.4g} peak|tau|={m['peak_tau']:.3g} N m  "
            f"wall {record['wall_time_s']:.1f} s -> {out_dir}",
        )
    else:
        _say(logging.INFO, f"[{tag} {label}] {status}{extra} -> {out_dir}")
    if status == "interrupted":
        raise SystemExit(130)
    return objective(record, energy_weight=_energy_weight(cfg))


def _energy_weight(cfg: DictConfig) -> float | None:
    """``objective.energy_weight`` of the job's config (a YAML or an override), if it has one."""
    node = cfg.get("objective")
    value = node.get("energy_weight") if node is not None else None
    return None if value is None else float(value)


#: Hydra's entry point for the task (reads ``sys.argv``)
main = hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")(task)

if __name__ == "__main__":
    # Run the task of the *imported* module: launchers that pickle the task function (submitit,
    # Ray) then pickle it by reference (nhmr_exp.app.task); from __main__, cloudpickle would
    # pickle it by value with its globals (the watchdog's lock cannot be pickled).
    from nhmr_exp.app import main as imported_main

    imported_main()
