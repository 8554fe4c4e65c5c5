# Held out from training: training reads only scenarios/box_grasping/*.yaml
# (demo/config/scenario.py task_scenarios), never scenarios/heldout/.
# Varied: where the box stands. It is shifted 5 cm along +x (away from the robot) from the task
# file's box_position, and the base's +-1 cm jitter per axis is kept on top: x = +4 to +6 cm,
# y = -1 to +1 cm. Training's box stands within +-1 cm, except in the VLM's nominal data (+-7 cm,
# the task file). The grasp is planned at the box (box_target), so the arm follows it. This is
# where box_missed.yaml's box stands (4-7 cm away from the robot), but here the plan knows it:
# a nominal grasp the monitor must not flag.
extends: ../../box_grasping/nominal.yaml
name: heldout_box_grasping_box_offset
seed: 911
randomisation:
  object_offset: [0.05, 0.0]
expect:
  false_alarm_rate: 0.05
