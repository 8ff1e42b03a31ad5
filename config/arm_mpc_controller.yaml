# Parameters of arm_mpc_controller's nodes: mpc_node, ik_node and dls_node, one entry each. Every parameter has its
# default in the nodes' table (arm_mpc_controller/params.py, listed with its meaning and range in docs/parameters.md);
# put here what this installation changes, under the node it is for. A world file (config/worlds/) changes them
# per experiment, and `run_experiment.py` gives each run's own on top. Pass this file with
#   ros2 run arm_mpc_controller mpc_node --ros-args --params-file config/arm_mpc_controller.yaml
# For example, to run the MPC under ros2_kortex's stock joint limits:
#   mpc_node:
#     ros__parameters:
#       u_max: [0.8727, 0.8727, 0.8727, 0.8727, 0.8727, 0.8727, 0.8727]
mpc_node:
  ros__parameters:
    controller: "mpc"  # or mpc_fixed_tm, mpc_true_tm, oracle (the MPC's variants run in this executable)
ik_node:
  ros__parameters:
    controller: "ik"   # the paper's Jacobian-transpose IK
dls_node:
  ros__parameters:
    controller: "dls"  # damped least squares with velocity feed-forward
