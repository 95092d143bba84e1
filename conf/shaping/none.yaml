# No shaping: the baseline. r~_t = r_t
name: none
