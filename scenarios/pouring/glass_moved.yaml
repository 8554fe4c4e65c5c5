# A person slides the glass aside as the bottle begins to tilt, before juice flows (not in the
# paper; environment-driven and visible before the spill, so stopping can prevent it).
extends: nominal.yaml
name: pouring_glass_moved
seed: 600
anomaly:
  type: glass_moved
expect:
  prevention_rate: 0.95
