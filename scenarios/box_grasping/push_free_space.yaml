# A person pushes the gripper during the free-space approach, 15-40 N for 0.3-1.0 s.
extends: nominal.yaml
name: box_grasping_push_free_space
seed: 1400
anomaly:
  type: push_free_space
