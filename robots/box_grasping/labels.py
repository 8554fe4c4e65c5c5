"""The box-grasping world's action-state labels for training the VLM, from simulator state only.

:func:`vlm_label` is :meth:`robots.box_grasping.world.BoxGraspingWorld.vlm_label`;
:func:`update_label_state` keeps the sticky facts it needs, every monitor tick.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # for annotations only: the world imports this module
    from robots.box_grasping.world import BoxGraspingWorld

LABEL_BELOW_RIM = 0.003  # m: feet this far below the rim's top without touching it passed it


def update_label_state(world: BoxGraspingWorld) -> None:
    """The sticky facts :func:`vlm_label` needs (``world.tensioned``, ``world.off_wall``),
    updated every monitor tick until the lock latches."""
    if world.latched or world.off_wall:
        return
    if min(world.slide_q) >= world.config.lock_min_compression:
        world.tensioned = True
    if not world.slide_contact and (
        world.tensioned or world.lowest_foot_z() < world.lip_top - LABEL_BELOW_RIM
    ):
        world.off_wall = True


def vlm_label(world: BoxGraspingWorld, skill: str) -> str:
    """The action state of the scene for the VLM's training labels (true box frame ``B``).

    ``unsatisfied`` first, if a condition is violated and visible, in any skill:

    * pushed: a person's force of at least 5 N acts on the gripper (it is deflected from
      its path by force / stiffness, 1-3 cm in free space);
    * knocked: the box, not latched, stands more than 1 cm from where it was placed;
    * off the wall (sticky, updated every monitor tick by :func:`update_label_state`, until the
      lock latches): no slide touches the box while either its feet are more than 3 mm below
      the rim's top (they passed the rim beside it: ``box_missed``, or slid off it after a
      pull) or the springs had been tensioned before (a pull lifted the gripper off the rim).

    Otherwise ``effect`` if the skill's effect is reached, else ``pre``:

    * ``approach``: the lowest slide-foot corner is at most 3 cm above the rim's top (and
      not more than 3 mm below it). Only the height is judged: a box standing elsewhere than
      planned shows when the feet should meet the rim (off the wall, in ``push_down``).
    * ``push_down``: both slides are pushed in by at least ``lock_min_compression`` (the
      springs are tensioned). Locked slides that do not move never get there: ``pre``.
    * ``move_closer``: springs tensioned as above, and the hook tip (TCP) is at least 3 mm
      below the rim's underside and outside the rim (``x_B <= -hx - lip_depth``).
    * ``rotate``: the lock has latched (the gripper vertical, its hook under the rim); it
      stays ``effect`` during the lift.

    The same for every camera: unlike pouring's puddle, no state here is checked against what
    a frame shows.
    """
    if float(np.linalg.norm(world.robot.applied_force)) >= 5.0:
        return "unsatisfied"
    if not world.latched and (world.off_wall or world.box_displacement() > 0.01):
        return "unsatisfied"
    cfg = world.config
    if skill == "approach":
        above = world.lowest_foot_z() - world.lip_top
        reached = -LABEL_BELOW_RIM <= above <= 0.03
    elif skill == "push_down":
        reached = min(world.slide_q) >= cfg.lock_min_compression
    elif skill == "move_closer":
        x, _, z = world.in_box_frame(world.robot.tcp_pose()[0])
        reached = (
            min(world.slide_q) >= cfg.lock_min_compression
            and z <= world.lip_bottom - 0.003
            and x <= -world.half[0] - cfg.lip_depth
        )
    elif skill == "rotate":
        reached = world.latched
    else:
        raise ValueError(
            f"no VLM label rule for skill {skill!r}; "
            "valid: approach, push_down, move_closer, rotate"
        )
    return "effect" if reached else "pre"
