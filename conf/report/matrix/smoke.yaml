# experiment=smoke: every variant once, so the whole pipeline runs in a few minutes.
seed: [0]
