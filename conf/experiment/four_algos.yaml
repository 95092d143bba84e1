# @package _global_
# The shaping study across four algorithms (report.matrix below): PPO, DDPG, TD3 and SAC, each
# with and without the Lyapunov shaping, on the default ten seeds, in the paper's setting (1000 episodes,
# the paper's networks and optimiser for every algorithm). `dvc exp run -S experiment=four_algos`;
# its report goes to reports/four_algos/.
defaults:
  - paper
experiment_name: four_algos
report:
  out_dir: ${reports_dir}/four_algos
  # Every algorithm in conf/algo/, with and without shaping, on the default seeds
  matrix:
    algo: [ppo, ddpg, td3, sac]
    shaping: [none, lyapunov]
    seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
