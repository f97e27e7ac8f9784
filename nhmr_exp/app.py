"""The Hydra task: one job = one closed-loop run (``@hydra.main``).

``python -m nhmr_exp.app [OVERRIDES]`` works like ``nhmr-exp run``; the CLI
(:mod:`nhmr_exp.cli`) drives the same task function through Hydra so that
launchers, sweepers and every Hydra flag keep working.
"""

from __future__ import annotations

import logging
import math
import os
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from nhmr_exp import schema
from nhmr_exp.paths import CONF_DIR

schema.register()
log = logging.getLogger("nhmr_exp")


def debug_enabled() -> bool:
    return os.environ.get("NHMR_DEBUG", "") not in ("", "0") or os.environ.get("HYDRA_FULL_ERROR", "") == "1"


def task(cfg: DictConfig) -> float:
    """Run one job into Hydra's output dir; return the sweep objective."""
    from nhmr_exp.experiment import ConfigError, completed_record, objective, run_job

    hc = HydraConfig.get()
    out_dir = Path(hc.runtime.output_dir)
    choices = {k: str(v) for k, v in hc.runtime.choices.items() if not k.startswith("hydra") and v is not None}
    overrides = list(hc.overrides.task)
    multirun = hc.mode == RunMode.MULTIRUN
    tag = f"job {hc.job.num}" if multirun else "run"
    label = choices.get("controller", "?")
    if os.environ.get("NHMR_RESUME", "") == "1":
        done = completed_record(out_dir, cfg)
        if done is not None:
            print(f"[{tag} {label}] skipped: already completed with the same config ({out_dir})",
                  file=sys.stderr, flush=True)
            return objective(done)
    try:
        record = run_job(cfg, out_dir, choices=choices, overrides=overrides,
                         progress=lambda msg: print(f"[{tag} {label}] {msg}", file=sys.stderr, flush=True))
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        if debug_enabled():
            raise
        if multirun:
            return math.inf
        raise SystemExit(2)
    except KeyboardInterrupt:
        print(f"[{tag} {label}] interrupted; partial log kept in {out_dir}", file=sys.stderr, flush=True)
        raise SystemExit(130)
    except Exception as exc:
        print(f"error: {tag} ({label}) failed: {type(exc).__name__}: {exc}  (details: set NHMR_DEBUG=1)",
              file=sys.stderr, flush=True)
        if debug_enabled():
            raise
        if multirun:
            return math.inf
        raise SystemExit(1)
    m = record["metrics"]
    status = record["status"]
    extra = f" ({record['reason']})" if record["reason"] else ""
    if m:
        print(f"[{tag} {label}] {status}{extra}: L2[eta1]={m['l2.eta1']:.4g} L2[eta2]={m['l2.eta2']:.4g} "
              f"peak|tau|={m['peak_tau']:.3g} N m  wall {record['wall_time_s']:.1f} s -> {out_dir}",
              file=sys.stderr, flush=True)
    else:
        print(f"[{tag} {label}] {status}{extra} -> {out_dir}", file=sys.stderr, flush=True)
    if status == "interrupted":
        raise SystemExit(130)
    return objective(record)


main = hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")(task)

if __name__ == "__main__":
    main()
