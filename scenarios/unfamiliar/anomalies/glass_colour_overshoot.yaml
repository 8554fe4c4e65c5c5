# Held out from training: training reads only scenarios/pouring/*.yaml, never
# scenarios/unfamiliar/. The trained anomaly ../../pouring/overshoot.yaml with the object of
# ../pouring/glass_colour.yaml (its task file ../tasks/glass_colour.yaml): is the anomaly still caught
# when the object is new to the models, before and after moe-demo adapt?
extends: ../../pouring/overshoot.yaml
name: unfamiliar_pouring_glass_colour_overshoot
task: ../tasks/glass_colour.yaml
seed: 973
