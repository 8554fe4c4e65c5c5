# The trained box_grasping_slides_locked with realistic sensing (docs/faults.md, Realistic sensing):
# camera frames reach the monitor 35 ms after capture, +|N(0, 1 ms)|, and the wrist reads a
# Panda's error at rest; run with the models adapted to it (models/realistic/box_grasping). All else
# as trained.
extends: ../../box_grasping/slides_locked.yaml
name: realistic_box_grasping_slides_locked
camera:
  latency: 0.035
  latency_jitter: 0.001
# The wrist's error at rest, as one Panda read it (N, then Nm):
# https://github.com/frankarobotics/franka_ros/issues/404
sensors:
  rest_wrench: [1.40, -0.37, 1.72, 0.003, 0.45, -0.15]
# The shipped models adapted to it from five nominal runs of nominal.yaml
# (`moe-demo adapt box_grasping --scenario scenarios/realistic/box_grasping/nominal.yaml --models box_grasping
# --out models/realistic/box_grasping`), with training's sensors these files' (task file).
task: ../tasks/box_grasping.yaml
models: realistic/box_grasping
