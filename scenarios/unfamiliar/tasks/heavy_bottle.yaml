# Held out from training: an unfamiliar object. Training reads only scenarios/tasks/pouring.yaml
# and scenarios/pouring/*.yaml, never scenarios/unfamiliar/.
# Varied: the empty bottle's mass, 0.42 kg where training's bottle_mass is 0.25 kg (always):
# the bottle weighs 1.7 N more at every fill, beyond the taught range. Only the world key
# changes; name, skills and training stay the task file's, so models/pouring is used.
extends: ../../tasks/pouring.yaml
world:
  bottle_mass: 0.42
