# Parameters of gen3_sim's sim_node (defaults; descriptions are the node's own, see sim_node.PARAMS).
sim_node:
  ros__parameters:
    # lockstep: sim waits for each tick's command and base samples (deterministic); realtime: a wall timer steps the physics, late commands are counted as deadline misses
    mode: lockstep
    # topics: base motion from /usv/pose,twist,accel; builtin: sinusoids below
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
    # period of /joint_states [s]; a multiple of physics_dt dividing t_c
    joint_state_period: 0.001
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
    # sim seconds without a command after which the servo brings joints to rest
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
    # seed of the measurement noise
    noise_seed: 0
    # stop and exit 0 at this sim time [s]; 0 = run forever
    duration_s: 0.0
    # at duration_s, wall seconds to wait until every reader acknowledged every message before exiting (a lagging reader's lost samples are re-sent only with a heartbeat)
    final_ack_timeout_s: 10.0
    # sim seconds between /diagnostics
    diagnostics_period_s: 1.0
    # minimum wall seconds between two warnings of the same kind
    log_throttle_s: 2.0
    # base pose input (PoseStamped, world)
    pose_topic: /usv/pose
    # base body velocity input (TwistStamped, usv)
    twist_topic: /usv/twist
    # base body acceleration input (AccelStamped, usv)
    accel_topic: /usv/accel
    # joint velocity command input (JointState name+velocity)
    command_topic: /arm/joint_velocity_command
    # joint states output
    joint_states_topic: /joint_states
    # the joint state of each control tick again, for the controllers (they need one per tick; see README "Design decisions")
    control_joint_states_topic: /joint_states/control_rate
    # true end-effector pose in world output
    ee_pose_topic: /arm/end_effector_pose
    # true T_m output (JointState, frame 'T_m')
    true_time_constants_topic: /gen3_sim/true_time_constants
    # diagnostics output
    diagnostics_topic: /diagnostics
    # sim clock output
    clock_topic: /clock
