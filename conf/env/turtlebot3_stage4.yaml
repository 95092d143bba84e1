# ROBOTIS "stage 4": seven 1 x 0.15 m inner walls and two cylinders on closed paths.
# Geometry from ROBOTIS-GIT/turtlebot3_simulations (jazzy 0f833fca = main; the inner walls equal humble's):
#   turtlebot3_gazebo/models/turtlebot3_dqn_world/model.sdf: walls 5 x 0.15 m centred at +-2.425 -> interior 4.7 m
#   turtlebot3_gazebo/models/turtlebot3_dqn_world/inner_walls/model.sdf: seven boxes 1 x 0.15 x 0.5 (link poses)
#   turtlebot3_gazebo/models/turtlebot3_dqn_world/obstacle1, obstacle2/model.sdf: cylinders r 0.12, length 0.25
#   turtlebot3_gazebo/src/obstacle1.cpp, obstacle2.cpp: piecewise-linear paths at 0.1 m/s, looped (jazzy; humble's
#     timed keyframes are splined by Gazebo Classic, and joined by straight lines they drive obstacle 2 through
#     inner wall 6, so the jazzy points, changed to clear it, are the ones taken), timed by
#     std::chrono::steady_clock since the plugin loaded and never reset per episode (jazzy's reset_burger
#     respawns only the robot): clock world
# Goals from ROBOTIS-GIT/turtlebot3_machine_learning (jazzy 07e0484b; humble 67f5ccfc has the same list)
#   turtlebot3_dqn/turtlebot3_dqn/dqn_gazebo.py: first goal (0.5, 0); then a uniform choice (random.randint(0, 11))
#   from its list of 12, repeats allowed.
# Episode ends (jazzy 07e0484b turtlebot3_dqn/turtlebot3_dqn/dqn_environment.py): goal_distance < 0.20 sets done
#   and reset_burger puts the robot back at the origin (on_reach: end); a collision or a timeout calls
#   task_failed_callback, which draws a new goal (on_failure: new).
# Robot, LiDAR and thresholds stay stage 2's (see turtlebot3_stage3.yaml).
defaults:
  - turtlebot3_stage2
  - _self_

name: turtlebot3_stage4
arena:
  interior: 4.7
  wall_height: 0.5
obstacles:
  positions: []
  shapes:
    - {kind: box, x: -2.0, y: -1.5, length: 1.0, width: 0.15, yaw: 0.0}
    - {kind: box, x: -0.5, y: -2.0, length: 1.0, width: 0.15, yaw: -1.5708}
    - {kind: box, x: 1.0, y: -1.0, length: 1.0, width: 0.15, yaw: 1.5708}
    - {kind: box, x: 1.2, y: 1.9, length: 1.0, width: 0.15, yaw: -1.5708}
    - {kind: box, x: 1.9, y: 0.4, length: 1.0, width: 0.15, yaw: 0.0}
    - {kind: box, x: -0.5, y: 1.5, length: 1.0, width: 0.15, yaw: 0.0}
    - {kind: box, x: -1.2, y: 0.092, length: 1.0, width: 0.15, yaw: -1.5708}
    - {kind: circle, x: 2.0, y: 2.0, radius: 0.12, height: 0.25,
       motion: {type: waypoints, speed: 0.1, clock: world,
                points: [[2.0, 2.0], [1.5, 1.0], [-1.5, 1.0], [-1.7, -1.0], [-1.5, 1.0], [1.5, 1.0]]}}
    - {kind: circle, x: -2.0, y: -2.0, radius: 0.12, height: 0.25,
       motion: {type: waypoints, speed: 0.1, clock: world,
                points: [[-2.0, -2.0], [-1.3, -1.8], [0.5, 2.0], [-2.0, 1.5], [1.5, -0.2], [1.5, -2.0], [0.0, -1.5],
                         [-0.5, -1.0], [-1.0, -1.5], [-1.5, -1.9]]}}
goal:
  on_reach: end              # dqn_environment.py: done at the goal
  on_failure: new            # dqn_gazebo.py task_failed_callback
  first: [0.5, 0.0]
  points: [[1.0, 0.0], [2.0, -1.5], [0.0, -2.0], [2.0, 1.5], [0.5, 2.0], [-1.5, 2.1], [-2.0, 0.5], [-2.0, -0.5],
           [-1.5, -2.0], [-0.5, -1.0], [2.0, -0.5], [-1.0, -1.0]]
  min_separation: 0.0   # repeats allowed
