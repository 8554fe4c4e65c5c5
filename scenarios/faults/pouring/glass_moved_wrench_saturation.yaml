# The glass moved anomaly with a sensor fault on top (wrench_saturation, from 3-8 s): prevented where the
# sensor that decides remains. Faults: docs/faults.md.
extends: ../../pouring/glass_moved.yaml
name: pouring_glass_moved_wrench_saturation
faults:
  - type: wrench_saturation
    onset: [3.0, 8.0]
# The wrist checked against the arm's joint-torque estimate of its force (docs/faults.md).
monitor:
  bias_force: 0.5
