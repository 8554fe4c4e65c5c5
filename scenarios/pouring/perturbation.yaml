# A person pushes the arm away from the glass twice during the pour, 40-80 N for 0.3-1.0 s each
# (paper Fig. 3c: two pushes, the second spills). Strong enough to spill in some episodes.
extends: nominal.yaml
name: pouring_perturbation
seed: 400
anomaly:
  type: perturbation
  force: [40.0, 80.0]
  duration: [0.3, 1.0]
  pushes: 2
