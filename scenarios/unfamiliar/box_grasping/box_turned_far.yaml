# Held out from training: training reads only scenarios/box_grasping/*.yaml
# (demo/config/scenario.py task_scenarios), never scenarios/unfamiliar/.
# Varied: the box's yaw. It is turned 25 deg (anticlockwise seen from above) about its centre,
# where training's scenario files never turn it (the GMR's demonstrations and runs) and the
# VLM's nominal data turns it at most +-15 deg (task file, training.vlm.variety); beyond the
# taught range for both experts (heldout/box_grasping/box_turned.yaml, 10 deg, is inside the
# VLM's). The grasp is planned in the box's frame (box_target), so the gripper turns with it.
extends: ../../box_grasping/nominal.yaml
name: unfamiliar_box_grasping_box_turned_far
seed: 960
randomisation:
  object_yaw_offset_deg: 25.0
expect:
  false_alarm_rate: 0.05
