# Held out from training (issue 17): training reads only scenarios/pouring/*.yaml
# (demo/training.py task_scenarios), never scenarios/heldout/.
# Varied: how full the bottle is. fill_level 0.45-0.55 of the bottle's capacity, where
# training's bottles hold 0.75-0.85: about 0.3 less juice, so the stream starts later in the
# tilt and is thinner, and less juice ends in the glass. Since e21e7b6 the task file's training
# spans these fills (the GMR's autonomous runs 0.3-0.9, the VLM's half_full_bottle scene
# 0.4-0.7): interpolation now, no longer held out (../README.md).
extends: ../../pouring/nominal.yaml
name: heldout_pouring_half_full
seed: 903
randomisation:
  fill_level: [0.45, 0.55]
expect:
  false_alarm_rate: 0.05
