# python -m pipeline.drive: the trained policy as a ROS 2 node on a TurtleBot3 Burger (README, "On a robot").
# The robot's limits are ROBOTIS's own numbers, each from the file and commit named beside it:
#   [teleop] ROBOTIS-GIT/turtlebot3 042a4e49, turtlebot3_teleop/turtlebot3_teleop/script/teleop_keyboard.py
#   [lds]    ROBOTIS-GIT/hls_lfcd_lds_driver 024d643b, src/hlds_laser_publisher.cpp
name: burger
run_dir: null            # a train run dir: its policy.onnx (default: this config's train.run_dir)
model_uri: null          # or a registered model (models:/lyapnav-<algo>-<shaping>/<version|latest>) from tracking.uri
goal: null               # [x, y] in the odom frame; null: wait for a goal_pose (RViz's 2D Goal Pose)
stamped: false           # cmd_vel as geometry_msgs/TwistStamped (jazzy and later) instead of Twist (humble): [teleop]
                         # publishes Twist on humble, TwistStamped otherwise
stale_s: 0.5             # s of wall time: zero velocity when the last scan or odom is older than this
use_sim_time: false      # true: the node's clock is /clock (Gazebo, ros_world)
record: null             # a folder to write /scan, /odom and /cmd_vel into as a rosbag2 (created; must not exist)
storage: mcap            # the bag's storage plugin: mcap | sqlite3
replay: null             # a rosbag2 folder: run the policy over its scans and odometry, offline, and print where its
                         # actions differ from the recorded ones (python -m pipeline.drive drive.replay=<bag>)
replay_atol: 1.0e-4      # an action differs when |a - recorded| > replay_atol in either component
duration_s: null         # s of wall time to run, then stop (zero, exit 0); null: until SIGINT or SIGTERM
topics: {scan: scan, odom: odom, goal: goal_pose, cmd_vel: cmd_vel}
scan:
  # what a 0.0, negative or NaN sample reads as: range_max (no return: the LDS-01 reports a missing return as 0.0
  # [lds], range / 1000.0 of a zero reading) | range_min (an obstacle there, as ROBOTIS's dqn_environment.py reads a
  # NaN as 0). +inf is always no return, -inf always too close (REP 117)
  invalid_return: range_max
limits:                  # the command is clipped to these whatever env.robot says
  v_max: 0.22            # m/s, |v|: [teleop] BURGER_MAX_LIN_VEL
  w_max: 2.84            # rad/s, |omega|: [teleop] BURGER_MAX_ANG_VEL
