# Held out from training: training reads only scenarios/pouring/*.yaml
# (demo/config/scenario.py task_scenarios), never scenarios/heldout/.
# Varied: how far the pour target lies beyond the glass: 3-5 cm, where training's overshoot
# (scenarios/pouring/overshoot.yaml) is 7-10 cm; the direction is the base's (75-105 deg). A
# smaller miss, still harm: open loop, episode 0 (4.4 cm) spilled 255 ml and a fixed 3 cm at
# 75 deg 123 ml. expect.prevention_rate 0.95 from the base.
extends: ../../pouring/overshoot.yaml
name: heldout_pouring_overshoot_subtle
seed: 906
anomaly:
  type: overshoot
  distance: [0.03, 0.05]
