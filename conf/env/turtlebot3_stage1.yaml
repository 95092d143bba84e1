# ROBOTIS "stage 1": the same square arena with no obstacles.
defaults:
  - turtlebot3_stage2
  - _self_

name: turtlebot3_stage1
obstacles:
  positions: []
