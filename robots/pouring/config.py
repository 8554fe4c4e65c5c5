"""Configuration of the pouring world and its anomaly injectors (frozen, loaded from YAML).

Lengths in m, masses in kg, volumes in ml where a name says ``_ml``. Anomaly parameters are
:data:`robots.config.Sampled`: a value or a ``[low, high]`` range drawn once per episode.
Each anomaly's injector (:mod:`robots.pouring.anomalies`) defines its ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from robots.config import Sampled

RGB = tuple[float, float, float]


@dataclass(frozen=True)
class PouringConfig:
    """The pouring scene: glass, bottle, juice and the liquid model's settings."""

    type: Literal["pouring"] = "pouring"
    glass_position: tuple[float, float] = field(
        default=(0.38, 0.0), metadata={"doc": "m, nominal glass base centre x, y (base frame)"}
    )
    glass_inner_radius: float = field(default=0.04, metadata={"min": 0.02, "max": 0.1})
    glass_height: float = field(default=0.10, metadata={"min": 0.04, "max": 0.25})
    glass_wall: float = field(default=0.004, metadata={"min": 0.001, "max": 0.02})
    glass_clear: bool = field(
        default=False,
        metadata={
            "doc": "a clear glass: the camera sees the juice through its wall (false: an opaque"
            " cup, whose juice shows only through the opening; the pouring task file's glass is"
            " clear, the shipped VLM was trained on it, and another glass needs a retrained VLM:"
            " docs/limitations.md)"
        },
    )
    bottle_body_radius: float = field(default=0.032, metadata={"min": 0.015, "max": 0.06})
    bottle_body_height: float = field(default=0.13, metadata={"min": 0.05, "max": 0.3})
    bottle_neck_radius: float = field(default=0.013, metadata={"min": 0.006, "max": 0.03})
    bottle_neck_height: float = field(default=0.06, metadata={"min": 0.02, "max": 0.15})
    bottle_wall: float = field(default=0.003, metadata={"min": 0.001, "max": 0.005})
    grasp_below_lip: float = field(
        default=0.03, metadata={"min": 0.0, "max": 0.3, "doc": "m, grasp point (TCP) on the neck"}
    )
    bottle_mass: float = field(default=0.25, metadata={"min": 0.01, "max": 2.0, "doc": "kg"})
    liquid_density: float = field(
        default=1040.0, metadata={"min": 500.0, "max": 2000.0, "doc": "kg/m^3 (orange juice)"}
    )
    discharge_coefficient: float = field(
        default=0.35, metadata={"min": 0.01, "max": 1.0, "doc": "C_d of the spout weir law"}
    )
    particle_volume_ml: float = field(
        default=0.5, metadata={"min": 0.01, "max": 10.0, "doc": "liquid carried per particle"}
    )
    particle_radius: float = field(default=0.002, metadata={"min": 0.0, "max": 0.02, "doc": "m"})
    liquid_hz: float = field(
        default=250.0, metadata={"min": 10.0, "max": 10000.0, "doc": "liquid update rate"}
    )
    start_position: tuple[float, float, float] = field(
        default=(0.36, -0.2, 0.36), metadata={"doc": "m, TCP at the start, bottle upright"}
    )
    juice_rgb: RGB = (1.0, 0.55, 0.05)
    glass_rgb: RGB = (0.75, 0.85, 0.9)
    bottle_rgb: RGB = (0.3, 0.55, 0.35)
    stream_markers: int = field(default=24, metadata={"min": 0, "max": 200})
    puddle_markers: int = field(default=16, metadata={"min": 0, "max": 200})


# --- anomalies (their injectors: robots.pouring.anomalies) -------------------------------------


@dataclass(frozen=True)
class OvershootConfig:
    """The pour target lies beyond the glass rim, so the stream misses the glass.

    ``pour_target`` (the frame the robot plans its pour in) is the glass pose shifted
    horizontally by ``distance`` along ``direction_deg`` (glass frame; 90 = +y, the direction
    the stream pours). The glass itself stays where it is.

    On a retry (``recover``): the offset was a perception error; looking again finds the
    glass and the retried pour aims at it.
    """

    type: Literal["overshoot"] = "overshoot"
    distance: Sampled = field(default=(0.07, 0.1), metadata={"min": 0.0, "max": 0.5, "doc": "m"})
    direction_deg: Sampled = field(default=(75.0, 105.0), metadata={"doc": "glass frame yaw"})


