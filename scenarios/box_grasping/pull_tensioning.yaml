# A person pulls the gripper away while the springs are tensioned.
extends: nominal.yaml
name: box_grasping_pull_tensioning
seed: 1500
anomaly:
  type: pull_tensioning
