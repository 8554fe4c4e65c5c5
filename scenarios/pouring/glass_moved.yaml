# A person slides the glass away during the pour (not in the paper; environment-driven and
# visible before the spill).
extends: nominal.yaml
name: pouring_glass_moved
seed: 600
anomaly:
  type: glass_moved
