# Held out from training: an unfamiliar object. Training reads only scenarios/tasks/pouring.yaml
# and scenarios/pouring/*.yaml, never scenarios/unfamiliar/.
# Varied: the glass's colour, a dark smoked glass (0.2, 0.25, 0.3) where training's is the
# schema's light blue (0.75, 0.85, 0.9). Only the world key changes; name, skills and training
# stay the task file's, so models/pouring is used.
extends: ../../tasks/pouring.yaml
world:
  glass_rgb: [0.2, 0.25, 0.3]
