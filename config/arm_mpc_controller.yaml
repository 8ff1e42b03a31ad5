# Parameters of the arm_mpc_controller nodes (defaults = the nodes' Param tables in controller_node.py,
# full descriptions there). Pass with --ros-args --params-file config/arm_mpc_controller.yaml.
# The three nodes share every key; only the default `controller` differs.





mpc_node:
  ros__parameters:
    # Control law: ik (Jacobian transpose, the paper's), dls (damped least squares + velocity feed-forw...
    controller: "mpc"
    # lockstep: wait for each tick's inputs (deterministic); realtime: answer each control-tick joint s...
    mode: "lockstep"
    # Control period t_c [s]; ticks are joint states stamped on multiples of it
    t_c: 0.01
    # Prediction horizon N_p [periods]
    N_p: 20
    # Control horizon N_c [periods] (1 <= N_c <= N_p); u held after it (5: bench/sweep.py)
    N_c: 5
    # MPC weight Q on the position error [1/m^2] (bench/sweep.py)
    Q_pos: [8000.0, 8000.0, 8000.0]
    # MPC weight Q on the rotation-vector error [1/rad^2] (bench/sweep.py)
    Q_rot: [4000.0, 4000.0, 4000.0]
    # MPC weight Q on the end-effector velocity error [v; w]
    Q_vel: [20.0, 20.0, 20.0, 5.0, 5.0, 5.0]
    # MPC weight R on the command increments Δu [(s/rad)^2]
    R: [0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05]
    # Small MPC weight on u itself: damps null-space self-motion of the redundant arm
    R_u: [0.001, 0.001, 0.001, 0.001, 0.001, 0.001, 0.001]
    # Joint velocity limits u_max [rad/s] (Gen3 URDF)
    u_max: [1.3963, 1.3963, 1.3963, 1.3963, 1.2218, 1.2218, 1.2218]
    # Joint acceleration limits [rad/s^2]; the command changes by at most a_max·t_c per period (Δu boun...
    a_max: [5.2, 5.2, 5.2, 5.2, 10.0, 10.0, 10.0]
    # OSQP time limit per solve [s]; 0 = none (deterministic lockstep); set e.g. 0.005 in real time
    max_solve_time_s: 0.0
    # OSQP iteration limit per solve
    max_iter: 200
    # OSQP absolute tolerance
    eps_abs: 0.001
    # OSQP relative tolerance
    eps_rel: 0.001
    # Nominal joint time constants T_m [s] (mpc_fixed_tm, and when the observer is absent)
    T_m_nominal: [0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05]
    # Observer T_m below this is clipped [s]
    T_m_min: 0.005
    # Observer T_m above this is clipped [s]
    T_m_max: 1.0
    # Lockstep: the command of tick k uses the observer's T_m of tick k-1, so the controller never waits for the...
    T_m_prior_std: 0.025  # Confidence gate: how far a joint's T_m may be from the nominal [s]; the observer's T_m (std sigma) gets the weight p^2/(p^2 + sigma^2), the nominal the rest
    T_m_previous_tick: true
    # Delay compensation: latency from a command's stamp to the drive acting on it [s]; 0 = none (the realistic world sets 2 ms)
    command_delay_s: 0.0
    # Joint-limit damper: distance kept from each position limit [rad]
    joint_limit_margin: 0.05
    # Joint-limit damper: a joint's command is bounded by (limit -+ margin - q) / this, for every law [s]; 0 = off
    joint_limit_time_s: 0.25
    # Singularity deceleration (MoveIt Servo's; 0 = off): above this condition number of J a command that moves
    # towards the singularity is scaled down, linearly (MoveIt Servo: 17; the Gen3 is at 8.7 in its home posture, and
    # passes 26 at p90 on the open sea, where 17 stalled it)
    singularity_lower_threshold: 0.0
    # Singularity deceleration: the command reaches zero at this condition number (MoveIt Servo: 30)
    singularity_hard_stop_threshold: 0.0
    # Base-motion predictor of mpc / mpc_fixed_tm: ar, hold, cv (constant velocity), ca (constant acceleration, from...)
    predictor: "ar"
    # AR model order (lags per DoF)
    ar_order: 8
    # AR sliding fit window [s]
    ar_window_s: 20.0
    # Grid the base history is resampled on for the AR model [s]
    ar_sample_period_s: 0.02
    # AR refit interval [s]
    ar_refit_interval_s: 1.0
    # AR ridge weight (relative to the normal matrix's mean diagonal)
    ar_ridge: 1.0e-06
    # History needed before the first AR fit [s] (constant velocity until then)
    ar_min_fit_s: 2.0
    # Base velocities over the horizon: twist (AR model of the measured twist) or pose (derivative of t...
    ar_velocity_model: "pose"
    # Circle centre in world [m]
    reference_center_world: [0.0, 0.0, 0.8]
    # Circle radius [m]
    reference_radius: 0.5
    # Circle period [s]
    reference_period: 20.0
    # Circle angle at t = 0 [rad]
    reference_start_angle: 0.0
    # Plate yaw: follow (circle angle + offset) or fixed (offset)
    reference_yaw_mode: "follow"
    # Plate yaw offset [rad]
    reference_yaw_offset: 0.0
    # full: hold the world pose; attitude_only: the circle rides with the vessel's translation
    compensate: "full"
    # base_link position in the usv frame [m] (same as the sim)
    base_offset_xyz: [0.0, 0.0, 0.3]
    # base_link roll-pitch-yaw in the usv frame [rad]
    base_offset_rpy: [0.0, 0.0, 0.0]
    # Secondary task of every law: joint posture at t = 0 the arm's self-motion is steered to (joint_1 ...
    posture_q: [2.493, -1.428, -1.642, 1.632, -1.432, -1.65, -0.973]
    # Gain of that null-space posture task [1/s]; 0 = none (the redundancy then drifts over the cyclic ...
    posture_gain: 1.0
    # Jacobian-transpose IK gain on the position error (u = Jᵀ K e)
    ik_gain_pos: 160.0
    # Jacobian-transpose IK gain on the rotation error
    ik_gain_rot: 60.0
    # Jacobian-transpose IK: also bound each command's change by a_max·t_c, as the MPC's Δu; false: the pape...
    ik_rate_limited: false
    # DLS gain K on the pose error [1/s] (u = Jᵀ(JJᵀ+λ²I)⁻¹(ẋ_ref + K e))
    dls_gain: 15.0
    # DLS damping λ [m]
    dls_damping: 0.02
    # DLS: λ grows as the manipulability falls below this (0 = fixed λ)
    dls_manipulability_threshold: 0.0
    # Joint states in
    joint_states_topic: "/joint_states"
    # Base pose in (PoseStamped, world)
    usv_pose_topic: "/usv/pose"
    # Base twist in (TwistStamped, usv body frame)
    usv_twist_topic: "/usv/twist"
    # Base acceleration in (AccelStamped; checked and counted; the 'ca' predictor uses its linear part)
    usv_accel_topic: "/usv/accel"
    # Observer T_m in (JointState, position = T_m)
    time_constants_topic: "/uncertainty_observer/time_constants"
    base_transient_local: false  # Subscribe to the base topics transient local (true for usv_state_estimator, which offers its estimate so: its first estimates are not lost to a reader that matched late; a volatile publisher, as the player's relay, then does not match)
    time_constants_transient_local: false  # Subscribe to time_constants_topic transient local (true for a publisher that offers it so, as the sim's true T_m; a volatile publisher, as the observer, then does not match)
    # Joint velocity command out (JointState)
    command_topic: "/arm/joint_velocity_command"
    # Reference pose out (PoseStamped, world)
    reference_pose_topic: "/arm/reference_pose"
    # Diagnostics out
    diagnostics_topic: "/diagnostics"
    # What the arm is commanded through (the stamped JointState on command_topic goes out in every case: the observer
    # and the recording read it): joint_velocity (only that), forward_velocity (Float64MultiArray on
    # /<forward_controller_name>/commands, URDF joint order), twist (TwistStamped in tool_frame on
    # twist_command_topic, ros2_kortex's twist controller), joint_trajectory (JointTrajectory of the plan on
    # trajectory_command_topic, ros2_kortex's joint_trajectory_controller)
    command_interface: "joint_velocity"
    # ros2_control forward velocity controller: Float64MultiArray on /<name>/commands (forward_velocity: empty =
    # forward_velocity_controller; joint_velocity: also published there if set)
    forward_controller_name: ""
    # TwistStamped out (command_interface twist)
    twist_command_topic: "/twist_controller/commands"
    # The tool frame the twist is expressed in (its frame_id)
    tool_frame: "end_effector_link"
    # JointTrajectory out (command_interface joint_trajectory)
    trajectory_command_topic: "/joint_trajectory_controller/joint_trajectory"
    # Status code out (std_msgs/Int8; the table: docs/interfaces.md §Status)
    status_topic: "~/status"
    # Wall time a tick waits for T_m / base before going on without it [s]
    lockstep_input_timeout_s: 2.0
    # The same wait before the first tick is answered (the other nodes may still be starting) [s]
    lockstep_startup_timeout_s: 60.0
    # Joint states older than this (sim time behind the newest; wall time in realtime) → zero command [s]
    joint_state_timeout_s: 0.1
    # Base motion older than this (sim time of the tick; wall time in realtime) → zero command [s]
    base_timeout_s: 0.2
    # Wall period of the watchdog / timeout re-check [s]
    watchdog_period_s: 0.05
    # Period of /diagnostics [s]: in sim time while ticks are answered (so a lockstep run's diagnostics...
    diagnostics_period_s: 1.0
    # Bag with the base motion the oracle reads the future from (controller oracle)
    oracle_bag_path: ""
    # The player's start_offset for that bag [s] (sim time 0 = bag-relative time offset)
    oracle_start_offset_s: 0.0
    # Base-motion topic of that bag; empty = the player's default choice
    oracle_base_topic: ""

