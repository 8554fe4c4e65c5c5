"""The pouring world: a Panda pours juice from a bottle into a glass (liquid model, anomalies).

Importing this package registers world type ``pouring`` and the anomaly types ``overshoot``,
``dripping``, ``perturbation``, ``empty_bottle`` and ``glass_moved`` (ground truth in
:mod:`robots.pouring.anomalies`).
"""

from robots.pouring.anomalies import INJECTORS
from robots.pouring.config import (
    DrippingConfig,
    EmptyBottleConfig,
    GlassMovedConfig,
    OvershootConfig,
    PerturbationConfig,
    PouringConfig,
)
from robots.pouring.liquid import BottleGeometry, BottleLiquid, GlassGeometry, Particles
from robots.pouring.world import PouringWorld
from robots.registry import register_world

register_world("pouring", PouringConfig, PouringWorld, INJECTORS)

__all__ = [
    "BottleGeometry",
    "BottleLiquid",
    "DrippingConfig",
    "EmptyBottleConfig",
    "GlassGeometry",
    "GlassMovedConfig",
    "OvershootConfig",
    "Particles",
    "PerturbationConfig",
    "PouringConfig",
    "PouringWorld",
]
