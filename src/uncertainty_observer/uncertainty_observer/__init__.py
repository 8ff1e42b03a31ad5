"""Online estimation of each joint's first-order time constant T_m with the paper's sliding-mode uncertainty observer."""
