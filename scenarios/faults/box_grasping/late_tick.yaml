# Nominal box grasping with a sensor fault: the monitor's ticks stop for 0.2-0.5 s, from 2-8 s
# (the four skills run from 0 to about 11.5 s). Faults: docs/faults.md.
extends: ../../box_grasping/nominal.yaml
name: box_grasping_late_tick
faults:
  - type: late_tick
    onset: [2.0, 8.0]
# The wrist checked against the arm's joint-torque estimate of its force (docs/faults.md).
monitor:
  bias_force: 0.5
