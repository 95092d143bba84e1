# experiment=replication: ten seeds disjoint from the default matrix's 0-9
seed: [10, 11, 12, 13, 14, 15, 16, 17, 18, 19]
