"""What every package of the workspace shares, and nothing of the simulator: the Gen3 model (URDF, kinematics,
dynamics, limits, the joint lag), rotations, geodesy, the base-motion samples, the command interfaces' contract,
and the node plumbing (parameters, QoS, stamps, diagnostics, entry points)."""
