# Held out from training: training reads only scenarios/pouring/*.yaml
# (demo/config/scenario.py task_scenarios), never scenarios/heldout/.
# Varied: how full the bottle is. fill_level 0.45-0.55 of the bottle's capacity, where
# training's bottles hold 0.75-0.85: about 0.3 less juice, so the stream starts later in the
# tilt and is thinner, and less juice ends in the glass. The task file's training spans these
# fills (the GMR's autonomous runs 0.3-0.9, the VLM's half_full_bottle scene 0.4-0.7), so for
# both experts this file tests interpolation (docs/scenarios.md, Held-out variations).
extends: ../../pouring/nominal.yaml
name: heldout_pouring_half_full
seed: 903
randomisation:
  fill_level: [0.45, 0.55]
expect:
  false_alarm_rate: 0.05
