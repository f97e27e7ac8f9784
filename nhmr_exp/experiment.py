"""The composition root: config -> objects -> simulation -> logs and metrics.

This is the only module that calls ``hydra.utils.instantiate``.  Data flows
one way: :func:`build` turns a composed config into the numerical objects,
:func:`run_job` simulates them, streams the time series to ``run.mcap``
(:mod:`nhmr_exp.recording`) and writes ``metrics.json`` atomically.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import inspect
import json
import logging
import math
import os
import platform
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from omegaconf import DictConfig, OmegaConf

from nhmr_exp.model.disturbances import Disturbance, MeasurementNoise
from nhmr_exp.model.robot import Robot
from nhmr_exp.model.simulate import InitialCondition, SimSettings, simulate
from nhmr_exp.model.trajectories import Trajectory

log = logging.getLogger("nhmr_exp")

#: MCAP channels: topic -> signal names (see nhmr_exp.model.simulate.SIGNALS)
CHANNELS: dict[str, list[str]] = {
    "/state": ["x", "y", "theta", "arc", "v1", "v2", "nu1", "nu2"],
    "/reference": ["vd1", "vd2", "vd_dot1", "vd_dot2", "vd_ddot1", "vd_ddot2"],
    "/error": ["eta1", "eta2", "eta_dot1", "eta_dot2"],
    "/sliding": ["s1", "s2", "frac1_1", "frac1_2", "frac2_1", "frac2_2"],
    "/control": ["tau_bar1", "tau_bar2", "tau_right", "tau_left"],
    "/adaptation": ["chi1", "chi2", "w_hat_norm", "mu_hat", "delta"],
    "/disturbance": ["dist_x", "dist_y", "dist_theta"],
}

#: ``log.layout`` -> MCAP channels. ``families``: one channel per signal family (above);
#: ``step``: one channel ``/step`` whose message carries every signal of a control step (one
#: record per step instead of seven: half the bytes with CDR, see docs/performance.md).
LAYOUTS: dict[str, dict[str, list[str]]] = {
    "families": CHANNELS,
    "step": {"/step": [name for fields in CHANNELS.values() for name in fields]},
}

STATUSES = ("completed", "diverged", "interrupted", "failed")


class ConfigError(ValueError):
    """A config value is invalid; the message is one line naming key, value and what is allowed."""


@dataclass
class Experiment:
    """Everything a run needs, built from a config."""

    robot: Robot
    trajectory: Trajectory
    disturbance: Disturbance
    controller: Any
    sim: SimSettings
    initial: InitialCondition
    measurement: MeasurementNoise
    seed: int
    steady_state_from: float
    log_mcap: bool
    log_decimation: int
    log_block_s: float
    log_encoding: str = "json"
    log_layout: str = "families"
    log_compression: str = "zstd"


def _first_line(exc: BaseException) -> str:
    msg = str(exc).strip().splitlines()
    return msg[0] if msg else type(exc).__name__


def _root_cause(exc: BaseException) -> BaseException:
    seen = set()
    while exc.__cause__ is not None and id(exc) not in seen:
        seen.add(id(exc))
        exc = exc.__cause__
    return exc


def _keyword_names(cls) -> list[str]:
    """Keyword parameters a class accepts, following ``**kwargs`` up the MRO."""
    names: list[str] = []
    for klass in getattr(cls, "__mro__", [cls]):
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        params = inspect.signature(init).parameters.values()
        has_var_kw = False
        for p in params:
            if p.kind is p.VAR_KEYWORD:
                has_var_kw = True
            elif p.name != "self" and p.kind is not p.VAR_POSITIONAL and p.name not in names:
                names.append(p.name)
        if not has_var_kw:
            break
    return names


def _instantiate(group: str, node) -> Any:
    """``instantiate`` one group with clear one-line errors."""
    from hydra.errors import InstantiationException
    from hydra.utils import get_class, instantiate

    if node is None or not isinstance(node, DictConfig) or "_target_" not in node:
        raise ConfigError(f"{group}: missing `_target_` (choose an option of conf/{group}/)")
    try:
        return instantiate(node, _convert_="all")
    except InstantiationException as exc:
        cause = _root_cause(exc)
        text = _first_line(cause)
        if isinstance(cause, TypeError) and "unexpected keyword argument" in text:
            bad = text.split("'")[1] if "'" in text else "?"
            try:
                allowed = ", ".join(_keyword_names(get_class(node._target_)))
            except Exception:  # pragma: no cover - best effort
                allowed = "see the class docstring"
            raise ConfigError(f"{group}.{bad}: unknown key for {node._target_}; allowed: {allowed}") from None
        if isinstance(cause, ValueError):
            # the classes name the key themselves (e.g. "controller.alpha=1.5: ...")
            raise ConfigError(text) from None
        raise ConfigError(f"{group}: {text}") from None


def _check(cond: bool, msg: str) -> None:
    if not cond:
        raise ConfigError(msg)


def build(cfg: DictConfig) -> Experiment:
    """Validate the whole config and build the run's objects (no simulation yet).

    Raises
    ------
    ConfigError
        With a one-line message naming the key, the value and what is allowed.
    """
    robot = _instantiate("robot", cfg.robot)
    trajectory = _instantiate("trajectory", cfg.trajectory)
    disturbance = _instantiate("disturbance", cfg.disturbance)
    controller = _instantiate("controller", cfg.controller)
    _check(isinstance(robot, Robot), f"robot: _target_ must build a nhmr_exp.model.robot.Robot, got {type(robot).__name__}")
    _check(isinstance(trajectory, Trajectory), "trajectory: _target_ must build a nhmr_exp.model.trajectories.Trajectory")
    _check(isinstance(disturbance, Disturbance), "disturbance: _target_ must build a nhmr_exp.model.disturbances.Disturbance")
    for meth in ("reset", "step"):
        _check(callable(getattr(controller, meth, None)), f"controller: {type(controller).__name__} has no {meth}()")
    s = cfg.sim
    try:
        # every field of SimSettings comes from sim.* (the typed schema adds steady_state_from)
        sim = SimSettings(**{f.name: s[f.name] for f in dataclasses.fields(SimSettings)})
    except ValueError as exc:
        raise ConfigError(_first_line(exc)) from None
    ssf = float(s.steady_state_from)
    _check(math.isfinite(ssf) and 0 <= ssf < sim.duration,
           f"sim.steady_state_from={ssf!r}: must lie in [0, sim.duration={sim.duration})")
    _check(trajectory.reduction == robot.reduction,
           f"trajectory: {type(trajectory).__name__} is defined for reduction {trajectory.reduction!r} "
           f"but robot.reduction={robot.reduction!r} (use robot=vomega for circle/figure_eight)")
    if robot.reduction == "y_theta":
        smin = trajectory.min_abs_sin_theta(sim.duration, sim.dt)
        _check(smin > sim.sin_min,
               f"trajectory: min |sin theta_d| = {smin:.3g} on [0, {sim.duration:g}] s comes within the "
               f"y_theta singularity margin sim.sin_min={sim.sin_min:g}; keep theta_d away from 0 and pi")
    if sim.engine == "fast":
        from nhmr_exp.model.simulate import resolve_engine

        try:
            resolve_engine(sim, controller)
        except ValueError as exc:
            raise ConfigError(_first_line(exc)) from None
    mem = getattr(controller, "memory_s", None)
    if mem is not None:
        _check(mem <= sim.duration, f"controller.memory_s={mem!r}: longer than the run (sim.duration={sim.duration:g} s)")
        _check(mem >= sim.dt, f"controller.memory_s={mem!r}: shorter than one step (sim.dt={sim.dt:g} s)")
    try:
        disturbance.check(sim.dt)
    except ValueError as exc:
        raise ConfigError(_first_line(exc)) from None
    ini = cfg.initial
    for key in ("offset", "nu0", "offset_std"):
        val = list(ini[key])
        _check(len(val) == 2 and all(math.isfinite(float(v)) for v in val),
               f"initial.{key}={val!r}: must be 2 finite numbers")
    _check(all(float(v) >= 0 for v in ini.offset_std), f"initial.offset_std={list(ini.offset_std)!r}: must be >= 0")
    initial = InitialCondition(offset=tuple(map(float, ini.offset)), nu0=tuple(map(float, ini.nu0)),
                               offset_std=tuple(map(float, ini.offset_std)), x0=float(ini.x0), y0=float(ini.y0))
    if robot.reduction == "y_theta":
        from nhmr_exp.model.simulate import initial_state

        th0 = float(initial_state(trajectory, robot.reduction, initial)[2])
        _check(abs(math.sin(th0)) > sim.sin_min,
               f"initial.offset={list(initial.offset)!r}: puts theta(0) = {th0:.4g} rad within the y_theta "
               f"singularity margin sim.sin_min={sim.sin_min:g}")
    try:
        measurement = MeasurementNoise(std_v=list(cfg.measurement.std_v), std_nu=list(cfg.measurement.std_nu))
    except ValueError as exc:
        raise ConfigError(_first_line(exc)) from None
    lg = cfg.log
    _check(int(lg.decimation) >= 1, f"log.decimation={lg.decimation!r}: must be an integer >= 1")
    _check(float(lg.block_s) > 0, f"log.block_s={lg.block_s!r}: must be > 0 [s]")
    from nhmr_exp.recording import COMPRESSIONS, ENCODINGS

    _check(str(lg.encoding) in ENCODINGS, f"log.encoding={str(lg.encoding)!r}: must be one of {', '.join(ENCODINGS)}")
    _check(str(lg.layout) in LAYOUTS, f"log.layout={str(lg.layout)!r}: must be one of {', '.join(LAYOUTS)}")
    _check(str(lg.compression) in COMPRESSIONS,
           f"log.compression={str(lg.compression)!r}: must be one of {', '.join(COMPRESSIONS)}")
    seed = int(cfg.seed)
    _check(seed >= 0, f"seed={seed!r}: must be an integer >= 0")
    return Experiment(robot=robot, trajectory=trajectory, disturbance=disturbance, controller=controller,
                      sim=sim, initial=initial, measurement=measurement, seed=seed,
                      steady_state_from=ssf, log_mcap=bool(lg.mcap), log_decimation=int(lg.decimation),
                      log_block_s=float(lg.block_s), log_encoding=str(lg.encoding),
                      log_layout=str(lg.layout), log_compression=str(lg.compression))


# ---------------------------------------------------------------------------
# provenance and files
# ---------------------------------------------------------------------------

@functools.lru_cache(maxsize=1)
def _provenance_cached() -> tuple[tuple[str, str], ...]:
    return tuple(_provenance().items())


def provenance() -> dict[str, str]:
    """Git commit and dirty flag of the source tree, package versions, platform
    (computed once per process: a sweep worker runs many jobs)."""
    return dict(_provenance_cached())


def _provenance() -> dict[str, str]:
    from importlib import metadata

    out: dict[str, str] = {"python": platform.python_version(), "platform": platform.platform()}
    src = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True,
                                text=True, timeout=5)
        if commit.returncode == 0:
            out["git_commit"] = commit.stdout.strip()
            dirty = subprocess.run(["git", "-C", str(src), "status", "--porcelain", "--untracked-files=no"],
                                   capture_output=True, text=True, timeout=5)
            out["git_dirty"] = "true" if dirty.stdout.strip() else "false"
        else:
            out["git_commit"], out["git_dirty"] = "unknown", "unknown"
    except (OSError, subprocess.SubprocessError):
        out["git_commit"], out["git_dirty"] = "unknown", "unknown"
    for pkg in ("nhmr-exp", "numpy", "scipy", "hydra-core", "omegaconf", "mcap", "pandas", "matplotlib"):
        try:
            out[f"version.{pkg}"] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[f"version.{pkg}"] = "not installed"
    return out


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temp file in the same folder + rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _json_safe(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, (np.floating,)):
        return _json_safe(float(obj))
    if isinstance(obj, (np.integer,)):
        return int(obj)
    return obj


def config_hash(resolved_yaml: str) -> str:
    return hashlib.sha256(resolved_yaml.encode("utf-8")).hexdigest()[:16]


class _StopFlag:
    """SIGINT/SIGTERM set a flag that the loop polls at block boundaries."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._old: dict[int, Any] = {}

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[sig] = signal.signal(sig, self._handler)
            except (ValueError, OSError):  # not the main thread: no handlers
                pass
        return self

    def _handler(self, signum, frame):
        if self.signum is not None:  # second signal: give up immediately
            raise KeyboardInterrupt
        self.signum = signum

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        return False

    def __call__(self) -> bool:
        return self.signum is not None


