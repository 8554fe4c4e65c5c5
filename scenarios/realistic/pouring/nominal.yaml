# The trained pouring_nominal with realistic sensing (docs/faults.md, Realistic sensing):
# camera frames reach the monitor 35 ms after capture, +|N(0, 1 ms)|, and the wrist reads a
# Panda's error at rest; run with the models adapted to it (models/realistic/pouring). All else
# as trained.
extends: ../../pouring/nominal.yaml
name: realistic_pouring_nominal
camera:
  latency: 0.035
  latency_jitter: 0.001
# The wrist's error at rest, as one Panda read it (N, then Nm):
# https://github.com/frankarobotics/franka_ros/issues/404
sensors:
  rest_wrench: [1.40, -0.37, 1.72, 0.003, 0.45, -0.15]
# The shipped models adapted to it from five nominal runs of nominal.yaml
# (`moe-demo adapt pouring --scenario scenarios/realistic/pouring/nominal.yaml --models pouring
# --out models/realistic/pouring`), with training's sensors these files' (task file).
task: ../tasks/pouring.yaml
models: realistic/pouring
