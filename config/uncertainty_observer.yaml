# Parameters of uncertainty_observer's observer_node. Every parameter has its default in the node's table
# (uncertainty_observer/params.py, listed with its meaning and range in docs/parameters.md); put here what this
# installation changes. A world file (config/worlds/) changes them per experiment. Pass it with
#   ros2 run uncertainty_observer observer_node --ros-args --params-file config/uncertainty_observer.yaml
# On a robot's computer, with the drive's own command latency, for example:
#   observer_node:
#     ros__parameters:
#       mode: realtime
#       command_time: arrival
#       command_delay_s: 0.004
observer_node:
  ros__parameters:
    mode: lockstep  # the experiment's; realtime on a robot
