# ROBOTIS "stage 3": four cylinders rotating about the arena's centre, once per 40 s.
# Geometry from ROBOTIS-GIT/turtlebot3_simulations (humble, 98d3e7a8):
#   turtlebot3_gazebo/models/turtlebot3_dqn_world/model.sdf: walls 5 x 0.15 m centred at +-2.425 -> interior 4.7 m
#   turtlebot3_gazebo/models/turtlebot3_dqn_world/obstacles/model.sdf: cylinders r 0.15, length 0.5 at (+-1, +-1)
#   turtlebot3_gazebo/src/obstacles.cpp (humble-devel: models/turtlebot3_dqn_world/obstacle_plugin/obstacles.cc):
#     PoseAnimation "move", 40 s, looped, yaw 0 -> pi -> 2 pi about the origin (counter-clockwise), on Gazebo's
#     sim time, which humble's reset_simulation restarts at every episode's end: clock episode, period 40 s
#     (jazzy's obstacles.cpp turns once per 80 s on std::chrono::steady_clock, never reset: clock world)
# Goals from ROBOTIS-GIT/turtlebot3_machine_learning (humble, 67f5ccfc) turtlebot3_dqn/turtlebot3_dqn/dqn_gazebo.py:
#   first goal (0.5, 0); then x, y = random.randrange(-21, 21) / 10 each, with no rejection at all.
# Episode ends (humble 67f5ccfc turtlebot3_dqn/turtlebot3_dqn/dqn_environment.py): goal_distance < 0.20 sets done
#   and task_succeed_callback draws the next goal (on_reach: end); a collision or a timeout calls
#   task_failed_callback, which draws a new goal too (on_failure: new).
# The robot, LiDAR, control step and the task's thresholds stay stage 2's (ROBOTIS ROS 2 uses collision 0.15 and
# 800 steps), so a policy moves between stages unchanged: only the world differs.
defaults:
  - turtlebot3_stage2
  - _self_

name: turtlebot3_stage3
arena:
  interior: 4.7
  wall_height: 0.5
obstacles:
  positions: []
  shapes:
    - {kind: circle, x: 1.0, y: 1.0, radius: 0.15,
       motion: {type: rotate, center: [0.0, 0.0], period_s: 40.0, clock: episode}}
    - {kind: circle, x: -1.0, y: 1.0, radius: 0.15,
       motion: {type: rotate, center: [0.0, 0.0], period_s: 40.0, clock: episode}}
    - {kind: circle, x: -1.0, y: -1.0, radius: 0.15,
       motion: {type: rotate, center: [0.0, 0.0], period_s: 40.0, clock: episode}}
    - {kind: circle, x: 1.0, y: -1.0, radius: 0.15,
       motion: {type: rotate, center: [0.0, 0.0], period_s: 40.0, clock: episode}}
goal:
  on_reach: end              # dqn_environment.py: done at the goal
  on_failure: new            # dqn_gazebo.py task_failed_callback
  first: [0.5, 0.0]
  grid: {low: -2.1, high: 2.0, step: 0.1}
  obstacle_clearance: null   # dqn_gazebo.py rejects nothing
  origin_clearance: null
  min_separation: 0.0
