# experiment=td3_tuned_replication: td3_tuned's matrix on ten seeds disjoint from its 0-9
algo: [td3]
shaping: [none, lyapunov]
seed: [10, 11, 12, 13, 14, 15, 16, 17, 18, 19]
