# The bottle is empty from the grasp on: lighter, and nothing pours (paper Fig. 3d).
extends: nominal.yaml
name: pouring_empty_bottle
seed: 500
anomaly:
  type: empty_bottle
