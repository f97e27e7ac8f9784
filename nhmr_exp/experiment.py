"""The composition root: config -> objects -> simulation -> logs and metrics.

This is the only module that calls ``hydra.utils.instantiate``.  Data flows
one way: :func:`build` turns a composed config into the numerical objects,
:func:`run_job` simulates them, streams the time series to ``run.mcap``
(:mod:`nhmr_exp.recording`) and writes ``metrics.json`` atomically.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import hashlib
import inspect
import itertools
import json
import logging
import math
import os
import platform
import signal
import subprocess
import threading
import time
import typing
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
from omegaconf import DictConfig, OmegaConf

from nhmr_exp.files import STATUSES, atomic_write_text
from nhmr_exp.model.disturbances import Disturbance, MeasurementNoise
from nhmr_exp.model.robot import Robot
from nhmr_exp.model.simulate import InitialCondition, SimSettings, SimulationResult, simulate
from nhmr_exp.model.trajectories import PlanarTrajectory, Trajectory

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
    "/planar": ["x_ref", "y_ref", "theta_ref", "saturated"],
}

#: ``log.layout`` -> MCAP channels. ``families``: one channel per signal family (above);
#: ``step``: one channel ``/step`` whose message carries every signal of a control step (one
#: record per step instead of seven: half the bytes with CDR, see docs/performance.md).
LAYOUTS: dict[str, dict[str, list[str]]] = {
    "families": CHANNELS,
    "step": {"/step": [name for fields in CHANNELS.values() for name in fields]},
}

#: the config groups that name a class by ``_target_``, in build order
GROUPS = ("robot", "trajectory", "disturbance", "controller")

#: what a ``_target_`` of each group must be (the message of a refused one)
KINDS = {
    "robot": "a subclass of nhmr_exp.model.robot.Robot, or a function annotated `-> Robot`",
    "trajectory": "a subclass of nhmr_exp.model.trajectories.Trajectory",
    "disturbance": "a subclass of nhmr_exp.model.disturbances.Disturbance",
    "controller": "a class with reset() and step() methods",
}

#: estimated float64 values one simulation allocates per control step: 37 result signals, the
#: compiled loop's block buffer and GL history, reference, disturbance, noise and controller logs
#: (~80, rounded up). Used by the size check only.
FLOATS_PER_STEP = 96
#: estimated bytes of one logged control sample in run.mcap, by log.encoding (uncompressed
#: payload and record overhead; zstd writes less). Used by the size check only.
LOG_BYTES_PER_SAMPLE = {"json": 1200, "cdr": 400}

#: the shared gains (conf/gains/) and their shapes, checked before the controllers get them:
#: ``num`` a finite number, ``num?`` a finite number or null, ``int`` a whole number,
#: ``vecN`` a finite number or a list of N finite numbers, ``widths`` a number or a list
_GAIN_SPECS = {
    "alpha": "num",
    "ramp_s": "num",
    "memory_s": "num?",
    "lam": "vec2",
    "k1": "vec2",
    "k2": "vec2",
    "boundary_layer": "num",
    "rbf.n_nodes": "int",
    "rbf.low": "num",
    "rbf.high": "num",
    "rbf.width": "widths",
    "rbf.gain": "num",
    "rbf.input_scale.eta": "num",
    "rbf.input_scale.eta_dot": "num",
    "rbf.input_scale.frac1": "num",
    "rbf.input_scale.frac2": "num",
    "compensator.gamma_phi": "vec4",
    "compensator.phi0": "vec4",
    "compensator.delta0": "num",
    "compensator.beta": "num",
}
#: the same for the controller node of the built-in RBF sliding mode controllers
_CONTROLLER_SPECS = {
    **{k: v for k, v in _GAIN_SPECS.items() if not k.startswith("compensator.")},
    "gamma_phi": "vec4",
    "phi0": "vec4",
    "delta0": "num",
    "beta": "num",
}
_ALLOWED = {
    "num": "a finite number",
    "num?": "a finite number or null",
    "int": "a whole number",
    "vec2": "a finite number or a list of 2 finite numbers",
    "vec4": "a finite number or a list of 4 finite numbers",
    "widths": "a finite number or a list of finite numbers",
}


class ConfigError(ValueError):
    """A config value is invalid; the message is one line naming key, value and what is allowed."""


class NeedsHydraConfig(ConfigError):
    """A value uses a ``${hydra:...}`` resolver, which only resolves inside a Hydra job: checks made
    before Hydra runs (the CLI's) leave such a config to the job, which checks it again."""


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
    log_encoding: str = "cdr"
    log_layout: str = "step"
    log_compression: str = "zstd"
    log_viz_rate_hz: float = 50.0
    guidance: Any = None

    def simulate(self, *, rng: np.random.Generator | None = None, **kwargs: Any) -> SimulationResult:
        """Run the closed loop on these objects (the one place that hands every part to
        :func:`~nhmr_exp.model.simulate.simulate`); ``rng`` defaults to one seeded with ``seed``,
        ``kwargs`` (``on_block``, ``block_steps``, ``should_stop``) pass through."""
        return simulate(
            robot=self.robot,
            controller=self.controller,
            trajectory=self.trajectory,
            disturbance=self.disturbance,
            sim=self.sim,
            initial=self.initial,
            measurement=self.measurement,
            guidance=self.guidance,
            rng=np.random.default_rng(self.seed) if rng is None else rng,
            **kwargs,
        )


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


def _show(value) -> str:
    """A value as the user would type it in an override."""
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    if isinstance(value, str):
        return value
    return repr(value)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


# ---------------------------------------------------------------------------
# checks before anything is called or allocated (issue 14 items 2-4)
# ---------------------------------------------------------------------------


def resolve(cfg) -> dict:
    """The config as plain, resolved containers (no ``hydra`` node); interpolation errors are
    :class:`ConfigError`."""
    if isinstance(cfg, Mapping) and not isinstance(cfg, DictConfig):
        return {k: v for k, v in cfg.items() if k != "hydra"}
    out: dict = {}
    for key in cfg:
        if key == "hydra":  # Hydra's own node (its ${hydra.job.num} & co. exist only inside a job)
            continue
        try:
            value = cfg[key]
            out[key] = OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value
        except Exception as exc:  # InterpolationResolutionError and friends
            if "HydraConfig was not set" in str(exc):  # ${hydra:...}: resolvable only inside a job
                raise NeedsHydraConfig(f"{key}: {_first_line(exc)}") from None
            raise ConfigError(f"config: {_first_line(exc)}") from None
    return out


def _locate(key: str, target) -> Any:
    from hydra.utils import get_object

    if not isinstance(target, str) or not target:
        raise ConfigError(f"{key}._target_={_show(target)}: must be a dotted path to a class (module.Class)")
    try:
        return get_object(target)
    except Exception as exc:
        raise ConfigError(f"{key}._target_={target}: cannot be imported ({_first_line(_root_cause(exc))})") from None


def _is_controller_class(obj) -> bool:
    return inspect.isclass(obj) and all(callable(getattr(obj, m, None)) for m in ("reset", "step"))


def _robot_maker(obj) -> bool:
    """A Robot subclass, or a function (not a method of some class) annotated ``-> Robot``."""
    if inspect.isclass(obj):
        return issubclass(obj, Robot)
    if not inspect.isfunction(obj) or "." in getattr(obj, "__qualname__", "."):
        return False
    try:
        ret = typing.get_type_hints(obj).get("return")
    except Exception:
        return False
    return inspect.isclass(ret) and issubclass(ret, Robot)


def _kind_ok(kind: str, obj) -> bool:
    if kind == "robot":
        return _robot_maker(obj)
    if kind == "trajectory":
        return inspect.isclass(obj) and issubclass(obj, Trajectory)
    if kind == "disturbance":
        return inspect.isclass(obj) and issubclass(obj, Disturbance)
    return _is_controller_class(obj)


def _nested_targets(node, key: str):
    """``(key, node)`` of every dict with a ``_target_`` below ``node`` (not ``node`` itself)."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        sub = f"{key}[{k}]" if isinstance(node, list) else f"{key}.{k}"
        if isinstance(v, dict) and "_target_" in v:
            yield sub, v
        if isinstance(v, (dict, list)):
            yield from _nested_targets(v, sub)


def check_targets(resolved: Mapping) -> dict[str, Any]:
    """Resolve every ``_target_`` of the groups (nested ones too) without calling anything, and
    check its kind (:data:`KINDS`). A nested target (e.g. ``disturbance.parts[0]``) must be a
    disturbance under ``disturbance``, and a class of one of the four kinds elsewhere.

    Returns
    -------
    dict
        group -> the located top-level object (class or robot maker).
    """
    out = {}
    for group in GROUPS:
        node = resolved.get(group)
        if not isinstance(node, dict) or "_target_" not in node:
            raise ConfigError(f"{group}: missing `_target_` (choose an option of conf/{group}/)")
        obj = _locate(group, node["_target_"])
        if not _kind_ok(group, obj):
            raise ConfigError(f"{group}._target_={node['_target_']}: must be {KINDS[group]}")
        out[group] = obj
        for key, sub in _nested_targets(node, group):
            nested = _locate(key, sub["_target_"])
            if group == "disturbance":
                ok, allowed = _kind_ok("disturbance", nested), KINDS["disturbance"]
            else:
                ok = any(_kind_ok(kind, nested) for kind in GROUPS) and inspect.isclass(nested)
                allowed = "a class of one of the kinds robot, trajectory, disturbance or controller"
            if not ok:
                raise ConfigError(f"{key}._target_={sub['_target_']}: must be {allowed}")
    return out


def _walk(node, key: str):
    """``(dotted key, leaf value)`` of every leaf."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _walk(v, f"{key}.{k}" if key else str(k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _walk(v, f"{key}[{i}]")
    else:
        yield key, node


def _get(node, dotted: str, default=None):
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return default
        node = node[part]
    return node


_ABSENT = object()


def _check_shape(key: str, value, spec: str) -> None:
    ok = False
    if spec == "num?" and value is None:
        ok = True
    elif spec in ("num", "num?", "int"):
        ok = _is_number(value) and math.isfinite(value) and (spec != "int" or float(value) == int(value))
    elif spec.startswith("vec") or spec == "widths":
        n = int(spec[3:]) if spec.startswith("vec") else None
        if _is_number(value):
            ok = math.isfinite(value)
        elif isinstance(value, list):
            ok = (len(value) == n if n else len(value) >= 1) and all(_is_number(v) and math.isfinite(v) for v in value)
    if not ok:
        raise ConfigError(f"{key}={_show(value)}: must be {_ALLOWED[spec]}")


def check_values(resolved: Mapping, located: Mapping[str, Any] | None = None) -> None:
    """Value checks that need no object: no NaN anywhere; the shared gains and the built-in
    controllers' numbers have the right shape; the numbers a group's constructor annotates as
    ``float``/``int`` are numbers; ``initial``/``measurement`` are finite."""
    for key, val in _walk({k: v for k, v in resolved.items() if k != "batch"}, ""):
        if isinstance(val, float) and math.isnan(val):
            raise ConfigError(f"{key}=nan: must be a number (NaN is never a valid value)")
    w = (resolved.get("objective") or {}).get("energy_weight", 0.0)
    _check(
        _is_number(w) and math.isfinite(float(w)) and float(w) >= 0,
        f"objective.energy_weight={_show(w)}: must be a finite number >= 0",
    )
    gains = resolved.get("gains")
    if isinstance(gains, dict):
        for sub, spec in _GAIN_SPECS.items():
            val = _get(gains, sub, _ABSENT)
            if val is not _ABSENT:
                _check_shape(f"gains.{sub}", val, spec)
    located = located or {}
    from nhmr_exp.model.controllers.base import NeuralSlidingModeController

    ctrl_cls = located.get("controller")
    if inspect.isclass(ctrl_cls) and issubclass(ctrl_cls, NeuralSlidingModeController):
        for sub, spec in _CONTROLLER_SPECS.items():
            val = _get(resolved["controller"], sub, _ABSENT)
            if val is not _ABSENT:
                _check_shape(f"controller.{sub}", val, spec)
    for group in GROUPS:
        node, obj = resolved.get(group), located.get(group)
        if obj is None or not isinstance(node, dict):
            continue
        _check_annotated(group, node, obj)
        for key, sub in _nested_targets(node, group):
            try:
                from hydra.utils import get_object

                _check_annotated(key, sub, get_object(sub["_target_"]))
            except ConfigError:
                raise
            except Exception:  # pragma: no cover - located before
                pass
    ini = resolved.get("initial", {})
    for name in ("offset", "nu0", "offset_std"):
        val = ini.get(name)
        if not (isinstance(val, list) and len(val) == 2 and all(_is_number(v) and math.isfinite(v) for v in val)):
            raise ConfigError(f"initial.{name}={_show(val)}: must be 2 finite numbers")
    if any(v < 0 for v in ini["offset_std"]):
        raise ConfigError(f"initial.offset_std={ini['offset_std']!r}: must be >= 0")
    for name in ("x0", "y0"):
        val = ini.get(name)
        if not (_is_number(val) and math.isfinite(val)):
            raise ConfigError(f"initial.{name}={_show(val)}: must be a finite number [m]")
    meas = resolved.get("measurement", {})
    cpr = meas.get("encoder_cpr", 0)
    if not (_is_number(cpr) and math.isfinite(cpr) and cpr == int(cpr) and cpr >= 0):
        raise ConfigError(
            f"measurement.encoder_cpr={_show(cpr)}: must be a whole number >= 0 "
            "(counts per wheel revolution; 0 = ideal sensors)"
        )
    for name in ("std_v", "std_nu"):
        val = meas.get(name)
        if not (
            isinstance(val, list) and len(val) == 2 and all(_is_number(v) and math.isfinite(v) and v >= 0 for v in val)
        ):
            raise ConfigError(f"measurement.{name}={_show(val)}: must be 2 finite numbers >= 0")


def _check_annotated(key: str, node: Mapping, obj) -> None:
    """Keys whose constructor parameter is annotated ``float``/``int`` must hold numbers."""
    try:
        params = inspect.signature(obj, eval_str=True).parameters
    except (TypeError, ValueError, NameError):
        return
    for name, val in node.items():
        p = params.get(name)
        if p is None or p.annotation not in (float, int):
            continue
        if not _is_number(val):
            raise ConfigError(f"{key}.{name}={_show(val)}: must be a number")
        if p.annotation is int and float(val) != int(val):
            raise ConfigError(f"{key}.{name}={_show(val)}: must be a whole number")


def _rbf_nodes(rbf) -> int | None:
    if not isinstance(rbf, dict):
        return None
    kind = rbf.get("kind", "line")
    if kind == "line":
        n = rbf.get("n_nodes", 7)
        return int(n) if _is_number(n) and math.isfinite(n) else None
    if kind == "grid" and isinstance(rbf.get("levels"), list):
        return math.prod(len(lv) if isinstance(lv, list) else 1 for lv in rbf["levels"])
    if kind == "explicit" and isinstance(rbf.get("explicit"), list):
        return len(rbf["explicit"])
    return None


def check_sizes(resolved: Mapping, sim: SimSettings, *, concurrent: int = 1, n_sims: int = 1) -> None:
    """Refuse a problem larger than ``limits.*`` before anything is allocated.

    Parameters
    ----------
    resolved : mapping
        The resolved config.
    sim : SimSettings
        Already validated (its constructor allocates nothing).
    concurrent : int
        Simulations in memory at once (``batch.threads``).
    n_sims : int
        Simulations the job runs (``batch.axes``), for the log size.
    """
    lim = resolved.get("limits", {})
    max_steps = float(lim.get("max_steps", 2e7))
    steps = sim.n_steps * int(sim.substeps)
    if steps > max_steps:
        key, val = ("sim.substeps", sim.substeps) if sim.n_steps <= max_steps else ("sim.duration", sim.duration)
        raise ConfigError(
            f"{key}={_show(val)}: {steps:.3g} steps (sim.duration / sim.dt x sim.substeps) exceed "
            f"limits.max_steps={max_steps:.3g}; shorten the run, raise sim.dt, or raise limits.max_steps"
        )
    max_nodes = float(lim.get("max_rbf_nodes", 1e4))
    for key in ("gains.rbf", "controller.rbf"):
        n = _rbf_nodes(_get(resolved, key))
        if n is not None and n > max_nodes:
            what = "n_nodes" if _get(resolved, key + ".kind", "line") == "line" else "centres"
            raise ConfigError(f"{key}.{what}={n}: more RBF nodes than limits.max_rbf_nodes={max_nodes:.3g}")
    n_rec = sim.n_steps + 1
    nodes = max((_rbf_nodes(_get(resolved, k)) or 0) for k in ("gains.rbf", "controller.rbf"))
    per_sim = 8.0 * (FLOATS_PER_STEP * n_rec + 16 * nodes)
    mem = per_sim * max(1, concurrent)
    max_mem = float(lim.get("max_memory_bytes", 8e9))
    if mem > max_mem:
        extra = f" x {concurrent} at once (batch.threads)" if concurrent > 1 else ""
        raise ConfigError(
            f"sim.duration={_show(sim.duration)}: about {mem / 2**30:.3g} GiB of arrays ({n_rec} samples at "
            f"sim.dt={sim.dt:g}{extra}) exceed limits.max_memory_bytes={max_mem:.3g}"
        )
    lg = resolved.get("log", {})
    if lg.get("mcap"):
        dec = lg.get("decimation", 1)
        dec = int(dec) if _is_number(dec) and dec >= 1 else 1
        per_sample = LOG_BYTES_PER_SAMPLE.get(str(lg.get("encoding", "json")), max(LOG_BYTES_PER_SAMPLE.values()))
        logged = (n_rec // dec + 1) * per_sample * max(1, n_sims)
        max_log = float(lim.get("max_log_bytes", 8e9))
        if logged > max_log:
            raise ConfigError(
                f"log.decimation={dec}: about {logged / 2**30:.3g} GiB of MCAP log ({n_sims} simulation(s) of "
                f"{n_rec} samples) exceed limits.max_log_bytes={max_log:.3g}; use log=off, a larger "
                "log.decimation, or raise limits.max_log_bytes"
            )


def check_config(resolved: Mapping, *, concurrent: int = 1, n_sims: int = 1) -> tuple[dict, SimSettings]:
    """Every check that needs no object, in order: ``_target_`` kinds, values, sizes.

    Returns
    -------
    (located, sim)
        The located top-level targets and the validated :class:`SimSettings`.
    """
    located = check_targets(resolved)
    check_values(resolved, located)
    s = resolved.get("sim", {})
    try:
        # every field of SimSettings comes from sim.* (the typed schema adds steady_state_from)
        fields: dict[str, Any] = {
            f.name: s[f.name] if f.name in s else f.default for f in dataclasses.fields(SimSettings)
        }
        sim = SimSettings(**fields)
    except (ValueError, TypeError) as exc:
        raise ConfigError(_first_line(exc)) from None
    check_sizes(resolved, sim, concurrent=concurrent, n_sims=n_sims)
    return located, sim


def _instantiate(group: str, node: Mapping) -> Any:
    """``instantiate`` one group (a resolved plain node) with clear one-line errors."""
    from hydra.errors import InstantiationException
    from hydra.utils import get_class, instantiate

    try:
        return instantiate(node, _convert_="all")
    except InstantiationException as exc:
        cause = _root_cause(exc)
        text = _first_line(cause)
        if isinstance(cause, TypeError) and "unexpected keyword argument" in text:
            bad = text.split("'")[1] if "'" in text else "?"
            try:
                allowed = ", ".join(_keyword_names(get_class(node["_target_"])))
            except Exception:  # pragma: no cover - best effort
                allowed = "see the class docstring"
            raise ConfigError(f"{group}.{bad}: unknown key for {node['_target_']}; allowed: {allowed}") from None
        if isinstance(cause, ValueError) and (text.startswith(group) or "=" in text.split(":")[0]):
            # the classes name the key themselves (e.g. "controller.alpha=1.5: ...")
            raise ConfigError(text) from None
        raise ConfigError(f"{group}: {text}") from None


def _check(cond: bool, msg: str) -> None:
    if not cond:
        raise ConfigError(msg)


def build(cfg, *, concurrent: int = 1, n_sims: int = 1, objects: Mapping[str, Any] | None = None) -> Experiment:
    """Validate the whole config and build the run's objects (no simulation yet).

    Checks run before anything is called: every ``_target_`` is located and its kind checked,
    the values (NaN, shapes of the gains, numbers), then the problem size against ``limits.*``;
    only then are the groups instantiated and the cross-checks run (reduction, singularity
    margin of the reference, engine, memory window, initial heading).

    Parameters
    ----------
    cfg : DictConfig or mapping
        The composed config, or its resolved plain containers (:func:`resolve`).
    concurrent, n_sims : int
        Simulations at once / in the job (size checks of a batch).
    objects : mapping, optional
        group -> an already built object for that group's node (a batch builds each distinct
        group node once and passes copies).

    Raises
    ------
    ConfigError
        With a one-line message naming the key, the value and what is allowed.
    """
    resolved = resolve(cfg)
    _, sim = check_config(resolved, concurrent=concurrent, n_sims=n_sims)
    objects = dict(objects or {})
    built = {g: objects[g] if g in objects else _instantiate(g, resolved[g]) for g in GROUPS}
    robot, trajectory, disturbance, controller = (built[g] for g in GROUPS)
    _check(
        isinstance(robot, Robot), f"robot: _target_ must build a nhmr_exp.model.robot.Robot, got {type(robot).__name__}"
    )
    _check(
        isinstance(trajectory, Trajectory), "trajectory: _target_ must build a nhmr_exp.model.trajectories.Trajectory"
    )
    _check(
        isinstance(disturbance, Disturbance),
        "disturbance: _target_ must build a nhmr_exp.model.disturbances.Disturbance",
    )
    for meth in ("reset", "step"):
        _check(callable(getattr(controller, meth, None)), f"controller: {type(controller).__name__} has no {meth}()")
    raw_ssf = resolved["sim"].get("steady_state_from")
    if raw_ssf is None:  # default: the last half of the horizon
        ssf = 0.5 * sim.duration
    else:
        ssf = float(raw_ssf)
        _check(
            math.isfinite(ssf) and 0 <= ssf < sim.duration,
            f"sim.steady_state_from={ssf!r}: must lie in [0, sim.duration={sim.duration}) "
            "(or null: the last half of the horizon)",
        )
    _check(
        trajectory.reduction == robot.reduction,
        f"trajectory: {type(trajectory).__name__} is defined for reduction {trajectory.reduction!r} "
        f"but robot.reduction={robot.reduction!r} (use robot=vomega for circle/figure_eight)",
    )
    if robot.reduction == "y_theta":
        # after the size check: this evaluates the reference on the grid
        smin = trajectory.min_abs_sin_theta(sim.duration, sim.dt)
        _check(
            smin > sim.sin_min,
            f"trajectory: min |sin theta_d| = {smin:.3g} on [0, {sim.duration:g}] s comes within the "
            f"y_theta singularity margin sim.sin_min={sim.sin_min:g}; keep theta_d away from 0 and pi",
        )
    if sim.engine == "fast":
        from nhmr_exp.model.simulate import resolve_engine

        try:
            resolve_engine(sim, controller)
        except ValueError as exc:
            raise ConfigError(_first_line(exc)) from None
    check_settings = getattr(controller, "check_settings", None)  # the controller's own checks (memory_s, ...)
    if callable(check_settings):
        try:
            check_settings(dt=sim.dt, duration=sim.duration)
        except ValueError as exc:
            raise ConfigError(_first_line(exc)) from None
    try:
        disturbance.check(sim.dt)
    except ValueError as exc:
        raise ConfigError(_first_line(exc)) from None
    ini = resolved["initial"]
    # pairs: the schema (InitialConf) types them, the config does not tell the type checker
    initial = InitialCondition(
        offset=cast("tuple[float, float]", tuple(map(float, ini["offset"]))),
        nu0=cast("tuple[float, float]", tuple(map(float, ini["nu0"]))),
        offset_std=cast("tuple[float, float]", tuple(map(float, ini["offset_std"]))),
        x0=float(ini["x0"]),
        y0=float(ini["y0"]),
    )
    if robot.reduction == "y_theta":
        from nhmr_exp.model.simulate import initial_state

        th0 = float(initial_state(trajectory, robot.reduction, initial)[2])
        _check(
            abs(math.sin(th0)) > sim.sin_min,
            f"initial.offset={list(initial.offset)!r}: puts theta(0) = {th0:.4g} rad within the y_theta "
            f"singularity margin sim.sin_min={sim.sin_min:g}",
        )
    try:
        measurement = MeasurementNoise(
            std_v=list(resolved["measurement"]["std_v"]),
            std_nu=list(resolved["measurement"]["std_nu"]),
            encoder_cpr=int(resolved["measurement"].get("encoder_cpr", 0)),
        )
    except ValueError as exc:
        raise ConfigError(_first_line(exc)) from None
    guidance = _build_guidance(resolved, robot, trajectory)
    lg = resolved["log"]
    _check(
        _is_number(lg["decimation"]) and int(lg["decimation"]) >= 1,
        f"log.decimation={lg['decimation']!r}: must be an integer >= 1",
    )
    _check(_is_number(lg["block_s"]) and float(lg["block_s"]) > 0, f"log.block_s={lg['block_s']!r}: must be > 0 [s]")
    from nhmr_exp.recording import COMPRESSIONS, ENCODINGS

    _check(
        str(lg["encoding"]) in ENCODINGS, f"log.encoding={str(lg['encoding'])!r}: must be one of {', '.join(ENCODINGS)}"
    )
    _check(str(lg["layout"]) in LAYOUTS, f"log.layout={str(lg['layout'])!r}: must be one of {', '.join(LAYOUTS)}")
    _check(
        _is_number(lg["viz_rate_hz"]) and math.isfinite(float(lg["viz_rate_hz"])) and float(lg["viz_rate_hz"]) >= 0,
        f"log.viz_rate_hz={lg['viz_rate_hz']!r}: must be a finite number >= 0 [Hz] (0 = no 3D channels)",
    )
    _check(
        str(lg["compression"]) in COMPRESSIONS,
        f"log.compression={str(lg['compression'])!r}: must be one of {', '.join(COMPRESSIONS)}",
    )
    seed = resolved.get("seed", 0)
    _check(_is_number(seed) and int(seed) == seed and seed >= 0, f"seed={_show(seed)}: must be an integer >= 0")
    return Experiment(
        robot=robot,
        trajectory=trajectory,
        disturbance=disturbance,
        controller=controller,
        sim=sim,
        initial=initial,
        measurement=measurement,
        seed=int(seed),
        steady_state_from=ssf,
        log_mcap=bool(lg["mcap"]),
        log_decimation=int(lg["decimation"]),
        log_block_s=float(lg["block_s"]),
        log_encoding=str(lg["encoding"]),
        log_layout=str(lg["layout"]),
        log_compression=str(lg["compression"]),
        log_viz_rate_hz=float(lg["viz_rate_hz"]),
        guidance=guidance,
    )


def _build_guidance(resolved: Mapping, robot: Robot, trajectory: Trajectory):
    """The ``guidance`` group (absent: none), checked against the trajectory and the reduction."""
    from nhmr_exp.model.guidance import Guidance, NoGuidance
    from nhmr_exp.model.trajectories import PlanarTrajectory

    node = resolved.get("guidance")
    if node is None:
        return NoGuidance()
    if not isinstance(node, dict) or "_target_" not in node:
        raise ConfigError("guidance: missing `_target_` (choose an option of conf/guidance/)")
    cls = _locate("guidance", node["_target_"])
    if not (inspect.isclass(cls) and issubclass(cls, Guidance)):
        raise ConfigError(
            f"guidance._target_={node['_target_']}: must be a subclass of nhmr_exp.model.guidance.Guidance"
        )
    _check_annotated("guidance", node, cls)
    guidance = _instantiate("guidance", node)
    if guidance.active:
        _check(
            isinstance(trajectory, PlanarTrajectory),
            f"guidance._target_={node['_target_']}: needs a planar trajectory (trajectory=circle_xy, eight_xy, "
            f"lane_change or line_step), got {type(trajectory).__name__}",
        )
        _check(
            robot.reduction == "v_omega",
            f"robot.reduction={robot.reduction}: guidance {type(guidance).__name__} needs v_omega (robot=vomega)",
        )
    return guidance


# ---------------------------------------------------------------------------
# provenance and files
# ---------------------------------------------------------------------------

#: the distributions whose versions shape the numbers or the files (MCAP/metrics provenance):
#: the numerical stack, the config stack, the MCAP writer and its compressors/encoders, the report
PROVENANCE_PACKAGES = (
    "nhmr-exp",
    "numpy",
    "scipy",
    "numba",
    "llvmlite",
    "hydra-core",
    "omegaconf",
    "mcap",
    "zstandard",
    "lz4",
    "orjson",
    "pandas",
    "matplotlib",
)


@functools.lru_cache(maxsize=1)
def _provenance_cached() -> tuple[tuple[str, str], ...]:
    return tuple(_provenance().items())


def provenance() -> dict[str, str]:
    """Git commit and dirty flag of the source tree, the versions of :data:`PROVENANCE_PACKAGES`,
    platform (computed once per process: a sweep worker runs many jobs)."""
    return dict(_provenance_cached())


def _provenance() -> dict[str, str]:
    from importlib import metadata

    out: dict[str, str] = {"python": platform.python_version(), "platform": platform.platform()}
    src = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        if commit.returncode == 0:
            out["git_commit"] = commit.stdout.strip()
            dirty = subprocess.run(
                ["git", "-C", str(src), "status", "--porcelain", "--untracked-files=no"],
                capture_output=True,
                text=True,
                timeout=5,
            )
            out["git_dirty"] = "true" if dirty.stdout.strip() else "false"
        else:
            out["git_commit"], out["git_dirty"] = "unknown", "unknown"
    except (OSError, subprocess.SubprocessError):
        out["git_commit"], out["git_dirty"] = "unknown", "unknown"
    for pkg in PROVENANCE_PACKAGES:
        try:
            out[f"version.{pkg}"] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[f"version.{pkg}"] = "not installed"
    return out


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


def _write_record(path: Path, record: Mapping) -> None:
    atomic_write_text(path, json.dumps(_json_safe(dict(record)), indent=2) + "\n")


def config_hash(resolved_yaml: str) -> str:
    return hashlib.sha256(resolved_yaml.encode("utf-8")).hexdigest()[:16]


def _is_own_log(name: str) -> bool:
    """``run.mcap`` or ``run-<index>.mcap``: the logs a job writes."""
    if name == "run.mcap":
        return True
    return name.startswith("run-") and name.endswith(".mcap") and name[4:-5].isdigit()


def clear_logs(out_dir: Path) -> list[str]:
    """Remove the MCAP logs of an earlier run of this job folder (a re-run replaces all of its
    files: no stale log beside a new ``metrics.json``). Returns the names removed."""
    removed: list[str] = []
    try:
        entries = list(os.scandir(out_dir))
    except OSError:
        return removed
    for entry in entries:
        if _is_own_log(entry.name) and entry.is_file(follow_symlinks=False):
            try:
                os.unlink(entry.path)
                removed.append(entry.name)
            except FileNotFoundError:
                pass
    return removed


class _StopFlag:
    """SIGINT/SIGTERM set a flag that the loops poll at block boundaries."""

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


def _simulate(
    exp: Experiment,
    *,
    writer_path: Path | None,
    channels,
    metadata: Mapping | None,
    stop: Callable[[], bool],
    on_progress: Callable[[float], None] | None,
    into: dict,
) -> None:
    """One simulation of ``exp``: (optionally) stream its log to ``writer_path``, compute its
    metrics; fills ``into`` with ``status, reason, t_end, engine, metrics`` (and ``log_error``).
    Exceptions propagate after the log is closed."""
    from nhmr_exp.model.metrics import compute_metrics

    rng = np.random.default_rng(exp.seed)
    block_steps = max(1, int(round(exp.log_block_s / exp.sim.dt)))
    writer = None

    def on_block(sig, k0, k1):
        if writer is not None:
            writer.write_block(
                sig["time"][k0:k1], {topic: {f: sig[f][k0:k1] for f in fields} for topic, fields in channels.items()}
            )
        if on_progress is not None:
            on_progress(float(sig["time"][k1 - 1]))

    try:
        if writer_path is not None:
            from nhmr_exp.recording import RunWriter

            writer = RunWriter(
                writer_path,
                channels=channels,
                decimation=exp.log_decimation,
                profile="nhmr-exp",
                encoding=exp.log_encoding,
                compression=exp.log_compression,
                viz_rate_hz=exp.log_viz_rate_hz,
                metadata=dict(metadata or {}),
            )
        result = exp.simulate(rng=rng, on_block=on_block, block_steps=block_steps, should_stop=stop)
        t0 = time.perf_counter()
        metrics = compute_metrics(result, steady_state_from=exp.steady_state_from)
        into["wall_metrics_s"] = time.perf_counter() - t0
        reason = result.reason
        signum = getattr(stop, "signum", None)
        if signum is not None and result.status == "interrupted":
            reason = f"{signal.Signals(signum).name} received; " + reason
        into.update(
            status=result.status,
            reason=reason,
            t_end=result.t_end,
            engine=result.info.get("engine", ""),
            metrics=metrics,
        )
        if result.info.get("planar"):
            from nhmr_exp.model.metrics import planar_path

            into["path"] = planar_path(result)
    finally:
        if writer is not None:
            try:
                try:
                    writer.add_metadata(
                        "status",
                        {
                            "status": into.get("status", "failed"),
                            "reason": into.get("reason", ""),
                            "t_end": repr(into.get("t_end", 0.0)),
                            "engine": str(into.get("engine", "")),
                        },
                    )
                finally:
                    writer.close()
            except Exception as exc:  # the log is damaged, the record must still be written
                into["log_error"] = f"{type(exc).__name__}: {_first_line(exc)}"


def _log_metadata(
    resolved_yaml: str, chash: str, exp: Experiment, controller: str, overrides, params: Mapping | None = None
) -> dict:
    run = {
        "seed": str(exp.seed),
        "controller": controller,
        "controller_class": type(exp.controller).__name__,
        "reduction": exp.robot.reduction,
        "overrides": json.dumps(list(overrides)),
        # a planar reference (x_d, y_d, theta_d logged as x_ref, y_ref, theta_ref): the log's
        # Foxglove reference pose and path come from it, not from the reduced v_d
        "planar": "true" if isinstance(exp.trajectory, PlanarTrajectory) else "false",
    }
    if params is not None:
        run["batch_params"] = json.dumps(_json_safe(dict(params)))
    return {"config": {"yaml": resolved_yaml, "config_hash": chash}, "provenance": provenance(), "run": run}


def run_job(
    cfg: DictConfig,
    out_dir: Path,
    *,
    choices: Mapping[str, str] | None = None,
    overrides: Sequence[str] = (),
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Build, simulate, log. Writes ``run.mcap`` (if enabled) and ``metrics.json`` into ``out_dir``.

    With ``batch.axes`` set (more than one combination) the job runs a batch instead: see
    :func:`run_batch`. Before anything is written the logs of an earlier run in ``out_dir`` are
    removed (:func:`clear_logs`).

    Returns the metrics record (the content of ``metrics.json``).  A config
    error raises :class:`ConfigError` *after* writing a ``failed`` record.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    choices = dict(choices or {})
    resolved_yaml = OmegaConf.to_yaml(cfg, resolve=True)
    record: dict[str, Any] = {
        "status": "failed",
        "reason": "",
        "t_end": 0.0,
        "duration": float(cfg.sim.duration) if "sim" in cfg else None,
        "controller": choices.get("controller", ""),
        "reduction": None,
        "seed": int(cfg.get("seed", 0)),
        "overrides": list(overrides),
        "sweep_params": {
            o.split("=", 1)[0]: o.split("=", 1)[1]
            for o in overrides
            if "=" in o and not o.startswith(("controller=", "hydra", "+hydra", "experiment="))
        },
        "choices": choices,
        "config_hash": config_hash(resolved_yaml),
        "metrics": {},
        "wall_time_s": None,
        "mcap": None,
    }
    metrics_path = out_dir / "metrics.json"
    t_wall = time.perf_counter()
    try:
        plan = batch_plan(cfg, overrides=overrides)
        if plan is not None and len(plan.runs) > 1:
            return run_batch(cfg, plan, out_dir, record=record, progress=progress)
        job_cfg = cfg if plan is None else plan.config_of(plan.runs[0])
        exp = build(job_cfg)
    except ConfigError as exc:
        record["reason"] = str(exc)
        _write_record(metrics_path, record)
        clear_logs(out_dir)
        raise
    record["reduction"] = exp.robot.reduction
    record["seed"] = exp.seed
    # a first record: if the process is killed, the folder still says what happened
    _write_record(metrics_path, dict(record, status="running"))
    clear_logs(out_dir)
    last_report = [time.perf_counter()]

    def on_progress(t: float) -> None:
        if progress is not None and time.perf_counter() - last_report[0] > 2.0:
            last_report[0] = time.perf_counter()
            progress(f"t = {t:.1f} / {exp.sim.duration:g} s")

    # Whatever happens below, the final record is written (finally), with the status that
    # describes what happened: completed/diverged (the loop's), interrupted, or failed.
    out: dict[str, Any] = {}
    try:
        writer_path = None
        if exp.log_mcap:
            writer_path = out_dir / "run.mcap"
            record["mcap"] = "run.mcap"
        with _StopFlag() as stop:
            _simulate(
                exp,
                writer_path=writer_path,
                channels=LAYOUTS[exp.log_layout],
                metadata=_log_metadata(resolved_yaml, record["config_hash"], exp, record["controller"], overrides)
                if writer_path
                else None,
                stop=stop,
                on_progress=on_progress,
                into=out,
            )
        out.pop("wall_metrics_s", None)
        record.update(out)
    except KeyboardInterrupt:
        # a second SIGINT/SIGTERM, or one outside the simulation loop
        record.update(status="interrupted", reason="interrupted by a signal before the run could finish", metrics={})
        raise
    except Exception as exc:  # a bug or a numerical failure: record it, keep the log
        record.update(status="failed", reason=f"{type(exc).__name__}: {_first_line(exc)}", metrics={})
        raise
    finally:
        if "log_error" in out:
            record["log_error"] = out["log_error"]
        record["wall_time_s"] = time.perf_counter() - t_wall
        _write_record(metrics_path, record)
    return record


# ---------------------------------------------------------------------------
# batches: many simulations in one job (issue 13 item 2, /tmp contract "batch")
# ---------------------------------------------------------------------------

#: seconds between the rewrites of a running batch's metrics.json (with the runs so far)
CHECKPOINT_S = 5.0
#: top-level nodes a batch axis may not change: the config groups (their choice changes what is
#: composed, use a Hydra sweep) and the batch node itself
_NOT_AXES = (
    "robot",
    "trajectory",
    "disturbance",
    "gains",
    "controller",
    "sim",
    "log",
    "experiment",
    "batch",
    "hydra",
    "limits",
    "initial",
    "measurement",
)


@dataclass
class BatchPlan:
    """The simulations of a batched job.

    ``axes``: key -> values; ``runs``: one ``{key: value}`` per simulation (Cartesian product,
    the last axis varying fastest); ``affects``: top-level node -> the axes whose values change
    that node once resolved (other nodes are shared by every simulation).
    """

    cfg: DictConfig
    axes: dict[str, list]
    runs: list[dict]
    base: dict
    affects: dict[str, tuple[str, ...]]
    _nodes: dict = dataclasses.field(default_factory=dict)

    def config_of(self, params: Mapping) -> DictConfig:
        """The job's config with ``params`` applied (``OmegaConf.update`` on a copy)."""
        c = copy.deepcopy(self.cfg)
        for key, val in params.items():
            OmegaConf.update(c, key, val, merge=False)
        return c

    def key_of(self, node: str, params: Mapping) -> tuple:
        return tuple(repr(params[a]) for a in self.affects.get(node, ()))

    def resolved_of(self, params: Mapping) -> dict:
        """The resolved plain config of one simulation, each changed node resolved once per
        distinct value of the axes that change it."""
        out = dict(self.base)
        for node, axes in self.affects.items():
            key = (node, self.key_of(node, params))
            if key not in self._nodes:
                c = self.config_of({a: params[a] for a in axes})
                self._nodes[key] = resolve(c)[node]
            out[node] = self._nodes[key]
        return out


def _axis_error(key: str, msg: str) -> ConfigError:
    return ConfigError(f"batch.axes.{key}: {msg}")


def batch_plan(cfg: DictConfig, *, overrides: Sequence[str] = ()) -> BatchPlan | None:
    """Check ``batch.*`` and list the simulations; None when ``batch.axes`` is empty.

    An axis whose key the job's ``overrides`` set (``robot.h_scale=0.8`` on the command line,
    or swept by Hydra) is dropped: the value the user typed wins over the bundle's list.

    Every axis key must name an existing leaf or node of the config outside the config groups'
    choices, with a non-empty list of values; each value is applied alone to a copy of the
    config and the result built (:func:`build`), so a bad value is refused before anything runs.
    """
    batch = cfg.get("batch") if isinstance(cfg, DictConfig) else None
    if batch is None:
        return None
    threads = batch.get("threads", 0)
    if not (isinstance(threads, int) and threads >= 0):
        raise ConfigError(f"batch.threads={_show(threads)}: must be an integer >= 0 (0 = auto)")
    axes_node = batch.get("axes")
    if not axes_node:
        return None
    axes_raw = OmegaConf.to_container(axes_node, resolve=True) if isinstance(axes_node, DictConfig) else axes_node
    if not isinstance(axes_raw, dict):
        raise ConfigError(f"batch.axes={_show(axes_raw)}: must map config keys to lists of values")

    def flatten(node, prefix=""):  # `batch.axes.robot.h_scale=[..]` from the command line nests
        for k, v in node.items():
            if isinstance(v, dict) and v:
                yield from flatten(v, f"{prefix}{k}.")
            else:
                yield f"{prefix}{k}", v

    typed = {o.split("=", 1)[0].lstrip("+~") for o in overrides if "=" in o}
    axes: dict[str, list] = {}
    for key, values in flatten(axes_raw):
        key = str(key)
        if key in typed:
            continue
        if key in _NOT_AXES or key.split(".")[0] in ("batch", "hydra"):
            raise _axis_error(key, "cannot be a batch axis (a config group or the batch itself; sweep it with Hydra)")
        if OmegaConf.select(cfg, key, default=_ABSENT) is _ABSENT:
            raise _axis_error(key, "no such key in the config (batch axes change existing keys)")
        if not isinstance(values, list) or not values:
            raise _axis_error(key, f"{_show(values)} must be a non-empty list of values, e.g. [0,1,2]")
        axes[key] = values
    if not axes:
        return None
    runs = [dict(zip(axes, combo)) for combo in itertools.product(*axes.values())]
    base = resolve(cfg)
    affects: dict[str, list[str]] = {}
    for key, values in axes.items():
        for val in values:
            c = copy.deepcopy(cfg)
            try:
                OmegaConf.update(c, key, val, merge=False)
            except Exception as exc:
                raise _axis_error(key, f"value {_show(val)}: {_first_line(exc)}") from None
            try:
                res = resolve(c)
                check_config(res)
                for node in res:
                    if res[node] != base.get(node) and key not in affects.setdefault(node, []):
                        affects[node].append(key)
                    if node in GROUPS and res[node] != base.get(node):
                        _instantiate(node, res[node])  # the constructors validate the value
            except ConfigError as exc:
                raise _axis_error(key, f"value {_show(val)}: {exc}") from None
    return BatchPlan(
        cfg=cfg,
        axes=axes,
        runs=runs,
        base=base,
        affects={n: tuple(a for a in axes if a in keys) for n, keys in affects.items() if keys},
    )


def batch_threads(requested: int, n_sims: int) -> int:
    """Simulations at once: ``requested`` if > 0, else the CPUs this process may use divided
    by the parallel launcher's ``n_jobs`` (when Hydra runs several jobs at once); at least 1,
    at most ``n_sims``."""
    if requested > 0:
        return max(1, min(requested, n_sims))
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        cpus = os.cpu_count() or 1
    share = 1
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        if HydraConfig.initialized():
            hc = HydraConfig.get()
            # HydraConfig.get() is the config node, typed by its schema (HydraConf)
            n_jobs = OmegaConf.select(cast(DictConfig, hc), "launcher.n_jobs", default=None)
            if hc.mode == RunMode.MULTIRUN and isinstance(n_jobs, int) and n_jobs != 0:
                share = cpus if n_jobs < 0 else n_jobs  # joblib: -1 = every CPU
    except Exception:  # pragma: no cover - no Hydra context
        share = 1
    return max(1, min(n_sims, cpus // max(1, share)))


def run_batch(
    cfg: DictConfig, plan: BatchPlan, out_dir: Path, *, record: dict, progress: Callable[[str], None] | None = None
) -> dict:
    """Run the simulations of ``plan`` on a thread pool and write the batch's ``metrics.json``.

    Each simulation's config is the job's config with its axis values applied; each distinct
    group node is instantiated once and every simulation gets a deep copy of it (the classes are
    deterministic keyword-only constructors, so this equals building it anew). The record has
    ``batch`` and ``runs`` (see the batch contract); ``metrics.json`` is written when the batch
    starts (``running``), every :data:`CHECKPOINT_S` seconds with the runs so far, and at the
    end. SIGINT/SIGTERM stop the batch: finished simulations are kept, the job is
    ``interrupted``. With ``log.mcap`` each simulation logs to ``run-<index>.mcap``.
    """
    t_wall = time.perf_counter()
    metrics_path = out_dir / "metrics.json"
    n = len(plan.runs)
    threads = batch_threads(int(cfg.batch.threads), n)
    prototypes: dict[tuple, Any] = {}
    lock = threading.Lock()

    def objects_for(params, resolved) -> dict:
        out = {}
        for g in GROUPS:
            key = (g, plan.key_of(g, params))
            with lock:
                proto = prototypes.get(key)
            if proto is None:
                proto = _instantiate(g, resolved[g])
                with lock:
                    prototypes.setdefault(key, proto)
            out[g] = copy.deepcopy(proto)
        return out

    first_resolved = plan.resolved_of(plan.runs[0])
    first = build(first_resolved, objects=objects_for(plan.runs[0], first_resolved), concurrent=threads, n_sims=n)
    record.update(
        reduction=first.robot.reduction,
        metrics={},
        batch={"axes": plan.axes, "n": n, "threads": threads, "counts": {}},
        runs=[],
    )
    record.pop("t_end", None)
    _write_record(metrics_path, dict(record, status="running"))
    clear_logs(out_dir)
    runs: dict[int, dict] = {}
    mcap = first.log_mcap

    def one(index: int, params: dict, stop) -> dict | None:
        if stop():
            return None
        run: dict[str, Any] = {
            "index": index,
            "params": params,
            "seed": None,
            "status": "failed",
            "reason": "",
            "t_end": 0.0,
            "metrics": {},
        }
        t0 = time.perf_counter()
        try:
            with lock:
                resolved = plan.resolved_of(params)
            exp = build(resolved, objects=objects_for(params, resolved), concurrent=threads, n_sims=n)
            run["seed"] = exp.seed
            t1 = time.perf_counter()
            writer_path = metadata = None
            if exp.log_mcap:
                writer_path = out_dir / f"run-{index}.mcap"
                run["mcap"] = writer_path.name
                metadata = _log_metadata(
                    OmegaConf.to_yaml(OmegaConf.create(resolved)),
                    record["config_hash"],
                    exp,
                    record["controller"],
                    record["overrides"],
                    params,
                )
            out: dict[str, Any] = {}
            try:
                _simulate(
                    exp,
                    writer_path=writer_path,
                    channels=LAYOUTS[exp.log_layout],
                    metadata=metadata,
                    stop=stop,
                    on_progress=None,
                    into=out,
                )
            finally:
                run.update(out)
            t_metrics = run.pop("wall_metrics_s", 0.0)
            run["wall_s"] = {"build": t1 - t0, "simulate": time.perf_counter() - t1 - t_metrics, "metrics": t_metrics}
        except ConfigError as exc:
            run.update(status="failed", reason=str(exc), metrics={})
        except Exception as exc:  # a bug or a numerical failure of this simulation: keep the others
            run.update(status="failed", reason=f"{type(exc).__name__}: {_first_line(exc)}", metrics={})
        if run["seed"] is None:
            run["seed"] = params.get("seed", record["seed"])
        return run

    def summarise(final: bool, interrupted: bool) -> None:
        done = [runs[i] for i in sorted(runs)]
        counts: dict[str, int] = {}
        for r in done:
            counts[r["status"]] = counts.get(r["status"], 0) + 1
        failed = [r for r in done if r["status"] == "failed"]
        record["runs"] = done
        record["batch"]["counts"] = {s: counts[s] for s in STATUSES if s in counts}
        record["wall_time_s"] = time.perf_counter() - t_wall
        if not final:
            record["status"], record["reason"] = "running", f"{len(done)} of {n} simulations done"
        elif interrupted or "interrupted" in counts:
            record["status"] = "interrupted"
            record["reason"] = f"stopped by a signal: {len(done)} of {n} simulations ran"
            if signum[0] is not None:
                record["reason"] = f"{signal.Signals(signum[0]).name} received; " + record["reason"]
        elif failed:
            record["status"] = "failed"
            record["reason"] = f"{len(failed)} of {n} simulations failed: {failed[0]['reason']}"
        elif len(done) < n:  # pragma: no cover - every run returns a record unless stopped
            record["status"], record["reason"] = "failed", f"only {len(done)} of {n} simulations ran"
        else:
            record["status"], record["reason"] = "completed", ""
        if mcap:
            record["mcap"] = None  # one log per simulation: runs[*].mcap
        _write_record(metrics_path, record)

    signum = [None]
    interrupted = False
    last_write = last_report = time.perf_counter()
    try:
        with _StopFlag() as stop, ThreadPoolExecutor(max_workers=threads, thread_name_prefix="nhmr-sim") as pool:
            pending = {pool.submit(one, i, p, stop) for i, p in enumerate(plan.runs)}
            try:
                while pending:
                    done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                    for fut in done:
                        run = fut.result()
                        if run is not None:
                            runs[run["index"]] = run
                    now = time.perf_counter()
                    if stop():
                        signum[0] = stop.signum
                        interrupted = True
                    if now - last_write > CHECKPOINT_S:
                        last_write = now
                        summarise(final=False, interrupted=False)
                    if progress is not None and now - last_report > 2.0:
                        last_report = now
                        progress(f"{len(runs)}/{n} simulations done")
            except KeyboardInterrupt:  # a second signal: cancel what has not started, wait for the rest
                interrupted = True
                stop.signum = stop.signum or signal.SIGINT
                signum[0] = stop.signum
                for fut in pending:
                    fut.cancel()
                raise
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
                for fut in pending:
                    if fut.done() and not fut.cancelled() and fut.exception() is None:
                        if (res := fut.result()) is not None:
                            runs[res["index"]] = res
    finally:
        summarise(final=True, interrupted=interrupted)
    return record


def completed_record(out_dir: Path, cfg: DictConfig) -> dict | None:
    """The job's metrics record if it already completed with the same resolved config (resume);
    a batch counts as completed when every one of its simulations ran."""
    path = Path(out_dir) / "metrics.json"
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if rec.get("status") != "completed":
        return None
    if "batch" in rec:
        if len(rec.get("runs") or []) != rec["batch"].get("n"):
            return None
    elif not rec.get("metrics"):
        return None
    if rec.get("config_hash") != config_hash(OmegaConf.to_yaml(cfg, resolve=True)):
        return None
    return rec


def objective(record: Mapping, *, energy_weight: float | None = None) -> float:
    """Scalar returned to Hydra sweepers (minimised).

    For one simulation with status ``completed``::

        J = L2[eta1] + L2[eta2] + w * E,   E = int_0^tf ||tau(t)||^2 dt

    with the L2 norms of eq. (29) [m, rad] and the control energy ``metrics.energy``
    [N^2 m^2 s] (``model.metrics.compute_metrics``); ``inf`` unless the run completed. For a
    batch: the mean of ``J`` over its simulations (``inf`` unless every one completed).

    Parameters
    ----------
    record : Mapping
        A job's metrics record (the content of its ``metrics.json``).
    energy_weight : float, optional
        ``w`` >= 0 [cost per N^2 m^2 s]. ``None`` (default): the job's own
        ``objective.energy_weight=<w>`` override, as kept in ``record["overrides"]``, else 0, so
        the default objective is ``L2[eta1] + L2[eta2]`` and a report recomputes the cost a
        sweeper was given from the job folder alone.

    Returns
    -------
    float
        ``J`` (``inf`` for a run or batch that did not complete).
    """
    key = "objective.energy_weight"
    if energy_weight is None:  # the last `objective.energy_weight=<w>` the job was given, else 0
        energy_weight = 0.0
        for o in record.get("overrides") or ():
            k, sep, val = str(o).partition("=")
            if sep and k.lstrip("+") == key:
                energy_weight = float(val)
    w = float(energy_weight)
    if not (math.isfinite(w) and w >= 0.0):
        raise ValueError(f"{key}={w!r}: must be a finite number >= 0")
    if record.get("status") == "completed" and record.get("runs"):
        vals = [objective(r, energy_weight=w) for r in record["runs"]]
        return float(sum(vals) / len(vals))
    m = record.get("metrics") or {}
    if record.get("status") != "completed" or "l2.eta1" not in m:
        return float("inf")
    cost = float(m["l2.eta1"] + m["l2.eta2"])
    if w > 0.0:
        cost += w * float(m.get("energy", float("nan")))
    return cost if not math.isnan(cost) else float("inf")
