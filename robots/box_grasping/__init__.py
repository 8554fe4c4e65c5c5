"""Industrial box grasping with a passive spring gripper (the paper's first task).

Registers the world type ``box_grasping`` (:class:`BoxGraspingConfig`,
:class:`BoxGraspingWorld`) and the anomalies ``box_missed``, ``slides_locked``,
``push_free_space`` and ``pull_tensioning`` (ground truth in :mod:`robots.box_grasping.anomalies`).

* Objects (``robot.object_pose``): ``box`` (true pose, centre of the box body) and
  ``box_target`` (the frame the skills plan in; equal to ``box`` unless ``box_missed``).
* Skills (``scenarios/tasks/box_grasping.yaml``): ``approach``, ``push_down``,
  ``move_closer``, ``rotate`` (the last one ends with a 3 cm lift so that "held" is visible).
* Log keys (:meth:`BoxGraspingWorld.log_values`): ``slide_left``, ``slide_right`` (m),
  ``spring_force`` (N, both slides, > 0 pushing the feet out), ``contact_force`` (N,
  box-robot normal contact force), ``sustained_force`` (N, its mean over ``damage_window``),
  ``peak_force`` (N, the peak of ``sustained_force``), ``box_latched``, ``box_held`` (0/1),
  ``box_lift``, ``box_displacement`` (m), ``applied_force`` (N, a person's push now).
* Harm: ``peak_force`` (sustained over ``damage_window``) against ``damage_force``; success:
  box held and no damage.
* VLM training labels (:meth:`BoxGraspingWorld.vlm_label`): per skill from simulator state.
"""

from robots.box_grasping.anomalies import INJECTORS
from robots.box_grasping.config import (
    BoxGraspingConfig,
    BoxMissedConfig,
    PullTensioningConfig,
    PushFreeSpaceConfig,
    SlidesLockedConfig,
)
from robots.box_grasping.world import BoxGraspingWorld
from robots.registry import register_world

register_world("box_grasping", BoxGraspingConfig, BoxGraspingWorld, INJECTORS)

__all__ = [
    "BoxGraspingConfig",
    "BoxGraspingWorld",
    "BoxMissedConfig",
    "PullTensioningConfig",
    "PushFreeSpaceConfig",
    "SlidesLockedConfig",
]
