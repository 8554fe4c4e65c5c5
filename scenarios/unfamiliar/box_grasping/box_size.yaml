# Held out from training: training reads only scenarios/box_grasping/*.yaml
# (demo/config/scenario.py task_scenarios), never scenarios/unfamiliar/.
# Varied: the box's size (task file ../tasks/box_size.yaml), 16 x 34 x 14 cm where training's
# box is 16 x 24 x 14 cm in every demonstration, run and VLM episode; beyond the taught range
# (10 cm wider along the gripped wall). The rim (15 cm long, centred) and the mass (2 kg) are
# the task file's; depth and height stay, as the grasp is planned from the box's centre.
extends: ../../box_grasping/nominal.yaml
name: unfamiliar_box_grasping_box_size
task: ../tasks/box_size.yaml
seed: 961
expect:
  false_alarm_rate: 0.05
