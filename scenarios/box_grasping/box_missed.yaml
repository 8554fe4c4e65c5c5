# The box is not where the robot plans: the gripper misses the side wall (paper Fig. 4b).
extends: nominal.yaml
name: box_grasping_box_missed
seed: 1200
anomaly:
  type: box_missed
