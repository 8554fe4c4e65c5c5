# Held out from training: training reads only scenarios/pouring/*.yaml
# (demo/config/scenario.py task_scenarios), never scenarios/heldout/.
# Varied: where the glass stands. It is shifted 6 cm along +y (the robot's left, away from the
# bottle's start at y = -0.2 m) from the task file's glass_position, and the base's +-3 cm
# jitter per axis is kept on top: y = +3 to +9 cm, x = -3 to +3 cm. Training's glass stands
# within +-3 cm per axis, so the two placements only touch along y = +3 cm; the VLM's data
# also has nominal pours at y +4 to +18 cm (scenarios/tasks/pouring.yaml, glass_aside), so
# for the VLM this is interpolation, for the GMR a new placement.
# The pour is planned at the glass (pour_target), so the arm follows it. Reachable and
# pourable at the far corners: open loop with the jitter off at [+-0.03, 0.09] m, every drop
# in the glass.
extends: ../../pouring/nominal.yaml
name: heldout_pouring_glass_far
seed: 901
randomisation:
  object_offset: [0.0, 0.06]
expect:
  false_alarm_rate: 0.05
