# usv_motion_player: player_node parameters (defaults; every key is declared with a description in
# usv_motion_player/player_node.py PARAMS). bag_path must be set, e.g. bags/open_sea_ss3.
player_node:
  ros__parameters:
    # rosbag2 directory or .mcap file to replay (required)
    bag_path: ''
    # bag topic holding the base motion; '' = found by type (PoseStamped > Odometry > Imu)
    base_topic: ''
    # Imu-only bags: 'zero' translation, or 'highpass' (MRU-style heave estimate)
    imu_translation: zero
    # Odometry bags: remove the mean drift and heading (world = C_h)
    odom_remove_drift: true
    # 'lockstep' (follow the sim's /clock) or 'realtime' (wall clock)
    mode: lockstep
    # realtime mode: publish /clock as the clock master
    publish_clock: true
    # realtime mode: pace the replay by the sim's /clock instead of the wall clock (run_experiment sets true)
    follow_clock: false
    # lockstep: publish samples stamped up to clock + lookahead_s (>= t_c + one bag period)
    lookahead_s: 0.05
    # resample base motion at this rate [Hz] (interpolated); 0 = the bag's own samples
    publish_rate: 0.0
    # playback speed factor (real time only; sim time = bag time / rate)
    rate: 1.0
    # skip this much of the bag [s]; sim time 0 is the first sample after it
    start_offset_s: 0.0
    # replay the bag again when it ends (sim time continuous)
    loop: false
    # stop after this much sim time [s]; 0 = the bag's length (or forever with loop)
    duration_s: 0.0
    # lockstep: publish nothing until the pose topic has this many subscribers (run_experiment sets 3: sim, controller, recorder)
    min_subscribers: 0
    # also replay the bag's other topics (serialized, re-stamped)
    passthrough: true
    # output PoseStamped topic (frame world)
    pose_topic: /usv/pose
    # output TwistStamped topic (frame usv)
    twist_topic: /usv/twist
    # output AccelStamped topic (frame usv)
    accel_topic: /usv/accel
    # clock topic (heard in lockstep, published in realtime)
    clock_topic: /clock
    # frame_id of the pose
    world_frame: world
    # frame_id of twist and accel
    body_frame: usv
    # realtime: publishing timer period [s] (wall)
    timer_period_s: 0.002
    # period of the /diagnostics status [s] (wall)
    diagnostics_period_s: 1.0
