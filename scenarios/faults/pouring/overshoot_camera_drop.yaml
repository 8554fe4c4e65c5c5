# The overshoot anomaly with a sensor fault on top (camera_drop, from 3-8 s): prevented where the
# sensor that decides remains. Faults: docs/faults.md.
extends: ../../pouring/overshoot.yaml
name: pouring_overshoot_camera_drop
faults:
  - type: camera_drop
    onset: [3.0, 8.0]
