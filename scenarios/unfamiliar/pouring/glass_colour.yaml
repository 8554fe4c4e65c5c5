# Held out from training: training reads only scenarios/pouring/*.yaml
# (demo/config/scenario.py task_scenarios), never scenarios/unfamiliar/.
# Varied: the glass's colour (task file ../tasks/glass_colour.yaml), a dark smoked glass, RGB
# (0.2, 0.25, 0.3) with the base's +-0.1 jitter kept, where training's glass is light blue
# (0.75, 0.85, 0.9): +-0.1 in the scenario files, +-0.3 in the VLM's data
# (training.vlm.variety), so no taught glass had a channel below (0.45, 0.55, 0.6); beyond the
# taught range by 0.15-0.2 per channel. The juice seen through the wall is half the glass's
# colour, so it looks darker too. Geometry and motion are unchanged.
extends: ../../pouring/nominal.yaml
name: unfamiliar_pouring_glass_colour
task: ../tasks/glass_colour.yaml
seed: 954
expect:
  false_alarm_rate: 0.05
