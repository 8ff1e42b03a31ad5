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
    # the vessel's motion, the simulation's ground truth: PoseStamped (frame world)
    pose_topic: /usv/truth/pose
    # ground truth TwistStamped (body velocity, frame usv)
    twist_topic: /usv/truth/twist
    # ground truth AccelStamped (body acceleration, frame usv)
    accel_topic: /usv/truth/accel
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
    # relay_truth: also wait until the measured pose topic has this many subscribers (the controllers')
    min_measured_subscribers: 0
    # bag topics never passed through (e.g. the bag's /usv/imu when the simulated IMU publishes there: one publisher per topic)
    passthrough_exclude: [""]
    # also publish the same samples on the measured topics below, for controllers that read them (the 'ideal' world, and a player used on its own); false where an estimator publishes them ('realistic' world)
    relay_truth: true
    # relay_truth: the controllers' PoseStamped topic
    measured_pose_topic: /usv/pose
    # relay_truth: the controllers' TwistStamped topic
    measured_twist_topic: /usv/twist
    # relay_truth: the controllers' AccelStamped topic
    measured_accel_topic: /usv/accel
    # base-motion gaps longer than this [s] (the sim's base_stale_s) are reported once at start-up with their stamps: the sim holds the base still there and the controllers halt
    gap_warn_s: 0.2

# usv_state_estimator: the vessel's motion from /usv/imu (+ /usv/gnss) for the controllers (every key is declared
# with a description in usv_motion_player/estimator_node.py PARAMS).
usv_state_estimator:
  ros__parameters:
    # lockstep: use the measurements in stamp order across topics (deterministic); realtime: as they arrive
    mode: lockstep
    # IMU input (sensor_msgs/Imu: angular velocity, linear acceleration = specific force, usv axes)
    imu_topic: /usv/imu
    # GNSS input (sensor_msgs/NavSatFix of the antenna); '' = IMU only
    gnss_topic: /usv/gnss
    # geodetic origin of world (lat, lon [deg], height [m]); world = ENU there
    gnss_datum: [63.44, 10.4, 0.0]
    # output: vessel origin pose (PoseStamped, world)
    pose_topic: /usv/pose
    # output: vessel body velocity (TwistStamped, usv)
    twist_topic: /usv/twist
    # output: vessel body acceleration (AccelStamped, usv)
    accel_topic: /usv/accel
    # frame_id of the pose
    world_frame: world
    # frame_id of twist and accel
    body_frame: usv
    # expected IMU rate [Hz]; a measured rate off by more than 20 % is an error in /diagnostics (the filter still uses the real intervals)
    imu_rate_hz: 100.0
    # IMU position in usv [m]
    imu_lever_arm: [0.0, 0.0, 0.0]
    # GNSS antenna position in usv [m]
    gnss_lever_arm: [0.0, 0.0, 0.0]
    # known IMU latency [s]: outputs are extrapolated over it
    imu_latency_s: 0.0
    # known GNSS latency [s]: a fix stamped s is placed at s - latency
    gnss_latency_s: 0.0
    # filter: gyro white noise [rad/s/sqrt(Hz)]
    gyro_noise_density: 0.00012
    # filter: accelerometer white noise [m/s^2/sqrt(Hz)]
    accel_noise_density: 0.0006
    # filter: gyro bias random walk [rad/s/sqrt(s)]
    gyro_bias_random_walk: 1.0e-05
    # filter: accelerometer bias random walk [m/s^2/sqrt(s)]
    accel_bias_random_walk: 0.0001
    # level: roll and pitch from the first specific force, yaw 0; given: initial_rpy
    initial_attitude: level
    # initial roll, pitch, yaw [rad] (initial_attitude 'given')
    initial_rpy: [0.0, 0.0, 0.0]
    # filter: initial attitude sigma [rad]
    initial_attitude_sigma: 0.08726646259971647
    # filter: initial gyro bias sigma [rad/s] (the unit's turn-on bias class)
    initial_gyro_bias_sigma: 0.003490658503988659
    # filter: initial accelerometer bias sigma [m/s^2]; a horizontal bias and a tilt look alike until the deck rotates, so this bounds the tilt the filter may settle on
    initial_accel_bias_sigma: 0.01
    # a fix is never trusted below this sigma [m]
    gnss_sigma_floor: 0.005
    # a fix whose innovation's NIS exceeds this is rejected (3 dof)
    gnss_gate: 100.0
    # without GNSS: rate of the damping pseudo-measurements [Hz]
    free_rate_hz: 1.0
    # without GNSS: sigma of the zero-mean position pseudo-measurement [m]; sets the heave high-pass
    free_position_sigma: 0.05
    # without GNSS: wave accelerations as noise on the gravity vector [m/s^2]
    gravity_sigma: 1.0
    # mean_course: yaw weakly to 0 once a second (world's x is the vessel's mean course); none
    heading_aiding: mean_course
    # sigma of that heading pseudo-measurement [rad]
    heading_sigma: 0.03490658503988659
    # use no measurement until the pose output has this many subscribers (an estimate published before the controller listens is lost to it)
    min_subscribers: 0
    # lockstep: wall seconds an IMU sample waits for the GNSS epoch that covers it before the GNSS is declared absent (until it is heard again)
    lockstep_input_timeout_s: 5.0
    # lockstep: the same wait within this many wall seconds of the first IMU sample (while the graph starts on a busy machine the sim may take seconds to reach the next GNSS epoch; going on without it then would change the run)
    lockstep_startup_timeout_s: 60.0
    # period of /diagnostics [s] (wall)
    diagnostics_period_s: 1.0
    # minimum wall seconds between two warnings of the same kind
    log_throttle_s: 5.0
    # in a GNSS outage: sigma of the pull to the mean position before it [m] (loose: the velocity is well known, dead reckoning first)
    outage_position_sigma: 1.0
    # QoS of the sensor subscriptions: transient_local (reliable; what the sim offers, so none is lost to a late match), reliable (a bag's stream passed through), best_effort (a driver publishing with the sensor-data profile)
    sensor_qos: transient_local
    # corrections reach the published estimate over this time constant [s] (0: at once; a fix then steps the pose every GNSS epoch)
    output_smoothing_s: 0.3
