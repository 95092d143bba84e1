# experiment=generalisation: PPO with and without the Lyapunov shaping on the default ten seeds (a verdict at the
# report's family-wise level needs >= 7 seeds a side: see pipeline/report/stats.py, resolvable)
algo: [ppo]
shaping: [none, lyapunov]
seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
