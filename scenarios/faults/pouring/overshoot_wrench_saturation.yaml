# The overshoot with a sensor fault on top (wrench_saturation), early: from 0-1 s, while the overshoot
# shows in the approach (1.1-1.5 s in). Prevented where the sensor that decides remains.
# Faults: docs/faults.md.
extends: ../../pouring/overshoot.yaml
name: pouring_overshoot_wrench_saturation
faults:
  - type: wrench_saturation
    onset: [0.0, 1.0]
# The wrist checked against the arm's joint-torque estimate of its force (docs/faults.md).
monitor:
  bias_force: 0.5
