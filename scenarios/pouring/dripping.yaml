# Late in the pour, juice runs down the outside of the bottle and drips beside the glass;
# forces and poses stay nominal, only the camera can see it (paper Fig. 3b).
extends: nominal.yaml
name: pouring_dripping
seed: 300
anomaly:
  type: dripping
