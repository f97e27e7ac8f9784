"""Typed schema of the root config (Hydra ConfigStore).

The groups whose options name a class by ``_target_`` (robot, trajectory,
disturbance, controller) are validated by the classes' keyword-only
constructors; ``sim``, ``log``, ``initial`` and ``measurement`` are typed
here, so a misspelt key or a wrong type fails when the config is composed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, List

from hydra.core.config_store import ConfigStore


def _sim_conf():
    """``sim.*``: every field of :class:`nhmr_exp.model.simulate.SimSettings` (one source of truth
    for names, types and defaults) plus ``steady_state_from`` for the metrics."""
    import typing

    from nhmr_exp.model.simulate import SimSettings

    hints = typing.get_type_hints(SimSettings)
    spec = [(f.name, hints[f.name], field(default=f.default)) for f in dataclasses.fields(SimSettings)]
    spec.append(("steady_state_from", float, field(default=10.0)))
    cls = dataclasses.make_dataclass("SimConf", spec)
    cls.__module__, cls.__qualname__ = __name__, "SimConf"  # picklable (configs cross processes)
    return cls


SimConf = _sim_conf()


@dataclass
class LogConf:
    mcap: bool = True
    decimation: int = 1
    block_s: float = 1.0
    encoding: str = "json"
    layout: str = "families"
    compression: str = "zstd"


@dataclass
class InitialConf:
    offset: List[float] = field(default_factory=lambda: [0.05, 0.05])
    nu0: List[float] = field(default_factory=lambda: [0.0, 0.0])
    offset_std: List[float] = field(default_factory=lambda: [0.0, 0.0])
    x0: float = 0.0
    y0: float = 0.0


@dataclass
class MeasurementConf:
    std_v: List[float] = field(default_factory=lambda: [0.0, 0.0])
    std_nu: List[float] = field(default_factory=lambda: [0.0, 0.0])


@dataclass
class Config:
    robot: Any = None
    trajectory: Any = None
    disturbance: Any = None
    gains: Any = None
    controller: Any = None
    sim: SimConf = field(default_factory=SimConf)
    log: LogConf = field(default_factory=LogConf)
    initial: InitialConf = field(default_factory=InitialConf)
    measurement: MeasurementConf = field(default_factory=MeasurementConf)
    seed: int = 0


def register() -> None:
    """Store the schema as the config ``schema`` (idempotent)."""
    ConfigStore.instance().store(name="schema", node=Config)
