# Two blows on the arm during the pour: 40-80 N reached in 0.05 s, held 0.3-1.0 s. The bottle is
# knocked off the glass and the juice misses it 0.12-0.34 s after the blow begins (the suite's
# open-loop logs, to a 20 ms tick): before the confirmed decision (0.1 s, the 8-tick majority
# filter at 50 Hz) plus the retreat (0.13-0.22 s to stop the flow) can end the flow. The
# monitor detects it and the retreat cuts the spill, but stopping cannot prevent it.
extends: nominal.yaml
name: pouring_perturbation_impulsive
seed: 450
anomaly:
  type: perturbation
  force: [40.0, 80.0]
  duration: [0.3, 1.0]
  rise_time: 0.05
  pushes: 2
