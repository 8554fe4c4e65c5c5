"""The registry of task worlds: a ``type:`` key in a task file picks one, with its anomalies.

Each world package registers itself on import (:mod:`robots.worlds` imports them all) with
:func:`register_world`: its configuration dataclass (the task file's ``world:`` section), its
:class:`robots.task_world.TaskWorld` subclass and the anomalies it can inject, as a mapping from
anomaly configuration dataclass to :class:`robots.anomaly.Injector` class. Anomalies belong to
their world: a pouring scenario cannot name ``box_missed``.

A new world is a package with those classes and one ``register_world`` call.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from robots.anomaly import anomaly_name


@dataclass(frozen=True)
class WorldType:
    """A registered task world and the anomalies it accepts."""

    name: str
    config: type
    world: type
    injectors: Mapping[type, type]  # anomaly configuration dataclass -> Injector class

    @property
    def anomalies(self) -> dict[str, type]:
        """Anomaly ``type:`` name -> configuration dataclass."""
        return {anomaly_name(cfg): cfg for cfg in self.injectors}


WORLD_TYPES: dict[str, WorldType] = {}
# World ``type:`` name -> configuration dataclass: the task file's ``world:`` section choices.
WORLD_CONFIGS: dict[str, type] = {}


def register_world(
    name: str, config_cls: type, world_cls: type, injectors: Mapping[type, type]
) -> WorldType:
    """Register world type ``name``; its anomaly names must be unique within it."""
    if name in WORLD_TYPES:
        raise ValueError(f"world type {name!r} is registered twice")
    entry = WorldType(name, config_cls, world_cls, dict(injectors))
    if len(entry.anomalies) != len(injectors):
        raise ValueError(f"world type {name!r}: two anomalies share a type name")
    WORLD_TYPES[name] = entry
    WORLD_CONFIGS[name] = config_cls
    return entry


def world_type(name: str) -> WorldType:
    """The registered world ``name`` (ValueError naming the registered ones)."""
    try:
        return WORLD_TYPES[name]
    except KeyError:
        valid = ", ".join(sorted(WORLD_TYPES)) or "(none registered)"
        raise ValueError(f"unknown world type {name!r}; valid: {valid}") from None
