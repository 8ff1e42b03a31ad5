# Parameters of gen3_sim's sim_node. Every parameter has its default in the node's table (gen3_sim/params.py,
# listed with its meaning and range in docs/parameters.md); put here what this installation changes. A world file
# (config/worlds/) changes them per experiment, and run_experiment.py gives each run its own on top. Pass it with
#   ros2 run gen3_sim sim_node --ros-args --params-file config/gen3_sim.yaml
sim_node:
  ros__parameters:
    # the tick's joint states (100 Hz) on a topic of their own, beside the 1 kHz /joint_states: run_experiment.py
    # wires the controllers to it, as a launch file would remap them
    control_joint_states_topic: /joint_states/control_rate