def run_job(
    cfg: DictConfig,
    out_dir: Path,
    *,
    choices: Mapping[str, str] | None = None,
    overrides: Sequence[str] = (),
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Build, simulate, log. Writes ``run.mcap`` (if enabled) and ``metrics.json`` into ``out_dir``.

    Returns the metrics record (the content of ``metrics.json``).  A config
    error raises :class:`ConfigError` *after* writing a ``failed`` record.
    """
    from nhmr_exp.model.metrics import compute_metrics

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    choices = dict(choices or {})
    resolved = OmegaConf.to_yaml(cfg, resolve=True)
    record: dict[str, Any] = {
        "status": "failed", "reason": "", "t_end": 0.0,
        "duration": float(cfg.sim.duration) if "sim" in cfg else None,
        "controller": choices.get("controller", ""),
        "reduction": None, "seed": int(cfg.get("seed", 0)),
        "overrides": list(overrides),
        "sweep_params": {o.split("=", 1)[0]: o.split("=", 1)[1] for o in overrides
                         if "=" in o and not o.startswith(("controller=", "hydra", "+hydra", "experiment="))},
        "choices": choices,
        "config_hash": config_hash(resolved),
        "metrics": {},
        "wall_time_s": None,
        "mcap": None,
    }
    metrics_path = out_dir / "metrics.json"
    t_wall = time.perf_counter()
    try:
        exp = build(cfg)
    except ConfigError as exc:
        record["reason"] = str(exc)
        atomic_write_text(metrics_path, json.dumps(_json_safe(record), indent=2) + "\n")
        raise
    record["reduction"] = exp.robot.reduction
    # a first record: if the process is killed, the folder still says what happened
    atomic_write_text(metrics_path, json.dumps(_json_safe(dict(record, status="running")), indent=2) + "\n")
    rng = np.random.default_rng(exp.seed)
    block_steps = max(1, int(round(exp.log_block_s / exp.sim.dt)))
    last_report = [time.perf_counter()]
    writer = None

    channels = LAYOUTS[exp.log_layout]

    def on_block(sig, k0, k1):
        if writer is not None:
            writer.write_block(sig["time"][k0:k1],
                               {topic: {f: sig[f][k0:k1] for f in fields} for topic, fields in channels.items()})
        if progress is not None and time.perf_counter() - last_report[0] > 2.0:
            last_report[0] = time.perf_counter()
            progress(f"t = {sig['time'][k1 - 1]:.1f} / {exp.sim.duration:g} s")

    # Whatever happens below, the final record is written (finally), with the status that
    # describes what happened: completed/diverged (the loop's), interrupted, or failed.
    try:
        if exp.log_mcap:
            from nhmr_exp.recording import RunWriter

            writer = RunWriter(
                out_dir / "run.mcap", channels=channels, decimation=exp.log_decimation, profile="nhmr-exp",
                encoding=exp.log_encoding, compression=exp.log_compression,
                metadata={
                    "config": {"yaml": resolved, "config_hash": record["config_hash"]},
                    "provenance": provenance(),
                    "run": {"seed": str(exp.seed), "controller": record["controller"],
                            "controller_class": type(exp.controller).__name__,
                            "reduction": exp.robot.reduction, "overrides": json.dumps(list(overrides))},
                },
            )
            record["mcap"] = "run.mcap"
        with _StopFlag() as stop:
            result = simulate(robot=exp.robot, controller=exp.controller, trajectory=exp.trajectory,
                              disturbance=exp.disturbance, sim=exp.sim, initial=exp.initial,
                              measurement=exp.measurement, rng=rng, on_block=on_block,
                              block_steps=block_steps, should_stop=stop)
            metrics = compute_metrics(result, steady_state_from=exp.steady_state_from)
            reason = result.reason
            if stop.signum is not None and result.status == "interrupted":
                reason = f"{signal.Signals(stop.signum).name} received; " + reason
            record.update(status=result.status, reason=reason, t_end=result.t_end,
                          engine=result.info.get("engine", ""), metrics=metrics)
        if exp.sim.engine == "auto" and record["engine"] == "reference":
            log.info("sim.engine=auto: %s has no compiled loop, ran the reference loop",
                     type(exp.controller).__name__)
    except KeyboardInterrupt:
        # a second SIGINT/SIGTERM, or one outside the simulation loop
        record.update(status="interrupted", reason="interrupted by a signal before the run could finish",
                      metrics={})
        raise
    except Exception as exc:  # a bug or a numerical failure: record it, keep the log
        record.update(status="failed", reason=f"{type(exc).__name__}: {_first_line(exc)}", metrics={})
        raise
    finally:
        record["wall_time_s"] = time.perf_counter() - t_wall
        if writer is not None:
            try:
                try:
                    writer.add_metadata("status", {"status": record["status"], "reason": record["reason"],
                                                   "t_end": repr(record["t_end"]),
                                                   "engine": str(record.get("engine", ""))})
                finally:
                    writer.close()
            except Exception as exc:  # the log is damaged, the record must still be written
                record["log_error"] = f"{type(exc).__name__}: {_first_line(exc)}"
        atomic_write_text(metrics_path, json.dumps(_json_safe(record), indent=2) + "\n")
    return record


def completed_record(out_dir: Path, cfg: DictConfig) -> dict | None:
    """The job's metrics record if it already completed with the same resolved config (resume)."""
    path = Path(out_dir) / "metrics.json"
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if rec.get("status") != "completed" or not rec.get("metrics"):
        return None
    if rec.get("config_hash") != config_hash(OmegaConf.to_yaml(cfg, resolve=True)):
        return None
    return rec


def objective(record: Mapping) -> float:
    """Scalar returned to Hydra sweepers: L2[eta1] + L2[eta2] (inf unless completed)."""
    m = record.get("metrics") or {}
    if record.get("status") != "completed" or "l2.eta1" not in m:
        return float("inf")
    return float(m["l2.eta1"] + m["l2.eta2"])
