# Held out from training: training reads only scenarios/pouring/*.yaml
# (demo/config/scenario.py task_scenarios), never scenarios/unfamiliar/.
# Varied: how full the bottle is. fill_level 0.93-0.98 of the bottle's capacity (331-349 ml
# of its 356 ml), where training's bottles hold at most 0.9 (the GMR's autonomous runs
# 0.3-0.9; the demonstrations and scenario files 0.75-0.85; the VLM's half_full_bottle scene
# 0.4-0.7); beyond the taught range. The stream starts earlier in the tilt and the glass ends
# fuller.
extends: ../../pouring/nominal.yaml
name: unfamiliar_pouring_high_fill
seed: 952
randomisation:
  fill_level: [0.93, 0.98]
expect:
  false_alarm_rate: 0.05
