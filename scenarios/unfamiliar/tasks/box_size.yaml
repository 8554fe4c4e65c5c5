# Held out from training: an unfamiliar object. Training reads only
# scenarios/tasks/box_grasping.yaml and scenarios/box_grasping/*.yaml, never
# scenarios/unfamiliar/.
# Varied: the box's size, 34 cm wide (along the gripped wall, y) where training's box is always
# the schema's 16 x 24 x 14 cm. Depth and height stay: the grasp's keyframes are in the box
# centre's frame, with the gripped wall at x = -8 cm and the rim's top at z = +7 cm, so another
# depth or height moves the rim away from the planned grasp. Only the world key changes; name,
# skills and training stay the task file's, so models/box_grasping is used.
extends: ../../tasks/box_grasping.yaml
world:
  box_size: [0.16, 0.34, 0.14]
