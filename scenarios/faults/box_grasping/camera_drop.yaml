# Nominal box grasping with a sensor fault: frames lost for 1-3 s, from 2-8 s
# (the four skills run from 0 to about 11.5 s). Faults: docs/faults.md.
extends: ../../box_grasping/nominal.yaml
name: box_grasping_camera_drop
faults:
  - type: camera_drop
    onset: [2.0, 8.0]
# The wrist checked against the arm's joint-torque estimate of its force (docs/faults.md).
monitor:
  bias_force: 0.5
