# Potential-based shaping (Ng et al. 1999), Phi(s) = -scale * distance to goal:
# r~_t = r_t + gamma * (1 - b_t) * Phi(s'_t) - Phi(s_t), b_t = 1 on collision or goal reached
name: potential
scale: 10.0              # per metre: crossing the arena (~2.5 m) is worth ~25, well below the +200 goal
distance_index: 25       # distance to goal in the 26-d observation
