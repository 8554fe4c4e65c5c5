# Held out from training (issue 17): training reads only scenarios/box_grasping/*.yaml
# (demo/training.py task_scenarios), never scenarios/heldout/.
# Varied: the box's yaw. It is turned 10 deg (anticlockwise seen from above) about its centre;
# training's box is never turned (object_yaw_deg 0). The grasp is planned in the box's frame
# (box_target), so the gripper turns with it.
extends: ../../box_grasping/nominal.yaml
name: heldout_box_grasping_box_turned
seed: 912
randomisation:
  object_yaw_offset_deg: 10.0
expect:
  false_alarm_rate: 0.05
