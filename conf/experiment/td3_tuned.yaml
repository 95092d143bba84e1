# @package _global_
# TD3 tuned to learn the task within the paper's 1000 episodes (report.matrix below: TD3 with and
# without the Lyapunov shaping on the default ten seeds); everything but the two keys below is conf/algo/td3.yaml,
# the paper's DDPG setup. `dvc exp run -S experiment=td3_tuned`; its report goes to reports/td3_tuned/.
#
# Why: in experiment=four_algos (one critic step per vector step of 16 envs, exploration N(0, 0.1)) TD3's seeds
# spread from 0% to 100% success. Their training logs show the failure: within the first 100 episodes the
# policy turns on the spot (both tanh outputs at their bounds, (-1, +1): v = 0, w = w_max), and for the next
# 200-300 episodes every episode is a 500-step time-out with no goal and no collision. Turning on the spot
# earns 0 under the telescoping progress reward, the pessimistic clipped double-Q target makes driving look
# worse, and N(0, 0.1) noise around saturated outputs barely moves the robot, so no new goal reaches the
# buffer. Two changes, each alone not enough on seed 0 (success from the origin, batched-engine evaluation:
# both 100%, updates alone 72.5%, noise alone 60.5%; the four_algos setting 47% in reports/four_algos, pybullet):
# On fresh seeds (experiment=td3_tuned_replication, 10-19) one unshaped seed of ten still stands still for
# its last 900 episodes (0% success) and two more end below 70%: the standstill is rarer, not gone.
defaults:
  - paper
  - override /algo: td3
algo:
  updates_per_step: 2    # two critic steps per vector step: the delayed actor (policy_delay 2) then steps as
                         # often as DDPG's, once per 16 env steps
  algorithm:
    noise:
      std: 0.2           # exploration N(0, 0.2), twice the TD3 paper's, to leave the standstill
experiment_name: td3_tuned
report:
  out_dir: ${reports_dir}/td3_tuned
  # TD3 with and without the Lyapunov shaping on the default ten seeds
  matrix:
    algo: [td3]
    shaping: [none, lyapunov]
    seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
