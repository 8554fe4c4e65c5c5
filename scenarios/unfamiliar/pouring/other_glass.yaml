# Held out from training: training reads only scenarios/pouring/*.yaml
# (demo/config/scenario.py task_scenarios), never scenarios/unfamiliar/.
# Varied: the glass's shape (task file ../tasks/other_glass.yaml), a wide low tumbler: inner
# radius 5 cm and height 6 cm (471 ml), where training's glass is 4 cm and 10 cm in every
# demonstration, run and VLM episode; beyond the taught range. The pour is planned at the
# glass base centre (pour_target) as before: the spout passes 9.5 cm above the rim instead of
# 5.5 cm and the stream lands within 2.5 cm of the axis. The hand hangs beside the glass on +x:
# wider with a 7.5 cm rim (radius 5.5 cm) it struck the rim at 77 deg of tilt; here it keeps
# 8.7 mm clear (the task file's glass: 7.8 mm; open loop, dev episode 0).
extends: ../../pouring/nominal.yaml
name: unfamiliar_pouring_other_glass
task: ../tasks/other_glass.yaml
seed: 953
expect:
  false_alarm_rate: 0.05
