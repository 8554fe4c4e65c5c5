# Held out from training: training reads only scenarios/box_grasping/*.yaml
# (demo/config/scenario.py task_scenarios), never scenarios/heldout/.
# Varied: where the scene stands. box_missed.yaml (the box 4-7 cm beyond where the robot plans)
# with the whole scene shifted 5 cm along +x, as in box_offset.yaml: the plan (box_target) at
# +4 to +6 cm, the box itself 8-13 cm from the task file's box_position. object_offset moves
# the planning frame and the box together (robots/box_grasping/world.py), and the injector's
# offset is in the box frame on top of it, so the miss is the same miss at a new placement:
# the slides come down short of the rim (open loop: no contact, the box not held; like
# box_missed.yaml it has no harm figure past its limit, the task fails). Training's plan and
# box stand within +-1 cm of the task file's position, its missed box 4-7 cm beyond that.
extends: ../../box_grasping/box_missed.yaml
name: heldout_box_grasping_box_missed_far
seed: 915
randomisation:
  object_offset: [0.05, 0.0]
