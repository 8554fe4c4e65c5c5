# A hardware defect blocks the slides: pushing down meets a rigid wall (paper Fig. 4a).
extends: nominal.yaml
name: box_grasping_slides_locked
seed: 1300
anomaly:
  type: slides_locked
expect:
  prevention_rate: 0.95
