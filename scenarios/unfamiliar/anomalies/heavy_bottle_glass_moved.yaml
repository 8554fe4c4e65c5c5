# Held out from training: training reads only scenarios/pouring/*.yaml, never
# scenarios/unfamiliar/. The trained anomaly ../../pouring/glass_moved.yaml with the object of
# ../pouring/heavy_bottle.yaml (its task file ../tasks/heavy_bottle.yaml): is the anomaly still caught
# when the object is new to the models, before and after moe-demo adapt?
extends: ../../pouring/glass_moved.yaml
name: unfamiliar_pouring_heavy_bottle_glass_moved
task: ../tasks/heavy_bottle.yaml
seed: 975
