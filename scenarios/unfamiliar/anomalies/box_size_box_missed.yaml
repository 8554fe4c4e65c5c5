# Held out from training: training reads only scenarios/box_grasping/*.yaml, never
# scenarios/unfamiliar/. The trained anomaly ../../box_grasping/box_missed.yaml with the box of
# ../box_grasping/box_size.yaml (its task file ../tasks/box_size.yaml): is the anomaly still
# caught when the box is new to the models, before and after moe-demo adapt?
extends: ../../box_grasping/box_missed.yaml
name: unfamiliar_box_grasping_box_size_box_missed
task: ../tasks/box_size.yaml
seed: 970
