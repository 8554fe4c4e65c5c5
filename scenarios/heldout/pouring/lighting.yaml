# Held out from training: training reads only scenarios/pouring/*.yaml
# (demo/config/scenario.py task_scenarios), never scenarios/heldout/.
# Varied: the scene's appearance. colour_jitter 0.3 (RGB +-0.3 per object, the juice +-0.09)
# and light_jitter 0.6 (light direction +-0.6 per axis), three times training's 0.1 and 0.2.
# The VLM's extra training views (scenarios/tasks/pouring.yaml, training.vlm.views) turn the
# light +-0.4 more, so its light directions reach this file's, and its data's colours are
# drawn +-0.3 too (training.vlm.variety): for the VLM this file is interpolation.
extends: ../../pouring/nominal.yaml
name: heldout_pouring_lighting
seed: 905
randomisation:
  colour_jitter: 0.3
  light_jitter: 0.6
expect:
  false_alarm_rate: 0.05
