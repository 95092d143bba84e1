# python -m pipeline.ros_world env=<world>: any lyapnav world served as a ROS 2 robot, a light stand-in for Gazebo.
# It publishes scan (as the LDS-01: 360 samples from angle 0 at 1 degree, 0.0 for no return; ROBOTIS-GIT/
# hls_lfcd_lds_driver 024d643b, src/hlds_laser_publisher.cpp), odom and /clock; takes cmd_vel; offers
# reset_simulation, pause_physics and unpause_physics (std_srvs/Empty, Gazebo Classic's names).
name: default
backend: batched         # batched | pybullet: the engine that moves the robot and casts the scan
lockstep: true           # true: one control step per cmd_vel received (time on /clock); false: one per control_dt of
                         # wall time, with the last cmd_vel
stamped: false           # cmd_vel is TwistStamped (jazzy) instead of Twist (humble)
spawn: null              # [x, y, yaw] where the robot starts and reset_simulation puts it; null: env.robot.spawn
republish_s: 1.0         # lockstep: s of wall time without a cmd_vel after which the last state is published again
duration_s: null         # s of wall time to run, then exit 0; null: until SIGINT or SIGTERM
frames: {odom: odom, base: base_footprint, scan: base_scan}
topics: {scan: scan, odom: odom, cmd_vel: cmd_vel, clock: /clock}
