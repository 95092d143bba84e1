# TurtleBot3 Burger in ROBOTIS "stage 2" (ROS 1 noetic, the paper's setting): a 3.7 m square arena with four
# cylinders. Every number is a config value; each comment names the upstream file it comes from, all on the noetic
# branches of ROBOTIS-GIT:
#   [sim]  turtlebot3_simulations noetic (e9d809ca), turtlebot3_gazebo/
#   [desc] turtlebot3 noetic, turtlebot3_description/urdf/
#   [ml]   turtlebot3_machine_learning noetic (5df6e0a4), turtlebot3_dqn/
# Values that are the project's own (no upstream counterpart) say so.
name: turtlebot3_stage2

arena:
  interior: 3.7          # m, square interior side, centred on the origin: [sim] models/turtlebot3_square/model.sdf
  wall_thickness: 0.15   # m, walls centred at ±(interior + thickness) / 2 = ±1.925: [sim] turtlebot3_square (4 x 0.15)
  wall_height: 0.5       # m, [sim] turtlebot3_square/model.sdf (size 4 0.15 0.5); render only (every beam hits)

obstacles:                # [sim] worlds/turtlebot3_stage_2.world (models obstacle1-4)
  radius: 0.15           # m, static cylinders
  height: 0.5            # m
  positions: [[0.6, 0.6], [0.6, -0.6], [-0.6, 0.6], [-0.6, -0.6]]
  # more primitives (envs/geometry.py), each static or moving, e.g.
  #   {kind: box, x: 1.0, y: -1.0, length: 1.0, width: 0.15, yaw: 1.5708}
  #   {kind: circle, x: 1.0, y: 1.0, radius: 0.15, motion: {type: rotate, center: [0, 0], period_s: 40}}
  #   {kind: circle, x: 2.0, y: 2.0, radius: 0.12, motion: {type: waypoints, points: [[2, 2], [1.5, 1]], speed: 0.1}}
  shapes: []

goal:
  reach_distance: 0.20   # m, goal reached when distance < this: [ml] src/turtlebot3_dqn/environment_stage_2.py
  # what reaching the goal does: respawn (a new goal, the episode goes on) | end (the episode ends; its reset draws
  # a new goal). [ml] environment_stage_2.py setReward: on get_goalbox, respawnGoal.getPosition(True, delete=True)
  # and done stays False
  on_reach: respawn
  # what follows a collision or a timeout: keep (the next episode chases the same goal) | new (draw one).
  # [ml] environment_stage_2.py reset: reset_simulation, and getPosition() only while initGoal (the first reset)
  on_failure: keep
  marker_size: 0.5       # m, red square, visual only: [ml] src/turtlebot3_dqn/respawnGoal.py (goal_box model.sdf)
  first: [0.6, 0.0]      # the first goal of every env: [ml] respawnGoal.py init_goal_x, init_goal_y
  grid: {low: -1.2, high: 1.2, step: 0.1}   # candidate x, y: [ml] respawnGoal.py random.randrange(-12, 13) / 10
  obstacle_clearance: 0.4  # rejected when |dx| <= 0.4 and |dy| <= 0.4 from an obstacle centre: [ml] respawnGoal.py
  origin_clearance: 0.4    # ... or from the origin (the spawn point): [ml] respawnGoal.py
  min_separation: 1.0      # rejected when |dx| < 1 and |dy| < 1 from the previous goal: [ml] respawnGoal.py
  exclude_centres: null    # the centres obstacle_clearance applies to; null: the obstacles' centres
  points: null             # a fixed list of goals instead of the grid (ROBOTIS stage 4)

robot:
  radius: 0.105          # m, Burger footprint: turtlebot3 noetic turtlebot3_navigation/param/
                         # costmap_common_params_burger.yaml (footprint corners at +-0.105)
  wheel_separation: 0.160  # m, [desc] turtlebot3_burger.gazebo.xacro (diff-drive wheelSeparation)
  wheel_radius: 0.033    # m, [desc] turtlebot3_burger.gazebo.xacro (wheelDiameter 0.066)
  v_min: 0.0             # m/s; a0 = -1 maps here (the project's: ROBOTIS's DQN drives at a fixed 0.15 m/s)
  v_max: 0.22            # m/s; a0 = +1 maps here: turtlebot3 noetic turtlebot3_teleop BURGER_MAX_LIN_VEL
  w_max: 2.84            # rad/s; a1 in [-1, 1] maps to [-w_max, w_max]: turtlebot3_teleop BURGER_MAX_ANG_VEL
  spawn: [0.0, 0.0, 0.0] # x, y, yaw: [sim] launch/turtlebot3_stage_2.launch (x_pos, y_pos 0)
  randomize_spawn: false # true: uniform free position and yaw each episode (the project's option)
  spawn_clearance: 0.35  # m, free space around a random spawn (from obstacle surfaces and walls; the project's)

lidar:                   # [desc] turtlebot3_burger.gazebo.xacro, its samples set to 24 as ROBOTIS's machine-learning
                         # e-manual has it, over min_angle 0 -> max_angle 6.28319 rad
  beams: 24              # counter-clockwise, k = 0 straight ahead
  # the beams' angles: uniform (k * 2 pi / beams, evenly round the circle) | gazebo (Gazebo Classic's ray sensor,
  # min_angle to max_angle inclusive: k * 2 pi / (beams - 1), beam 23 on beam 0); envs.observation.beam_angles.
  # The paper trained in Gazebo, so its policy saw the gazebo layout; reports/lidar_layout/ compares the two
  layout: uniform
  range_min: 0.12        # m, closer readings are clamped here
  range_max: 3.5         # m, no hit reads range_max
  noise_std: 0.0         # m, Gaussian noise (Gazebo: 0.01 in the xacro); off by default
  mount_offset: 0.0      # m along the robot's x axis ([desc] turtlebot3_burger.urdf.xacro scan_joint: -0.032);
                         # cast from the centre by default
  height: 0.172          # m, beam plane above the floor (pybullet engine): [desc] scan_joint z 0.172

control_dt: 0.2          # s, one control step: the scan's 5 Hz update_rate ([desc] turtlebot3_burger.gazebo.xacro)
max_episode_steps: 500   # timeout: [ml] nodes/turtlebot3_dqn_stage_2 (t >= 500: "Time out!!")
collision_range: 0.13    # m, collision when the minimum range is below this: [ml] environment_stage_2.py min_range

observation:
  # true appends ROBOTIS's min range and np.argmin(scan_range), its beam's index 0..beams-1 as a number ([ml]
  # environment_stage_2.py getState: obstacle_min_range, obstacle_angle): obs 28 instead of the paper's 26
  obstacle_info: false

pybullet:
  env_spacing: 5.0       # m between the arenas of envs sharing one client
  # how the obstacles collide with rays: mesh = static triangle meshes of their side faces, as the walls: exact
  # for boxes, a `mesh_segments`-gon for circles (0.3 mm from a true circle at 256), with no collision margin, so
  # it agrees with the batched engine on every beam but exact tangents, and a faster pybullet step | convex = URDF
  # solids (a cylinder becomes pybullet's convex hull, a box a box; the engine of the reports before mesh became
  # the default), whose collision margin misreads grazing beams (benchmarks/env_throughput.py --collision convex mesh)
  collision: mesh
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
