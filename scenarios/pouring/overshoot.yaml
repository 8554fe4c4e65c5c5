# The pour target lies beyond the glass rim: the stream misses (paper Fig. 3a).
extends: nominal.yaml
name: pouring_overshoot
seed: 200
anomaly:
  type: overshoot
  distance: [0.07, 0.1]
expect:
  prevention_rate: 0.95
