# Parameters of uncertainty_observer/observer_node (defaults; descriptions in observer_node.PARAMS).
# L = joint acceleration limit / T_min (see observer.py: the bound on |z''| of eq. 4).
observer_node:
  ros__parameters:
    joint_names: [joint_1, joint_2, joint_3, joint_4, joint_5, joint_6, joint_7]  # joints to observe, matched by name in every message
    joint_states_topic: /joint_states  # measured joint states (sensor_msgs/JointState)
    command_topic: /arm/joint_velocity_command  # velocity commands q̇_d (JointState name + velocity)
    output_topic: /uncertainty_observer/time_constants  # estimate: JointState, frame_id T_m, position = T_m, velocity = its std, effort = κ1
    diagnostics_topic: /diagnostics  # diagnostic_msgs/DiagnosticArray
    mode: lockstep  # lockstep: the estimate of each tick t_k once the joint states up to it are in; realtime: a timer publishes once per t_c of ROS time
    t_c: 0.01  # control period [s]: one estimate per period
    command_time: stamp  # when a command takes effect (plus command_delay_s): stamp (lockstep) or arrival at this node on the joint states' clock (real time on the robot's computer)
    estimator: tick_fit  # T_m estimator: tick_fit (the project's: the kinks at the command switches, joints coupled) or paper (eq. 4 and T_m from kappa1 per period, as the paper derives it)
    lambda0: 2.0  # eq. (4) gain on L^(1/3) (standard 2 or 3)
    lambda1: 1.5  # eq. (4) gain on L^(1/2) (standard 1.5)
    lambda2: 1.1  # eq. (4) gain on L (standard 1.1)
    L: [520.0, 520.0, 520.0, 520.0, 1000.0, 1000.0, 1000.0]  # eq. (4) bound on |z''| per joint [rad/s^3]: acceleration limit / T_min
    T_min: 0.01  # lower bound of T_m [s]
    T_max: 0.5  # upper bound of T_m [s]
    T_m_nominal: 0.05  # start value of T_m and the tick fit's prior [s]
    command_delay_s: 0.0  # time from a command's stamp to its effect at the drive [s] (the robot's command latency, measured or documented)
    estimate_delay: true  # refine the command delay online within +-delay_search_s
    delay_search_s: 0.004  # half-width of the online delay search [s] (< window_s)
    window_s: 0.009  # half-width of a command switch's window in the tick fit [s] (< t_c)
    fit_window_s: 20.0  # forgetting time constant of the pooled fits [s]
    excitation_threshold: 0.005  # min RMS command step (tick fit) or |q̇_0 - q̇_d| (paper) [rad/s] for T_m to update (else held)
    prior_ticks: 20.0  # weight of the prior (nominal lag per joint) in switches of 5 mrad/s
    stick_velocity: 0.005  # a joint whose |velocity| in a window falls below this [rad/s] (or changes sign) is left out of that window: friction
    feedback_exclusion_s: 0.0015  # joint states this close before a command's stamp are left out of its window (the controller reacted to their noise) [s]
    outlier_ratio: 10.0  # a window whose residual exceeds this many times the recent median is down-weighted
    solve_every: 10  # switch windows between two solutions of the pooled tick fit
    decouple_with_model: true  # fit on M(q) q̇ with the shared Gen3 model's nominal M(q) (q from /joint_states), so T_m follows the pose; false = a pose-independent fit
    T_m_filter_s: 0.0  # low-pass time constant of the published T_m [s] (0 = none)
    gap_reset_s: 0.05  # a gap between joint states longer than this resets the observer [s]
    command_timeout_s: 0.05  # sim time a joint state waits for its command before the last one is held (period flagged stale) [s]
    max_buffer: 200  # joint states buffered while waiting for commands
    clock_reset_s: 1.0  # a stamp this far behind the last one is a clock reset (restart) [s]
    diagnostics_period_s: 1.0  # sim time between /diagnostics messages [s]
