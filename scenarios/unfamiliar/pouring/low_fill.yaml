# Held out from training: training reads only scenarios/pouring/*.yaml
# (demo/config/scenario.py task_scenarios), never scenarios/unfamiliar/.
# Varied: how full the bottle is. fill_level 0.15-0.25 of the bottle's capacity (53-89 ml of
# its 356 ml), where training's bottles hold 0.3-0.9 (the GMR's autonomous runs; the
# demonstrations and scenario files 0.75-0.85) and the VLM's half_full_bottle scene 0.4-0.7;
# beyond the taught range, between the lightest taught bottle and an empty one
# (pouring/empty_bottle.yaml). The stream starts late in the tilt and less juice reaches the
# glass.
extends: ../../pouring/nominal.yaml
name: unfamiliar_pouring_low_fill
seed: 951
randomisation:
  fill_level: [0.15, 0.25]
expect:
  false_alarm_rate: 0.05
