"""Anomaly injectors: the one design every task world uses for what goes wrong in an episode.

An anomaly is two classes: a frozen configuration dataclass (what a scenario's ``anomaly:``
section holds; its ``type`` field names it) and an :class:`Injector` (what it does to the world
and when the episode counts as anomalous). A world declares the pairs it accepts when it is
registered (:func:`robots.registry.register_world`), so a scenario naming another task's
anomaly is rejected when it is loaded.

The world builds its injector with :func:`make_injector` from the episode's generator, at a
fixed point of its scene set-up (the draw order is what makes an episode reproducible), and
calls it in the order of :mod:`robots.task_world`:

1. :meth:`Injector.setup` once the scene exists;
2. :meth:`Injector.after_physics_step` after every physics step;
3. :meth:`Injector.on_tick` every monitor tick, before the monitor runs;
4. :meth:`Injector.ground_truth` whenever the world is asked whether the episode is anomalous;
5. :meth:`Injector.on_reperceive` when the supervisor locates an object again before a retry.

What an anomaly means on a retry is part of its definition, in each injector's docstring: a
perception error is corrected by looking again, a hand's push is over, a defect stays.

Each injector's docstring defines its ground truth, from simulator state only; the evaluation
depends on it. Worlds add the hooks their anomalies need (e.g. a pour target's offset) in a
world-specific subclass of :class:`Injector`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np


class Injector:
    """No effect, never anomalous: the nominal episode."""

    def setup(self, world: Any) -> None:
        """Once, after the scene is built."""

    def after_physics_step(self, world: Any, t: float) -> None:
        """After every physics step, with the sim time (s)."""

    def on_tick(self, world: Any, skill: str, progress: float) -> None:
        """Every monitor tick, before the monitor runs: timed anomalies start here."""

    def ground_truth(self, world: Any) -> bool:
        """True while the episode is anomalous by this injector's definition."""
        return False

    def on_reperceive(self, world: Any, name: str) -> None:
        """The robot looks at object ``name`` again before a retry (the ``recover`` policy):
        an anomaly that is a perception error is corrected here; one of the world (a moved
        object, a defect) stays as it is. Default: nothing to correct."""


def anomaly_name(config_cls: type) -> str:
    """The ``type:`` name of an anomaly configuration dataclass (its ``type`` field's default)."""
    for f in dataclasses.fields(config_cls):
        if f.name == "type" and isinstance(f.default, str):
            return f.default
    raise TypeError(f"{config_cls.__name__} needs a field `type` whose default is its name")


def make_injector(
    injectors: Mapping[type, type],
    config: object | None,
    rng: np.random.Generator,
    world: str,
    nominal: type = Injector,
) -> Injector:
    """The injector for ``config`` (``nominal()`` for None), sampling its parameters from ``rng``.

    Raises:
        ValueError: ``config`` is not one of ``injectors`` (the message lists the valid types).
    """
    if config is None:
        return nominal()
    try:
        cls = injectors[type(config)]
    except KeyError:
        names = ", ".join(sorted(anomaly_name(c) for c in injectors))
        raise ValueError(
            f"the {world} world cannot inject {getattr(config, 'type', type(config).__name__)!r}; "
            f"valid: {names}"
        ) from None
    return cls(config, rng)
