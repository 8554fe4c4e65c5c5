# The overshoot anomaly with a sensor fault on top (wrench_saturation, from 3-8 s): prevented where the
# sensor that decides remains. Faults: docs/faults.md.
extends: ../../pouring/overshoot.yaml
name: pouring_overshoot_wrench_saturation
faults:
  - type: wrench_saturation
    onset: [3.0, 8.0]
