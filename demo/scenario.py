"""The scenario file: every section a frozen dataclass, loaded strictly from YAML.

Sections defined so far: ``world``, ``rates``, ``robot``, ``controller``, ``sensors``,
``camera``; later layers add ``task``, ``anomaly``, ``monitor`` and ``supervisor``. Every field
is documented in ``scenarios/README.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from demo.config import load
from robots.config import (
    CameraConfig,
    ControllerConfig,
    RatesConfig,
    RobotConfig,
    SensorsConfig,
    WorldConfig,
)


@dataclass(frozen=True)
class Scenario:
    """One runnable scenario: the simulated setup, how many episodes, and the seed."""

    name: str = field(default="scenario", metadata={"doc": "shown in tables and logs"})
    episodes: int = field(default=1, metadata={"min": 1, "max": 100000})
    seed: int = field(default=0, metadata={"min": 0})
    world: WorldConfig = field(default_factory=WorldConfig)
    rates: RatesConfig = field(default_factory=RatesConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    camera: CameraConfig | None = None


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario YAML file (raises :class:`demo.config.ConfigError`)."""
    return load(Scenario, path)
