# Held out from training: an unfamiliar object. Training reads only scenarios/tasks/pouring.yaml
# and scenarios/pouring/*.yaml, never scenarios/unfamiliar/.
# Varied: the glass's shape, a wide low tumbler: inner radius 5 cm and height 6 cm where
# training's glass is always 4 cm and 10 cm. Only the world keys change; name, skills and
# training stay the task file's, so models/pouring is used.
extends: ../../tasks/pouring.yaml
world:
  glass_inner_radius: 0.05
  glass_height: 0.06
