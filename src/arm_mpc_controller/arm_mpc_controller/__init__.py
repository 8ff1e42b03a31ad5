"""MPC (paper eqs. 5-8, OSQP), Jacobian-transpose and damped-least-squares IK baselines, and the base-motion predictor."""
