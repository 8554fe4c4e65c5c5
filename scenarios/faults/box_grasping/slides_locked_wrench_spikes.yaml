# Locked slides with a sensor fault on top (wrench_spikes, from 2-8 s): prevented where the sensor
# that decides remains. Faults: docs/faults.md.
extends: ../../box_grasping/slides_locked.yaml
name: box_grasping_slides_locked_wrench_spikes
faults:
  - type: wrench_spikes
    onset: [2.0, 8.0]
# The wrist checked against the arm's joint-torque estimate of its force (docs/faults.md).
monitor:
  bias_force: 0.5
