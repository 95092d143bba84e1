# Lyapunov reward shaping, the paper's Eq. 3 as the authors' poster applies it to the rewards that
# feed PPO's advantages and DDPG's TD targets: r~_t = r_t + eta * (gamma * r_{t+1} * (1 - d_t) - r_t)
name: lyapunov
eta: 0.4                 # in [0, 1]; paper, Table 1
