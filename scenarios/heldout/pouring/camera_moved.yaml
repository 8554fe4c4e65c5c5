# Held out from training: training reads only scenarios/pouring/*.yaml
# (demo/config/scenario.py task_scenarios), never scenarios/heldout/.
# Varied: the camera's pose. The eye moves 5.0 cm (3-D norm: +4 cm y, +3 cm z, from
# [0.95, 0.3, 0.5]) and the optical axis turns 3.0 deg from the base's (a pan about the
# camera's up axis, the same sense as the eye move's own turn; the target moves from
# [0.38, 0.0, 0.1]): the base's look-at point ends 5.7 deg off the new axis (the eye move
# alone with the target kept would turn it 2.8 deg). Training's camera_jitter (+-1 cm per axis
# of the eye, kept here) moves the eye at most 1.7 cm and turns the axis at most 1.3 deg.
# The VLM's extra training views (scenarios/tasks/pouring.yaml, training.vlm.views) move the
# eye and the aim +-2 cm more per axis: this file's +4 cm (eye) and +7.6 cm (aim) in y lie
# beyond them.
extends: ../../pouring/nominal.yaml
name: heldout_pouring_camera_moved
seed: 902
camera:
  eye: [0.95, 0.34, 0.53]
  target: [0.362, 0.076, 0.131]
expect:
  false_alarm_rate: 0.05
