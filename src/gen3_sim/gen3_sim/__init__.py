"""Kinova Gen3 7-DoF rigid-body dynamics on a moving (ship) base, with per-joint velocity servos; clock master in lockstep."""
