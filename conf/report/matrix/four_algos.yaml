# experiment=four_algos: every algorithm in conf/algo/, with and without shaping, on the default seeds
algo: [ppo, ddpg, td3, sac]
shaping: [none, lyapunov]
seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
