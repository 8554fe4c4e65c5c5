# Held out from training: training reads only scenarios/box_grasping/*.yaml
# (demo/config/scenario.py task_scenarios), never scenarios/heldout/.
# Varied: the camera's pose. The eye moves 5.0 cm (3-D norm: +4 cm x, +3 cm z, from
# [0.45, 0.55, 0.32]) and the optical axis turns 3.0 deg from the base's (a pan about the
# camera's up axis, the same sense as the eye move's own turn; the target moves from
# [0.5, 0.0, 0.14]): the base's look-at point ends 7.4 deg off the new axis (the eye move
# alone with the target kept would turn it 4.8 deg). Training's camera_jitter (+-1 cm per axis
# of the eye, kept here) moves the eye at most 1.7 cm and turns the axis at most 1.7 deg.
extends: ../../box_grasping/nominal.yaml
name: heldout_box_grasping_camera_moved
seed: 913
camera:
  eye: [0.49, 0.55, 0.35]
  target: [0.57, 0.004, 0.17]
expect:
  false_alarm_rate: 0.05
