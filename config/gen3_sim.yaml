# Parameters of gen3_sim's sim_node (defaults; descriptions are the node's own, see sim_node.PARAMS).
sim_node:
  ros__parameters:
    # lockstep: sim waits for each tick's command and base samples (deterministic); realtime: a wall timer steps the physics, late commands are counted as deadline misses
    mode: lockstep
    # topics: base motion (the truth) from pose_topic, twist_topic, accel_topic; builtin: sinusoids below
    base_motion_source: topics
    # in lockstep, wait for the command stamped t_k before integrating (false: free-run without a controller)
    lockstep_wait_for_command: true
    # wall seconds without progress before the tick's last joint state and /clock are re-published (a late joiner then answers)
    lockstep_resend_s: 0.2
    # wall seconds to wait for a required input before proceeding without it (counted)
    lockstep_input_timeout_s: 5.0
    # lockstep: tick 0 waits until /joint_states has this many subscribers and the end-effector pose one (0: start at once; run_experiment sets 3)
    lockstep_min_subscribers: 0
    # if set, tick 0 also waits for a message (std_msgs/Empty, transient local) on this topic; run_experiment.py sets it and sends the message once its recorder's subscriptions are matched to the sim's publishers ('' = no gate)
    start_gate_topic: ""
    # the same wait for tick 0, before any command was heard (the other nodes may still be starting)
    lockstep_startup_timeout_s: 60.0
    # q at t = 0 [rad], joint_1..joint_7
    initial_joint_positions: [2.493, -1.428, -1.642, 1.632, -1.432, -1.65, -0.973]
    # physics step [s] (the Gen3's 1 kHz joint loop)
    physics_dt: 0.001
    # t_c [s]: lockstep tick; a multiple of physics_dt
    control_period: 0.01
    # period of /joint_states [s]; a multiple of physics_dt, in lockstep dividing t_c (realtime: any multiple, e.g. 0.004 for 250 Hz)
    joint_state_period: 0.001
    # realtime: stamp of the first joint-state sample [s]; a sample between two physics steps carries the state interpolated to its stamp
    joint_state_phase_s: 0.0
    # realtime: each joint-state stamp jitters uniformly by +- this [s] (drawn with noise_seed, its own stream; never out of order)
    joint_state_jitter_s: 0.0
    # realtime: each joint-state sample is dropped (not published) with this probability (drawn with noise_seed)
    joint_state_drop_probability: 0.0
    # nominal servo time constant per joint at q_home [s] (gain law: dynamics.py)
    T_m: [0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05]
    # slow pole of the servo's integrator [s] (> T_m); it trims steady disturbances
    servo_T_i: 1.0
    # reflected rotor inertia per joint [kg m^2] (model.ARMATURE explains it)
    armature: [0.1, 0.1, 0.1, 0.1, 0.03, 0.03, 0.03]
    # near a position limit the command is cut to (limit - q)/soft_limit_time [s]
    soft_limit_time: 0.1
    # servo adds the upright, still-base gravity torque (as the real arm)
    gravity_compensation: true
    # sim seconds without a command (of the command_interface) after which the servo brings joints to rest
    command_timeout_s: 0.1
    # base_link position in usv [m]
    base_offset_xyz: [0.0, 0.0, 0.3]
    # base_link roll, pitch, yaw in usv [rad]
    base_offset_rpy: [0.0, 0.0, 0.0]
    # sim seconds past the newest base sample after which the base is held still (flagged)
    base_stale_s: 0.2
    # builtin motion amplitude of x, y, z [m], roll, pitch, yaw [rad]
    builtin_amplitudes: [0.0, 0.0, 0.05, 0.03, 0.02, 0.0]
    # builtin motion periods [s]
    builtin_periods: [8.0, 8.0, 5.0, 6.0, 7.0, 10.0]
    # builtin motion phases [rad]
    builtin_phases: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # joint position measurement noise std [rad]
    noise_position_std: 0.0
    # joint velocity measurement noise std [rad/s]
    noise_velocity_std: 0.0
    # seed of the measurement noise (encoders and hull sensors)
    noise_seed: 0
    # stop and exit 0 at this sim time [s]; 0 = run forever
    duration_s: 0.0
    # at duration_s, wall seconds to wait until every reader acknowledged every message before exiting (a lagging reader's lost samples are re-sent only with a heartbeat)
    final_ack_timeout_s: 10.0
    # publish the live view for Foxglove / RViz: /robot_description, /viz/markers and /tf where tf2_msgs is installed
    visualization: false
    # rate of the live view's /tf and markers [Hz]
    visualization_rate_hz: 20.0
    # sim seconds between /diagnostics
    diagnostics_period_s: 1.0
    # minimum wall seconds between two warnings of the same kind
    log_throttle_s: 2.0
    # the vessel's true pose (PoseStamped, world): the simulation's ground truth, from the player
    pose_topic: /usv/truth/pose
    # the vessel's true body velocity (TwistStamped, usv)
    twist_topic: /usv/truth/twist
    # the vessel's true body acceleration (AccelStamped, usv)
    accel_topic: /usv/truth/accel
    # joint velocity command input (JointState name+velocity)
    command_topic: /arm/joint_velocity_command
    # joint_velocity: from command_topic; forward_velocity, twist, joint_trajectory: from that interface's topic below (command_topic's JointState stays lockstep's token)
    command_interface: joint_velocity
    # forward_velocity input (std_msgs/Float64MultiArray: 7 joint velocities [rad/s], joint_1..joint_7)
    forward_command_topic: /forward_velocity_controller/commands
    # twist input (geometry_msgs/TwistStamped: velocity of the end_effector_link origin [m/s] and angular velocity [rad/s], in end_effector_link axes, relative to base_link; frame_id end_effector_link or '')
    twist_command_topic: /twist_controller/commands
    # joint_trajectory input (trajectory_msgs/JointTrajectory: all 7 joints, positions and velocities; header.stamp = start, 0 = on arrival)
    trajectory_command_topic: /joint_trajectory_controller/joint_trajectory
    # twist: the robot takes the newest twist at this rate and holds it [Hz] (Kinova's high-level API: about 40 Hz)
    twist_rate_hz: 40.0
    # twist: lambda of the robot's conversion u = J^T (J J^T + lambda^2 I)^-1 xdot (a model: Kinova does not publish its own)
    twist_damping: 0.01
    # joint_trajectory: K_p [1/s] of the drive's command qdot_d + K_p (q_d - q) (a modelling choice, 1/(4 T_m): critically damped with the 50 ms lag; Kinova does not publish its position loop)
    trajectory_position_gain: 5.0
    # joint states output
    joint_states_topic: /joint_states
    # the joint state of each control tick again, for the controllers (they need one per tick; see README "Design decisions"); realtime: every round(t_c / joint_state_period)-th published sample
    control_joint_states_topic: /joint_states/control_rate
    # true end-effector pose in world output
    ee_pose_topic: /arm/end_effector_pose
    # true T_m output (JointState, frame 'T_m')
    true_time_constants_topic: /gen3_sim/true_time_constants
    # diagnostics output
    diagnostics_topic: /diagnostics
    # sim clock output
    clock_topic: /clock
    # joint encoders: the reported position is quantised to this [rad] (0 = exact)
    encoder_resolution_rad: 0.0
    # joint encoders: the reported velocity is the exact one (+ noise) or the 'difference' of consecutive quantised positions over joint_state_period (+ noise)
    encoder_velocity_source: exact
    # simulate the hull IMU and publish sensor_msgs/Imu on imu_topic
    imu_enabled: false
    # hull IMU output (sensor_msgs/Imu: rates and specific force, no orientation)
    imu_topic: /usv/imu
    # frame_id of the IMU messages (axes of usv, at imu_lever_arm)
    imu_frame: imu_link
    # IMU output rate [Hz]
    imu_rate_hz: 100.0
    # IMU latency: a sample measured at m is stamped and published at m + latency [s]
    imu_latency_s: 0.0
    # measurement time of the first IMU sample [s] (off the control grid if not a multiple of t_c)
    imu_phase_s: 0.0
    # IMU position in usv [m]
    imu_lever_arm: [0.0, 0.0, 0.0]
    # gyro white noise [rad/s/sqrt(Hz)]
    imu_gyro_noise_density: 0.0
    # gyro bias random walk [rad/s/sqrt(s)]
    imu_gyro_bias_random_walk: 0.0
    # gyro turn-on bias sigma [rad/s], drawn once per axis
    imu_gyro_turn_on_bias: 0.0
    # gyro scale-factor error sigma [-], drawn once per axis
    imu_gyro_scale_factor: 0.0
    # accelerometer white noise [m/s^2/sqrt(Hz)]
    imu_accel_noise_density: 0.0
    # accelerometer bias random walk [m/s^2/sqrt(s)]
    imu_accel_bias_random_walk: 0.0
    # accelerometer turn-on bias sigma [m/s^2]
    imu_accel_turn_on_bias: 0.0
    # accelerometer scale-factor error sigma [-]
    imu_accel_scale_factor: 0.0
    # simulate the RTK GNSS receiver and publish sensor_msgs/NavSatFix on gnss_topic
    gnss_enabled: false
    # GNSS output (sensor_msgs/NavSatFix of the antenna; status -1 = no fix)
    gnss_topic: /usv/gnss
    # frame_id of the GNSS messages
    gnss_frame: gnss_antenna
    # GNSS output rate [Hz] (no-fix epochs included)
    gnss_rate_hz: 10.0
    # GNSS latency: a fix measured at m is stamped and published at m + latency [s]
    gnss_latency_s: 0.0
    # measurement time of the first GNSS epoch [s]
    gnss_phase_s: 0.0
    # antenna position in usv [m]
    gnss_lever_arm: [0.0, 0.0, 0.0]
    # GNSS position noise sigma, east and north [m]
    gnss_sigma_horizontal: 0.0
    # GNSS position noise sigma, up [m]
    gnss_sigma_vertical: 0.0
    # GNSS outages as [start, end, start, end, ...] of sim time [s] (no fix inside; [0, 0] = none)
    gnss_dropouts_s: [0.0, 0.0]
    # geodetic origin of world (latitude, longitude [deg], ellipsoidal height [m]); world x = east, y = north, z = up there
    gnss_datum: [63.44, 10.4, 0.0]
    # transport delay from a command to the drive [s] (Kortex low-level path)
    command_delay_s: 0.0
    # uniform jitter of that delay, +- [s] (<= the delay)
    command_jitter_s: 0.0
    # > 0: Kinova's high-level path, the robot takes the newest command every period [s] (0.025 for its 40 Hz) and holds it
    command_hold_period_s: 0.0
    # first sample instant of that path, and of the twist interface's hold [s]
    command_hold_phase_s: 0.0
    # payload on the flange the model lacks [kg] (the landing plate and mount; the Gen3 carries up to 4 kg)
    payload_mass: 0.0
    # its centre of mass in end_effector_link [m]
    payload_com: [0.0, 0.0, 0.0]
    # its inertia: a disc of this radius about the tool z axis [m]
    payload_radius: 0.0
    # each joint's armature is the model's times 1 + U(-e, e), drawn with plant_seed
    armature_error: 0.0
    # each link's mass and inertia: the model's times 1 + U(-e, e), drawn with plant_seed
    link_mass_error: 0.0
    # seed of the plant's drawn errors (armature, link masses) and of the command jitter
    plant_seed: 0
    # Coulomb friction per joint [N m] (the servo does not know it)
    friction_coulomb: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # static (breakaway) friction per joint [N m]; above Coulomb: a Stribeck dip (0 or = Coulomb: none)
    friction_static: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # viscous friction per joint [N m s/rad]
    friction_viscous: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # Stribeck velocity [rad/s]
    friction_stribeck_velocity: 0.01
    # velocity over which the Coulomb sign is smoothed [rad/s]
    friction_smoothing_velocity: 0.001
    # what the drive enforces on the command: urdf (its velocity limits) or kortex_driver (ros2_kortex's joint_limits.yaml: 0.8727 rad/s, 1 / 10 rad/s^2)
    limits_profile: urdf
    # sim seconds between two computations of the true T_m (it follows the pose; about 1 ms of CPU each)
    true_time_constants_period_s: 0.05
