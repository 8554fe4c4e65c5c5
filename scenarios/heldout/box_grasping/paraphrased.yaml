# Held out from training: training reads only scenarios/box_grasping/*.yaml
# (demo/config/scenario.py task_scenarios), never scenarios/heldout/.
# Varied: the words the monitor is given for each of the four skills, a user's own, with no word
# of the task file's descriptions nor of the wordings the VLM's data is labelled with
# (scenarios/tasks/box_grasping.yaml, training.vlm.paraphrases). The motions are unchanged.
# The VLM's word-level vocabulary is those texts' words: every word here is unknown to it
# (<unk>).
extends: ../../box_grasping/nominal.yaml
name: heldout_box_grasping_paraphrased
seed: 914
descriptions:
  approach: carry my claw over one crate lip, leaning back, making no contact yet
  push_down: lower my claw against one crate panel till both sprung fingers get squeezed
  move_closer: >-
    keeping both fingers squeezed, inch inward till each catch rests beneath my crate lip,
    brushing no panel
  rotate: >-
    swing my claw plumb till each catch clicks shut beneath my crate lip; afterwards hoist my
    crate marginally
expect:
  false_alarm_rate: 0.05
