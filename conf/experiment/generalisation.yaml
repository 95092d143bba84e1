# @package _global_
# Does shaping help a policy generalise? Train on random layouts (conf/env/randomized.yaml: new obstacles every
# episode), evaluate on the held-out layout family and on ROBOTIS stages 2-4, none of them trained in; the report's
# generalisation table gives train world x eval world -> success, collision, SPL with the main table's statistics.
#   dvc exp run -S experiment=generalisation      (or pipeline.train / pipeline.evaluate / pipeline.report with it)
# report.matrix below: PPO, with and without shaping, on ten seeds. Evaluation runs on the
# batched engine, which tests/envs/test_geometry.py holds to pybullet within 5 mm in every one of these worlds:
# 5 worlds x 2 start modes x 200 episodes per run would take pybullet most of an hour on two cores.
defaults:
  - paper
  - override /env: randomized
experiment_name: generalisation
evaluate:
  worlds: [heldout, turtlebot3_stage2, turtlebot3_stage3, turtlebot3_stage4]
  backend: batched
report:
  out_dir: ${reports_dir}/generalisation
  # PPO with and without the Lyapunov shaping on the default ten seeds (a verdict at the
  # report's family-wise level needs >= 7 seeds a side: see pipeline/report/stats.py, resolvable)
  matrix:
    algo: [ppo]
    shaping: [none, lyapunov]
    seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
