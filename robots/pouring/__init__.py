"""The pouring world: a Panda pours juice from a bottle into a glass (liquid model, anomalies).

Importing this package registers world type ``pouring`` and the anomaly types ``overshoot``,
``dripping``, ``perturbation``, ``empty_bottle`` and ``glass_moved``.
"""

from robots.pouring.config import (
    Dripping,
    EmptyBottle,
    GlassMoved,
    Overshoot,
    Perturbation,
    PouringConfig,
)
from robots.pouring.liquid import BottleGeometry, BottleLiquid, GlassGeometry, Particles
from robots.pouring.world import PouringWorld
from robots.registry import register_world

from robots.anomaly import Injector  # noqa: E402  (temporary: the world still branches itself)

register_world(
    "pouring",
    PouringConfig,
    PouringWorld,
    {cls: Injector for cls in (Overshoot, Dripping, Perturbation, EmptyBottle, GlassMoved)},
)

__all__ = [
    "BottleGeometry",
    "BottleLiquid",
    "Dripping",
    "EmptyBottle",
    "GlassGeometry",
    "GlassMoved",
    "Overshoot",
    "Particles",
    "Perturbation",
    "PouringConfig",
    "PouringWorld",
]
