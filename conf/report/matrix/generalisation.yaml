# experiment=generalisation: PPO with and without the Lyapunov shaping on three seeds
algo: [ppo]
shaping: [none, lyapunov]
seed: [0, 1, 2]
