# Parameters of usv_motion_player's nodes: player_node and usv_state_estimator, one entry each. Every parameter has
# its default in the nodes' tables (usv_motion_player/player_params.py, estimator_params.py; listed with meaning and
# range in docs/parameters.md); put here what this installation changes. A world file (config/worlds/) changes them
# per experiment, and run_experiment.py gives each run its bag and duration on top. Pass it with
#   ros2 run usv_motion_player player_node --ros-args --params-file config/usv_motion_player.yaml -p bag_path:=bags/open_sea_ss3
player_node:
  ros__parameters:
    mode: lockstep  # the experiment's; realtime replays on the wall clock
usv_state_estimator:
  ros__parameters:
    mode: lockstep  # the experiment's; realtime on a vessel, beside its IMU and GNSS drivers
