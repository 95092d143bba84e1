# experiment=quick: the paper's setting on three seeds
seed: [0, 1, 2]
