# The paper's Eqs. 4-5 read as shaping the critic's estimates: rewards are left alone and V_t is
# replaced in the TD error, advantage and TD target by L_t = V_t + eta * (gamma * V_{t+1} * (1 - d_t) - V_t)
name: lyapunov_value
eta: 0.4                 # in [0, 1]
