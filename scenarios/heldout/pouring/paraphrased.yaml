# Held out from training: training reads only scenarios/pouring/*.yaml
# (demo/config/scenario.py task_scenarios), never scenarios/heldout/.
# Varied: the words the monitor is given for each skill, a user's own, with no word of the
# task file's descriptions ("bring the bottle above the glass, upright"; "pour the juice from
# the bottle into the glass") nor of the wordings the VLM's data is labelled with
# (training.vlm.paraphrases). The motions are unchanged. The VLM's word-level vocabulary is
# those texts' words: every word here is unknown to it (<unk>).
extends: ../../pouring/nominal.yaml
name: heldout_pouring_paraphrased
seed: 904
descriptions:
  approach: lift my carafe, held straight, until its spout sits higher than my tumbler
  pour: tip my carafe forward until my tumbler holds all its orange liquid
expect:
  false_alarm_rate: 0.05