ik_node:
  ros__parameters:
    # Control law: ik (Jacobian transpose, the paper's), dls (damped least squares + velocity feed-forw...
    controller: "ik"
    # lockstep: wait for each tick's inputs (deterministic); realtime: answer each control-tick joint s...
    mode: "lockstep"
    # Control period t_c [s]; ticks are joint states stamped on multiples of it
    t_c: 0.01
    # Prediction horizon N_p [periods]
    N_p: 20
    # Control horizon N_c [periods] (1 <= N_c <= N_p); u held after it (5: bench/sweep.py)
    N_c: 5
    # MPC weight Q on the position error [1/m^2] (bench/sweep.py)
    Q_pos: [8000.0, 8000.0, 8000.0]
    # MPC weight Q on the rotation-vector error [1/rad^2] (bench/sweep.py)
    Q_rot: [4000.0, 4000.0, 4000.0]
    # MPC weight Q on the end-effector velocity error [v; w]
    Q_vel: [20.0, 20.0, 20.0, 5.0, 5.0, 5.0]
    # MPC weight R on the command increments Δu [(s/rad)^2]
    R: [0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05]
    # Small MPC weight on u itself: damps null-space self-motion of the redundant arm
    R_u: [0.001, 0.001, 0.001, 0.001, 0.001, 0.001, 0.001]
    # Joint velocity limits u_max [rad/s] (Gen3 URDF)
    u_max: [1.3963, 1.3963, 1.3963, 1.3963, 1.2218, 1.2218, 1.2218]
    # Joint acceleration limits [rad/s^2]; the command changes by at most a_max·t_c per period (Δu boun...
    a_max: [5.2, 5.2, 5.2, 5.2, 10.0, 10.0, 10.0]
    # OSQP time limit per solve [s]; 0 = none (deterministic lockstep); set e.g. 0.005 in real time
    max_solve_time_s: 0.0
    # OSQP iteration limit per solve
    max_iter: 200
    # OSQP absolute tolerance
    eps_abs: 0.001
    # OSQP relative tolerance
    eps_rel: 0.001
    # Nominal joint time constants T_m [s] (mpc_fixed_tm, and when the observer is absent)
    T_m_nominal: [0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05]
    # Observer T_m below this is clipped [s]
    T_m_min: 0.005
    # Observer T_m above this is clipped [s]
    T_m_max: 1.0
    # Lockstep: the command of tick k uses the observer's T_m of tick k-1, so the controller never waits for the...
    T_m_prior_std: 0.025  # Confidence gate: how far a joint's T_m may be from the nominal [s]; the observer's T_m (std sigma) gets the weight p^2/(p^2 + sigma^2), the nominal the rest
    T_m_previous_tick: true
    # Delay compensation: latency from a command's stamp to the drive acting on it [s]; 0 = none (the realistic world sets 2 ms)
    command_delay_s: 0.0
    # Joint-limit damper: distance kept from each position limit [rad]
    joint_limit_margin: 0.05
    # Joint-limit damper: a joint's command is bounded by (limit -+ margin - q) / this, for every law [s]; 0 = off
    joint_limit_time_s: 0.25
    # Singularity deceleration (MoveIt Servo's; 0 = off): above this condition number of J a command that moves
    # towards the singularity is scaled down, linearly (MoveIt Servo: 17; the Gen3 is at 8.7 in its home posture, and
    # passes 26 at p90 on the open sea, where 17 stalled it)
    singularity_lower_threshold: 0.0
    # Singularity deceleration: the command reaches zero at this condition number (MoveIt Servo: 30)
    singularity_hard_stop_threshold: 0.0
    # Base-motion predictor of mpc / mpc_fixed_tm: ar, hold, cv (constant velocity), ca (constant acceleration, from...)
    predictor: "ar"
    # AR model order (lags per DoF)
    ar_order: 8
    # AR sliding fit window [s]
    ar_window_s: 20.0
    # Grid the base history is resampled on for the AR model [s]
    ar_sample_period_s: 0.02
    # AR refit interval [s]
    ar_refit_interval_s: 1.0
    # AR ridge weight (relative to the normal matrix's mean diagonal)
    ar_ridge: 1.0e-06
    # History needed before the first AR fit [s] (constant velocity until then)
    ar_min_fit_s: 2.0
    # Base velocities over the horizon: twist (AR model of the measured twist) or pose (derivative of t...
    ar_velocity_model: "pose"
    # Circle centre in world [m]
    reference_center_world: [0.0, 0.0, 0.8]
    # Circle radius [m]
    reference_radius: 0.5
    # Circle period [s]
    reference_period: 20.0
    # Circle angle at t = 0 [rad]
    reference_start_angle: 0.0
    # Plate yaw: follow (circle angle + offset) or fixed (offset)
    reference_yaw_mode: "follow"
    # Plate yaw offset [rad]
    reference_yaw_offset: 0.0
    # full: hold the world pose; attitude_only: the circle rides with the vessel's translation
    compensate: "full"
    # base_link position in the usv frame [m] (same as the sim)
    base_offset_xyz: [0.0, 0.0, 0.3]
    # base_link roll-pitch-yaw in the usv frame [rad]
    base_offset_rpy: [0.0, 0.0, 0.0]
    # Secondary task of every law: joint posture at t = 0 the arm's self-motion is steered to (joint_1 ...
    posture_q: [2.493, -1.428, -1.642, 1.632, -1.432, -1.65, -0.973]
    # Gain of that null-space posture task [1/s]; 0 = none (the redundancy then drifts over the cyclic ...
    posture_gain: 1.0
    # Jacobian-transpose IK gain on the position error (u = Jᵀ K e)
    ik_gain_pos: 160.0
    # Jacobian-transpose IK gain on the rotation error
    ik_gain_rot: 60.0
    # Jacobian-transpose IK: also bound each command's change by a_max·t_c, as the MPC's Δu; false: the pape...
    ik_rate_limited: false
    # DLS gain K on the pose error [1/s] (u = Jᵀ(JJᵀ+λ²I)⁻¹(ẋ_ref + K e))
    dls_gain: 15.0
    # DLS damping λ [m]
    dls_damping: 0.02
    # DLS: λ grows as the manipulability falls below this (0 = fixed λ)
    dls_manipulability_threshold: 0.0
    # Joint states in
    joint_states_topic: "/joint_states"
    # Base pose in (PoseStamped, world)
    usv_pose_topic: "/usv/pose"
    # Base twist in (TwistStamped, usv body frame)
    usv_twist_topic: "/usv/twist"
    # Base acceleration in (AccelStamped; checked and counted; the 'ca' predictor uses its linear part)
    usv_accel_topic: "/usv/accel"
    # Observer T_m in (JointState, position = T_m)
    time_constants_topic: "/uncertainty_observer/time_constants"
    base_transient_local: false  # Subscribe to the base topics transient local (true for usv_state_estimator, which offers its estimate so: its first estimates are not lost to a reader that matched late; a volatile publisher, as the player's relay, then does not match)
    time_constants_transient_local: false  # Subscribe to time_constants_topic transient local (true for a publisher that offers it so, as the sim's true T_m; a volatile publisher, as the observer, then does not match)
    # Joint velocity command out (JointState)
    command_topic: "/arm/joint_velocity_command"
    # Reference pose out (PoseStamped, world)
    reference_pose_topic: "/arm/reference_pose"
    # Diagnostics out
    diagnostics_topic: "/diagnostics"
    # What the arm is commanded through (the stamped JointState on command_topic goes out in every case: the observer
    # and the recording read it): joint_velocity (only that), forward_velocity (Float64MultiArray on
    # /<forward_controller_name>/commands, URDF joint order), twist (TwistStamped in tool_frame on
    # twist_command_topic, ros2_kortex's twist controller), joint_trajectory (JointTrajectory of the plan on
    # trajectory_command_topic, ros2_kortex's joint_trajectory_controller)
    command_interface: "joint_velocity"
    # ros2_control forward velocity controller: Float64MultiArray on /<name>/commands (forward_velocity: empty =
    # forward_velocity_controller; joint_velocity: also published there if set)
    forward_controller_name: ""
    # TwistStamped out (command_interface twist)
    twist_command_topic: "/twist_controller/commands"
    # The tool frame the twist is expressed in (its frame_id)
    tool_frame: "end_effector_link"
    # JointTrajectory out (command_interface joint_trajectory)
    trajectory_command_topic: "/joint_trajectory_controller/joint_trajectory"
    # Status code out (std_msgs/Int8; the table: docs/interfaces.md §Status)
    status_topic: "~/status"
    # Wall time a tick waits for T_m / base before going on without it [s]
    lockstep_input_timeout_s: 2.0
    # The same wait before the first tick is answered (the other nodes may still be starting) [s]
    lockstep_startup_timeout_s: 60.0
    # Joint states older than this (sim time behind the newest; wall time in realtime) → zero command [s]
    joint_state_timeout_s: 0.1
    # Base motion older than this (sim time of the tick; wall time in realtime) → zero command [s]
    base_timeout_s: 0.2
    # Wall period of the watchdog / timeout re-check [s]
    watchdog_period_s: 0.05
    # Period of /diagnostics [s]: in sim time while ticks are answered (so a lockstep run's diagnostics...
    diagnostics_period_s: 1.0
    # Bag with the base motion the oracle reads the future from (controller oracle)
    oracle_bag_path: ""
    # The player's start_offset for that bag [s] (sim time 0 = bag-relative time offset)
    oracle_start_offset_s: 0.0
    # Base-motion topic of that bag; empty = the player's default choice
    oracle_base_topic: ""

