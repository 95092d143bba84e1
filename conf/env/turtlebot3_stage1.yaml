# ROBOTIS "stage 1": the same square arena with no obstacles (turtlebot3_simulations noetic,
# worlds/turtlebot3_stage_1.world: turtlebot3_square only). Everything else is stage 2's, from the same noetic files
# (turtlebot3_machine_learning noetic environment_stage_1.py has stage 2's thresholds and episode rules).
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
