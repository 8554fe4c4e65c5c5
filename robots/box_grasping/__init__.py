"""Industrial box grasping with a passive spring gripper (the paper's first task).

Registers the world type ``box_grasping`` and the anomalies ``box_missed``, ``slides_locked``,
``push_free_space`` and ``pull_tensioning``.
"""

from robots.box_grasping.config import (
    BoxGraspingConfig,
    BoxMissedConfig,
    PullTensioningConfig,
    PushFreeSpaceConfig,
    SlidesLockedConfig,
)
from robots.box_grasping.reference import ReferenceRun, run_reference
from robots.box_grasping.world import BoxGraspingWorld
from robots.registry import register_world

register_world("box_grasping", BoxGraspingConfig, BoxGraspingWorld)

__all__ = [
    "BoxGraspingConfig",
    "BoxGraspingWorld",
    "BoxMissedConfig",
    "PullTensioningConfig",
    "PushFreeSpaceConfig",
    "ReferenceRun",
    "SlidesLockedConfig",
    "run_reference",
]
