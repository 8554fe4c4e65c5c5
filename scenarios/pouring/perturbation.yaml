# A person pushes the arm during the pour, 15-40 N for 0.3-1.0 s (paper Fig. 3c).
extends: nominal.yaml
name: pouring_perturbation
seed: 400
anomaly:
  type: perturbation
  force: [15.0, 40.0]
  duration: [0.3, 1.0]
