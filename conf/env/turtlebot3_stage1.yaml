# ROBOTIS "stage 1": the same square arena with no obstacles.
defaults:
  - turtlebot3_stage2
  - _self_

name: turtlebot3_stage1
obstacles:
  positions: []
goal:
  # turtlebot3_machine_learning (noetic) src/turtlebot3_dqn/respawnGoal.py rejects goals near the four stage-2
  # obstacle centres in every stage but 4 (hard-coded), stage 1 included
  exclude_centres: [[0.6, 0.6], [0.6, -0.6], [-0.6, 0.6], [-0.6, -0.6]]
