"""Configuration of the box-grasping world and its anomaly injectors (frozen dataclasses).

Units are SI (m, N, s, kg); angles in deg where a name says ``_deg``. Anomaly parameters are
:data:`robots.config.Sampled`: a value or a ``[low, high]`` range drawn once per episode with the
episode's generator.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from robots.config import Sampled


@dataclass(frozen=True)
class BoxGraspingConfig:
    """The box, the gripper's springs, the lock and the harm threshold.

    Box frame ``B`` (object names ``box`` and ``box_target``): origin at the centre of the box's
    main body, axes aligned with it; its side wall with the lip faces the robot (``-x_B``).
    """

    type: Literal["box_grasping"] = "box_grasping"
    box_position: tuple[float, float] = field(
        default=(0.58, 0.0), metadata={"doc": "m, nominal x, y of the box centre in the base frame"}
    )
    box_size: tuple[float, float, float] = field(
        default=(0.16, 0.24, 0.14), metadata={"min": 0.02, "doc": "m, full x, y, z of the body"}
    )
    box_mass: float = field(default=2.0, metadata={"min": 0.0, "exclusive_min": True, "doc": "kg"})
    lip_depth: float = field(
        default=0.02, metadata={"min": 0.005, "doc": "m, how far the rim sticks out of the wall"}
    )
    lip_thickness: float = field(default=0.012, metadata={"min": 0.002, "doc": "m"})
    lip_width: float = field(default=0.15, metadata={"min": 0.06, "doc": "m, along y_B"})
    spring_stiffness: float = field(
        default=250.0, metadata={"min": 0.0, "exclusive_min": True, "doc": "N/m per slide"}
    )
    spring_damping: float = field(default=5.0, metadata={"min": 0.0, "doc": "N s/m per slide"})
    spring_preload: float = field(
        default=1.25, metadata={"min": 0.0, "doc": "N per slide at the extended stop"}
    )
    gripper_friction: float = field(default=0.5, metadata={"min": 0.0, "max": 5.0})
    lock_angle_deg: float = field(
        default=2.0, metadata={"min": 0.1, "max": 45.0, "doc": "max tilt from vertical to latch"}
    )
    lock_min_compression: float = field(
        default=0.008, metadata={"min": 0.0, "doc": "m, both slides tensioned at least this"}
    )
    damage_force: float = field(
        default=150.0,
        metadata={
            "min": 0.0,
            "exclusive_min": True,
            "doc": "N, sustained contact force that damages (mean over damage_window)",
        },
    )
    damage_window: float = field(
        default=0.01,
        metadata={
            "min": 0.0,
            "doc": "s, the contact force is averaged over this window before it is compared "
            "with damage_force; 0 compares single physics steps",
        },
    )
    held_lift: float = field(
        default=0.01, metadata={"min": 0.0, "doc": "m the box must be lifted to count as held"}
    )


@dataclass(frozen=True)
class BoxMissedConfig:
    """The box stands away from where the robot plans (``box_target``); offsets in ``B``, m.

    On a retry (``recover``): the offset was a perception error; looking again finds the box
    and the retried grasp aims at it.
    """

    type: Literal["box_missed"] = "box_missed"
    offset_x: Sampled = field(default=(0.04, 0.07), metadata={"doc": "m, away from the robot"})
    offset_y: Sampled = field(default=0.0, metadata={"doc": "m"})


@dataclass(frozen=True)
class SlidesLockedConfig:
    """A hardware defect holds both slides at ``position`` with up to ``max_force``.

    On a retry (``recover``): a hardware defect, the slides stay locked; expect the retries
    to end in an abort.
    """

    type: Literal["slides_locked"] = "slides_locked"
    position: Sampled = field(default=(0.0, 0.004), metadata={"min": 0.0, "doc": "m"})
    max_force: Sampled = field(default=3000.0, metadata={"min": 0.0, "doc": "N per slide"})


@dataclass(frozen=True)
class PushFreeSpaceConfig:
    """A person pushes the gripper during the free-space approach (force on the TCP link).

    On a retry (``recover``): the push happens once; a box it shifted is found where it
    stands.
    """

    type: Literal["push_free_space"] = "push_free_space"
    skill: str = field(default="approach", metadata={"doc": "skill during which the push starts"})
    progress: Sampled = field(default=(0.2, 0.6), metadata={"min": 0.0, "max": 1.0})
    force: Sampled = field(default=(15.0, 40.0), metadata={"min": 0.0, "doc": "N"})
    duration: Sampled = field(default=(0.3, 1.0), metadata={"min": 0.0, "doc": "s"})
    azimuth_deg: Sampled = field(default=(0.0, 360.0), metadata={"doc": "direction in base x-y"})
    elevation_deg: Sampled = field(default=(-20.0, 20.0), metadata={"min": -90.0, "max": 90.0})


@dataclass(frozen=True)
class PullTensioningConfig:
    """A person pulls the gripper away from the box while the springs are tensioned.

    The force points along ``direction`` (box frame, normalised): away from the wall (``-x_B``)
    and up by default.

    On a retry (``recover``): the pull happens once; a box it shifted is found where it
    stands.
    """

    type: Literal["pull_tensioning"] = "pull_tensioning"
    skill: str = field(default="push_down", metadata={"doc": "skill during which the pull starts"})
    progress: Sampled = field(default=(0.5, 0.8), metadata={"min": 0.0, "max": 1.0})
    force: Sampled = field(default=(15.0, 40.0), metadata={"min": 0.0, "doc": "N"})
    duration: Sampled = field(default=(0.3, 1.0), metadata={"min": 0.0, "doc": "s"})
    direction: tuple[float, float, float] = field(
        default=(-1.0, 0.0, 0.5), metadata={"doc": "box frame, normalised when used"}
    )
