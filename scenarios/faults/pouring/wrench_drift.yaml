# A nominal pour with a sensor fault: the wrist's bias grows 0.5-2 N/s for 1-3 s, from 3-8 s
# (the pour runs from about 3.4 s to 27 s). Faults: docs/faults.md.
extends: ../../pouring/nominal.yaml
name: pouring_wrench_drift
faults:
  - type: wrench_drift
    onset: [3.0, 8.0]
# The wrist checked against the arm's joint-torque estimate of its force (docs/faults.md).
monitor:
  bias_force: 0.5
