# The shipped pouring task with training's sensors the scenario's (training.sensing: scenario):
# what `moe-demo adapt` teaches from the realistic files is the wrist's error at rest as they
# set it. Name, skills and world stay the task file's.
extends: ../../tasks/pouring.yaml
training:
  sensing: scenario
