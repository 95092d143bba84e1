# @package env.reward
# ROBOTIS turtlebot3_machine_learning stage-2 reward, generalised to continuous turn rates:
#   r_t = round(5 * y(h'), 2) * 2^(d / d0) + 200 * [goal reached] - 150 * [collision]
#   y(h) = 1 - 2|h|/pi,  h' = wrap(h - w * pi/6),  d0 = distance when the goal was spawned.
# ROBOTIS fixes v = 0.15 m/s. With a free v this reward is farmed by stopping while facing the goal
# (up to 10 per step, 5000 per episode, against 200 for a goal): kept for comparison, not the default.
# ROBOTIS replaces the step reward by +200 / -150 on those events; here terms add (difference <= 10).
name: robotis
terms:
  heading: {fn: robotis_heading, weight: 1.0, params: {scale: 5.0, decimals: 2, turn_gain: 0.5235987755982988}}
  goal: {fn: goal_reached, weight: 200.0, params: {}}
  collision: {fn: collision, weight: -150.0, params: {}}
