# TurtleBot3 Burger in ROBOTIS "stage 2": a 3.7 m square arena with four cylinders.
# Numbers from ROBOTIS turtlebot3_simulations (turtlebot3_stage_2.world, turtlebot3_square) and
# turtlebot3_machine_learning (environment_stage_2.py, respawnGoal.py). Every number is a config value.
name: turtlebot3_stage2

arena:
  interior: 3.7          # m, square interior side, centred on the origin
  wall_thickness: 0.15   # m, walls centred at ±(interior + thickness) / 2 = ±1.925
  wall_height: 0.25      # m

obstacles:
  radius: 0.15           # m, static cylinders
  height: 0.5            # m
  positions: [[0.6, 0.6], [0.6, -0.6], [-0.6, 0.6], [-0.6, -0.6]]
  # more primitives (envs/geometry.py), each static or moving, e.g.
  #   {kind: box, x: 1.0, y: -1.0, length: 1.0, width: 0.15, yaw: 1.5708}
  #   {kind: circle, x: 1.0, y: 1.0, radius: 0.15, motion: {type: rotate, center: [0, 0], period_s: 40}}
  #   {kind: circle, x: 2.0, y: 2.0, radius: 0.12, motion: {type: waypoints, points: [[2, 2], [1.5, 1]], speed: 0.1}}
  shapes: []

goal:
  reach_distance: 0.20   # m, goal reached when distance < this
  respawn_on_reach: true # ROBOTIS: a new goal and the episode goes on; false: reaching ends the episode
  marker_size: 0.5       # m, red square, visual only
  first: [0.6, 0.0]      # the first goal of every env (ROBOTIS respawnGoal init)
  grid: {low: -1.2, high: 1.2, step: 0.1}   # candidate x, y values
  obstacle_clearance: 0.4  # rejected when |dx| <= 0.4 and |dy| <= 0.4 from an obstacle centre
  origin_clearance: 0.4    # ... or from the origin (the spawn point)
  min_separation: 1.0      # rejected when |dx| < 1 and |dy| < 1 from the previous goal
  exclude_centres: null    # the centres obstacle_clearance applies to; null: the obstacles' centres
  points: null             # a fixed list of goals instead of the grid (ROBOTIS stage 4)

robot:
  radius: 0.105          # m, Burger footprint
  wheel_separation: 0.160
  wheel_radius: 0.033
  v_min: 0.0             # m/s; a0 = -1 maps here
  v_max: 0.22            # m/s; a0 = +1 maps here
  w_max: 2.84            # rad/s; a1 in [-1, 1] maps to [-w_max, w_max]
  spawn: [0.0, 0.0, 0.0] # x, y, yaw
  randomize_spawn: false # true: uniform free position and yaw each episode
  spawn_clearance: 0.35  # m, free space around a random spawn (from obstacle surfaces and walls)

lidar:
  beams: 24              # beam k at yaw + k * 2*pi / beams, counter-clockwise, k = 0 straight ahead
  range_min: 0.12        # m, closer readings are clamped here
  range_max: 3.5         # m, no hit reads range_max
  noise_std: 0.0         # m, Gaussian noise (Gazebo: 0.01); off by default
  mount_offset: 0.0      # m along the robot's x axis (Burger: -0.032); cast from the centre by default
  height: 0.172          # m, beam plane above the floor (pybullet engine)

control_dt: 0.2          # s, one control step (the 5 Hz scan rate)
max_episode_steps: 500   # timeout
collision_range: 0.13    # m, collision when the minimum range is below this

observation:
  obstacle_info: false   # true appends ROBOTIS's min range and its bearing (obs 28 instead of 26)

pybullet:
  env_spacing: 5.0       # m between the arenas of envs sharing one client
  # how the obstacles collide with rays: convex = URDF solids (a cylinder becomes pybullet's convex hull, a box
  # a box; the engine of the committed reports) | mesh = static triangle meshes of their side faces, as the
  # walls: exact for boxes, a `mesh_segments`-gon for circles (0.3 mm from a true circle at 256), with no
  # collision margin, and a faster pybullet step (benchmarks/env_throughput.py --collision convex mesh)
  collision: convex
  mesh_segments: 256

layout:                  # envs/layout.py: random obstacles per env, drawn anew at every episode reset
  randomize: false       # true: on top of env.obstacles, each env draws circles and boxes from these ranges
  stream: train          # train | heldout: separate seed streams (held-out layouts are never trained on)
  circles: {count: [2, 5], radius: [0.10, 0.20]}
  boxes: {count: [0, 2], length: [0.4, 1.0], width: [0.10, 0.20], yaw: [-3.1416, 3.1416]}
  clearance: 0.35        # m between obstacles (bounding circles) and from the walls
  keep_clear: 0.5        # m around the spawn and the first goal
  goal_clearance: 0.35   # m from a goal to the layout's obstacles
  height: 0.5            # m
