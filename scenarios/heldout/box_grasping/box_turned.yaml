# Held out from training: training reads only scenarios/box_grasping/*.yaml
# (demo/config/scenario.py task_scenarios), never scenarios/heldout/.
# Varied: the box's yaw. It is turned 10 deg (anticlockwise seen from above) about its centre;
# the trained scenario files never turn it (object_yaw_deg 0), so the GMR's demonstrations
# and runs never saw it turned. The grasp is planned in the box's frame (box_target), so the
# gripper turns with it. The VLM's nominal data turns the box +-15 deg (task file,
# training.vlm.variety): for the VLM this file is interpolation.
extends: ../../box_grasping/nominal.yaml
name: heldout_box_grasping_box_turned
seed: 912
randomisation:
  object_yaw_offset_deg: 10.0
expect:
  false_alarm_rate: 0.05
