# A person pushes the arm away twice during the pour, 40-80 N for 0.8-1.5 s each (paper
# Fig. 3c: two pushes, the second spills). A hand's push builds up over 0.3-0.6 s; the wrist
# sensor feels it from its first newtons, before the bottle has moved far. Strong enough to
# spill in some episodes. A blow that reaches full force in 0.05 s: perturbation_impulsive.yaml.
extends: nominal.yaml
name: pouring_perturbation
seed: 400
anomaly:
  type: perturbation
  force: [40.0, 80.0]
  duration: [0.8, 1.5]
  rise_time: [0.3, 0.6]
  pushes: 2
expect:
  prevention_rate: 0.9
