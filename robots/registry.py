"""Registries: a ``type:`` key in YAML picks the class through these dicts.

* :data:`WORLD_CONFIGS` / :data:`WORLDS`: task world configuration dataclass / world class.
* :data:`ANOMALIES`: anomaly injector configuration dataclass (its ``type`` field names it);
  the world that owns an anomaly builds its injector.

A new world or anomaly is a new class plus a ``register_*`` call.
"""

from __future__ import annotations

from typing import Any

WORLD_CONFIGS: dict[str, type] = {}
WORLDS: dict[str, type] = {}
ANOMALIES: dict[str, type] = {}


def register_world(name: str, config_cls: type, world_cls: type) -> None:
    if name in WORLDS:
        raise ValueError(f"world type {name!r} is registered twice")
    WORLD_CONFIGS[name] = config_cls
    WORLDS[name] = world_cls


def register_anomaly(name: str):
    """Class decorator registering an anomaly configuration dataclass under ``name``."""

    def decorate(cls: type) -> type:
        if name in ANOMALIES:
            raise ValueError(f"anomaly type {name!r} is registered twice")
        ANOMALIES[name] = cls
        return cls

    return decorate


def lookup(registry: dict[str, Any], name: str, kind: str) -> Any:
    try:
        return registry[name]
    except KeyError:
        valid = ", ".join(sorted(registry)) or "(none registered)"
        raise ValueError(f"unknown {kind} {name!r}; valid: {valid}") from None
