# Held out from training: training reads only scenarios/pouring/*.yaml
# (demo/config/scenario.py task_scenarios), never scenarios/unfamiliar/.
# Varied: the bottle's own mass, 0.42 kg (task file ../tasks/heavy_bottle.yaml), where
# training's bottle_mass is 0.25 kg in every demonstration, run and VLM episode; beyond the
# taught range. The fill is the base's 75-85 %, so the bottle weighs 1.7 N more than a
# nominal one at the same fill and 1.1-1.5 N more than the heaviest the GMR was taught (90 %
# of the 356 ml capacity, 0.25 kg). The heavier bottle sags the hand 0.5 mm nearer the glass
# (open loop, dev episode 0: 7.3 mm clear, the task file's bottle 7.8 mm).
extends: ../../pouring/nominal.yaml
name: unfamiliar_pouring_heavy_bottle
task: ../tasks/heavy_bottle.yaml
seed: 950
expect:
  false_alarm_rate: 0.05
