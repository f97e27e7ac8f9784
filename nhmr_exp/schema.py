"""Typed schema of the root config (Hydra ConfigStore).

The groups whose options name a class by ``_target_`` (robot, trajectory,
disturbance, controller) are validated by the classes' keyword-only
constructors; ``sim``, ``log``, ``initial`` and ``measurement`` are typed
here, so a misspelt key or a wrong type fails when the config is composed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, List, Optional

from hydra.core.config_store import ConfigStore


@dataclass
class SimConf:
    dt: float = 1.0e-3
    duration: float = 20.0
    integrator: str = "rk4"
    substeps: int = 1
    rtol: float = 1.0e-9
    atol: float = 1.0e-12
    tau_max: float = 1.0e6
    sin_min: float = 0.05
    state_max: float = 1.0e6
    steady_state_from: float = 10.0
    engine: str = "auto"


@dataclass
class LogConf:
    mcap: bool = True
    decimation: int = 1
    block_s: float = 1.0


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
