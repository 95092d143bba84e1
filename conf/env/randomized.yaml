# Random layouts (envs/layout.py) in ROBOTIS's ROS 2 arena: each env draws 3-6 cylinders and 1-3 inner walls at
# every episode reset, with the held-out family (env.layout.stream=heldout, evaluate.worlds=[heldout]) drawn from
# a seed stream training never sees. The arena is turtlebot3_stage3/4's (4.7 m, walls 5 x 0.15 m at +-2.425;
# ROBOTIS-GIT/turtlebot3_simulations turtlebot3_dqn_world/model.sdf), so a policy trained here meets stages 3-4 in
# an arena of the size it knows; robot, LiDAR and thresholds are stage 2's.
defaults:
  - turtlebot3_stage2
  - _self_

name: randomized
arena:
  interior: 4.7
  wall_height: 0.5
obstacles:
  positions: []
goal:
  # a new layout every episode: a failed episode's goal could lie in the next layout's obstacles, so each episode
  # draws its own (ROS 2's rule; the env redraws a kept goal that is not clear anyway)
  on_failure: new
  first: [0.6, 0.0]
  grid: {low: -2.0, high: 2.0, step: 0.1}
  obstacle_clearance: null   # goals keep env.layout.goal_clearance from each env's own obstacles instead
  origin_clearance: 0.4      # ROBOTIS respawnGoal: not at the spawn
  min_separation: 1.0        # ... nor within 1 m (both axes) of the previous goal
layout:
  randomize: true
  circles: {count: [3, 6], radius: [0.10, 0.20]}
  boxes: {count: [1, 3], length: [0.5, 1.0], width: [0.10, 0.20], yaw: [-3.1416, 3.1416]}
  clearance: 0.4
  keep_clear: 0.5
  goal_clearance: 0.35
