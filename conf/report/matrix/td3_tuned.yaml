# experiment=td3_tuned: TD3 with and without the Lyapunov shaping on the default ten seeds
algo: [td3]
shaping: [none, lyapunov]
seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