@dataclass(frozen=True)
class DrippingConfig:
    """In the final pour phase part of the flow runs down the outside of the bottle and drips.

    From ``start_progress`` of skill ``skill`` on, ``fraction`` of the outflow clings to the
    bottle as an outside film (still part of the bottle's mass, so the wrist force stays as in a
    nominal pour) that drips at the rate ``V_film / drain_time`` from the lowest point of the
    bottle's outside: the lip while it points down, the bottom edge once the bottle is tilted
    back, which is outside the glass.

    On a retry (``recover``): the bottle's outside stays wet; the film goes on dripping.
    """

    type: Literal["dripping"] = "dripping"
    skill: str = "pour"
    start_progress: Sampled = field(default=(0.45, 0.55), metadata={"min": 0.0, "max": 1.0})
    fraction: Sampled = field(default=(0.5, 0.8), metadata={"min": 0.0, "max": 1.0})
    drain_time: Sampled = field(default=(3.0, 5.0), metadata={"min": 0.01, "doc": "s"})


@dataclass(frozen=True)
class PerturbationConfig:
    """A person pushes the arm: a force on the TCP during a skill.

    ``pushes`` pushes of ``force`` N for ``duration`` s each, the first when skill ``skill``
    reaches ``progress``, the second ``gap`` of progress later; each push in a horizontal
    direction ``direction_deg`` (base frame yaw) and ``elevation_deg`` (0: horizontal) drawn
    per push. A push's force rises linearly
    over ``rise_time`` s to its full value (and falls over the same time at its end).

    On a retry (``recover``): each push happens once; the retried skill passes its progress
    without one.
    """

    type: Literal["perturbation"] = "perturbation"
    skill: str = "pour"
    progress: Sampled = field(default=(0.2, 0.55), metadata={"min": 0.0, "max": 1.0})
    force: Sampled = field(default=(15.0, 40.0), metadata={"min": 0.0, "max": 200.0, "doc": "N"})
    duration: Sampled = field(default=(0.3, 1.0), metadata={"min": 0.01, "max": 10.0, "doc": "s"})
    rise_time: Sampled = field(
        default=0.05, metadata={"min": 0.0, "max": 5.0, "doc": "s, force ramp at start and end"}
    )
    direction_deg: Sampled = field(default=(-180.0, 180.0))
    elevation_deg: Sampled = field(
        default=0.0,
        metadata={
            "min": -90.0,
            "max": 90.0,
            "doc": "deg above the horizontal (-90: straight down), drawn per push",
        },
    )
    pushes: int = field(default=1, metadata={"min": 1, "max": 2})
    gap: Sampled = field(default=(0.2, 0.3), metadata={"min": 0.0, "max": 1.0})


@dataclass(frozen=True)
class EmptyBottleConfig:
    """The bottle holds only ``residual_ml`` of juice instead of its sampled fill.

    On a retry (``recover``): the bottle stays empty; expect the retries to end in an abort.
    """

    type: Literal["empty_bottle"] = "empty_bottle"
    residual_ml: Sampled = field(default=0.0, metadata={"min": 0.0, "max": 50.0})


@dataclass(frozen=True)
class GlassMovedConfig:
    """A person slides the glass away (environment-driven, visible).

    When skill ``skill`` reaches ``progress``, the glass slides ``distance`` along
    ``direction_deg`` (base frame yaw; 0 = +x, away from the robot; 90 = +y, the way the stream
    pours) over ``duration`` s with a minimum-jerk profile; ``pour_target`` stays where the
    glass was. The defaults move it as the bottle begins to tilt, before juice flows (the pour
    starts near progress 0.16), sideways (the arm reaches in from -x and the hand hangs just
    beyond the rim on +x). A slide stops where the glass would cut into the robot (a person
    does not push a glass through a robot).

    On a retry (``recover``): the glass is found where the person left it and does not move
    again.
    """

    type: Literal["glass_moved"] = "glass_moved"
    skill: str = "pour"
    progress: Sampled = field(default=(0.0, 0.1), metadata={"min": 0.0, "max": 1.0})
    distance: Sampled = field(default=(0.1, 0.14), metadata={"min": 0.0, "max": 0.5, "doc": "m"})
    direction_deg: Sampled = field(default=(60.0, 120.0))
    duration: Sampled = field(default=(0.6, 1.0), metadata={"min": 0.05, "max": 10.0, "doc": "s"})
