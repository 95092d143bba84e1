# @package env.reward
# Default reward: progress toward the goal, which cannot be farmed.
#   r_t = 5 * (d_{t-1} - d_t) / (v_max * dt) + 200 * [goal reached] - 150 * [collision]
# The progress term telescopes: over any path its sum is 5 * (d_start - d_end) / (v_max * dt), so
# standing still earns 0 and a closed loop earns 0. Compare `reward=robotis`, which can be farmed.
name: progress
terms:
  progress: {fn: progress, weight: 5.0, params: {}}
  goal: {fn: goal_reached, weight: 200.0, params: {}}
  collision: {fn: collision, weight: -150.0, params: {}}