dls_node:
  ros__parameters:
    # Control law: ik (Jacobian transpose, the paper's), dls (damped least squares + velocity feed-forw...
    controller: "dls"
    # lockstep: wait for each tick's inputs (deterministic); realtime: answer each control-tick joint s...
    mode: "lockstep"
    # Control period t_c [s]; ticks are joint states stamped on multiples of it
    t_c: 0.01
    # Prediction horizon N_p [periods]
    N_p: 20
    # Control horizon N_c [periods] (1 <= N_c <= N_p); u held after it (5: bench/sweep.py)
    N_c: 5
    # MPC weight Q on the position error [1/m^2] (bench/sweep.py)
    Q_pos: [8000.0, 8000.0, 8000.0]
    # MPC weight Q on the rotation-vector error [1/rad^2] (bench/sweep.py)
    Q_rot: [4000.0, 4000.0, 4000.0]
    # MPC weight Q on the end-effector velocity error [v; w]
    Q_vel: [20.0, 20.0, 20.0, 5.0, 5.0, 5.0]
    # MPC weight R on the command increments Δu [(s/rad)^2]
    R: [0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05]
    # Small MPC weight on u itself: damps null-space self-motion of the redundant arm
    R_u: [0.001, 0.001, 0.001, 0.001, 0.001, 0.001, 0.001]
    # Joint velocity limits u_max [rad/s] (Gen3 URDF)
    u_max: [1.3963, 1.3963, 1.3963, 1.3963, 1.2218, 1.2218, 1.2218]
    # Joint acceleration limits [rad/s^2]; the command changes by at most a_max·t_c per period (Δu boun...
    a_max: [5.2, 5.2, 5.2, 5.2, 10.0, 10.0, 10.0]
    # OSQP time limit per solve [s]; 0 = none (deterministic lockstep); set e.g. 0.005 in real time
    max_solve_time_s: 0.0
    # OSQP iteration limit per solve
    max_iter: 200
    # OSQP absolute tolerance
    eps_abs: 0.001
    # OSQP relative tolerance
    eps_rel: 0.001
    # Nominal joint time constants T_m [s] (mpc_fixed_tm, and when the observer is absent)
    T_m_nominal: [0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05]
    # Observer T_m below this is clipped [s]
    T_m_min: 0.005
    # Observer T_m above this is clipped [s]
    T_m_max: 1.0
    # Lockstep: the command of tick k uses the observer's T_m of tick k-1, so the controller never waits for the...
    T_m_prior_std: 0.025  # Confidence gate: how far a joint's T_m may be from the nominal [s]; the observer's T_m (std sigma) gets the weight p^2/(p^2 + sigma^2), the nominal the rest
    T_m_previous_tick: true
    # Delay compensation: latency from a command's stamp to the drive acting on it [s]; 0 = none (the realistic world sets 2 ms)
    command_delay_s: 0.0
    # Joint-limit damper: distance kept from each position limit [rad]
    joint_limit_margin: 0.05
    # Joint-limit damper: a joint's command is bounded by (limit -+ margin - q) / this, for every law [s]; 0 = off
    joint_limit_time_s: 0.25
    # Singularity deceleration (MoveIt Servo's; 0 = off): above this condition number of J a command that moves
    # towards the singularity is scaled down, linearly (MoveIt Servo: 17; the Gen3 is at 8.7 in its home posture, and
    # passes 26 at p90 on the open sea, where 17 stalled it)
    singularity_lower_threshold: 0.0
    # Singularity deceleration: the command reaches zero at this condition number (MoveIt Servo: 30)
    singularity_hard_stop_threshold: 0.0
    # Base-motion predictor of mpc / mpc_fixed_tm: ar, hold, cv (constant velocity), ca (constant acceleration, from...)
    predictor: "ar"
    # AR model order (lags per DoF)
    ar_order: 8
    # AR sliding fit window [s]
    ar_window_s: 20.0
    # Grid the base history is resampled on for the AR model [s]
    ar_sample_period_s: 0.02
    # AR refit interval [s]
    ar_refit_interval_s: 1.0
    # AR ridge weight (relative to the normal matrix's mean diagonal)
    ar_ridge: 1.0e-06
    # History needed before the first AR fit [s] (constant velocity until then)
    ar_min_fit_s: 2.0
    # Base velocities over the horizon: twist (AR model of the measured twist) or pose (derivative of t...
    ar_velocity_model: "pose"
    # Circle centre in world [m]
    reference_center_world: [0.0, 0.0, 0.8]
    # Circle radius [m]
    reference_radius: 0.5
    # Circle period [s]
    reference_period: 20.0
    # Circle angle at t = 0 [rad]
    reference_start_angle: 0.0
    # Plate yaw: follow (circle angle + offset) or fixed (offset)
    reference_yaw_mode: "follow"
    # Plate yaw offset [rad]
    reference_yaw_offset: 0.0
    # full: hold the world pose; attitude_only: the circle rides with the vessel's translation
    compensate: "full"
    # base_link position in the usv frame [m] (same as the sim)
    base_offset_xyz: [0.0, 0.0, 0.3]
    # base_link roll-pitch-yaw in the usv frame [rad]
    base_offset_rpy: [0.0, 0.0, 0.0]
    # Secondary task of every law: joint posture at t = 0 the arm's self-motion is steered to (joint_1 ...
    posture_q: [2.493, -1.428, -1.642, 1.632, -1.432, -1.65, -0.973]
    # Gain of that null-space posture task [1/s]; 0 = none (the redundancy then drifts over the cyclic ...
    posture_gain: 1.0
    # Jacobian-transpose IK gain on the position error (u = Jᵀ K e)
    ik_gain_pos: 160.0
    # Jacobian-transpose IK gain on the rotation error
    ik_gain_rot: 60.0
    # Jacobian-transpose IK: also bound each command's change by a_max·t_c, as the MPC's Δu; false: the pape...
    ik_rate_limited: false
    # DLS gain K on the pose error [1/s] (u = Jᵀ(JJᵀ+λ²I)⁻¹(ẋ_ref + K e))
    dls_gain: 15.0
    # DLS damping λ [m]
    dls_damping: 0.02
    # DLS: λ grows as the manipulability falls below this (0 = fixed λ)
    dls_manipulability_threshold: 0.0
    # Joint states in
    joint_states_topic: "/joint_states"
    # Base pose in (PoseStamped, world)
    usv_pose_topic: "/usv/pose"
    # Base twist in (TwistStamped, usv body frame)
    usv_twist_topic: "/usv/twist"
    # Base acceleration in (AccelStamped; checked and counted; the 'ca' predictor uses its linear part)
    usv_accel_topic: "/usv/accel"
    # Observer T_m in (JointState, position = T_m)
    time_constants_topic: "/uncertainty_observer/time_constants"
    base_transient_local: false  # Subscribe to the base topics transient local (true for usv_state_estimator, which offers its estimate so: its first estimates are not lost to a reader that matched late; a volatile publisher, as the player's relay, then does not match)
    time_constants_transient_local: false  # Subscribe to time_constants_topic transient local (true for a publisher that offers it so, as the sim's true T_m; a volatile publisher, as the observer, then does not match)
    # Joint velocity command out (JointState)
    command_topic: "/arm/joint_velocity_command"
    # Reference pose out (PoseStamped, world)
    reference_pose_topic: "/arm/reference_pose"
    # Diagnostics out
    diagnostics_topic: "/diagnostics"
    # What the arm is commanded through (the stamped JointState on command_topic goes out in every case: the observer
    # and the recording read it): joint_velocity (only that), forward_velocity (Float64MultiArray on
    # /<forward_controller_name>/commands, URDF joint order), twist (TwistStamped in tool_frame on
    # twist_command_topic, ros2_kortex's twist controller), joint_trajectory (JointTrajectory of the plan on
    # trajectory_command_topic, ros2_kortex's joint_trajectory_controller)
    command_interface: "joint_velocity"
    # ros2_control forward velocity controller: Float64MultiArray on /<name>/commands (forward_velocity: empty =
    # forward_velocity_controller; joint_velocity: also published there if set)
    forward_controller_name: ""
    # TwistStamped out (command_interface twist)
    twist_command_topic: "/twist_controller/commands"
    # The tool frame the twist is expressed in (its frame_id)
    tool_frame: "end_effector_link"
    # JointTrajectory out (command_interface joint_trajectory)
    trajectory_command_topic: "/joint_trajectory_controller/joint_trajectory"
    # Status code out (std_msgs/Int8; the table: docs/interfaces.md §Status)
    status_topic: "~/status"
    # Wall time a tick waits for T_m / base before going on without it [s]
    lockstep_input_timeout_s: 2.0
    # The same wait before the first tick is answered (the other nodes may still be starting) [s]
    lockstep_startup_timeout_s: 60.0
    # Joint states older than this (sim time behind the newest; wall time in realtime) → zero command [s]
    joint_state_timeout_s: 0.1
    # Base motion older than this (sim time of the tick; wall time in realtime) → zero command [s]
    base_timeout_s: 0.2
    # Wall period of the watchdog / timeout re-check [s]
    watchdog_period_s: 0.05
    # Period of /diagnostics [s]: in sim time while ticks are answered (so a lockstep run's diagnostics...
    diagnostics_period_s: 1.0
    # Bag with the base motion the oracle reads the future from (controller oracle)
    oracle_bag_path: ""
    # The player's start_offset for that bag [s] (sim time 0 = bag-relative time offset)
    oracle_start_offset_s: 0.0
    # Base-motion topic of that bag; empty = the player's default choice
    oracle_base_topic: ""
