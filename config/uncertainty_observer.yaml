# Parameters of uncertainty_observer/observer_node (defaults; descriptions in observer_node.PARAMS).
# L = joint acceleration limit / T_min (see observer.py: the bound on |z''| of eq. 4).
observer_node:
  ros__parameters:
    joint_names: [joint_1, joint_2, joint_3, joint_4, joint_5, joint_6, joint_7]  # joints to observe, matched by name in every message
    joint_states_topic: /joint_states  # measured joint states (sensor_msgs/JointState)
    command_topic: /arm/joint_velocity_command  # velocity commands q̇_d (JointState name + velocity)
    output_topic: /uncertainty_observer/time_constants  # estimate: JointState, frame_id T_m, position = T_m, velocity = κ1, effort = κ2
    diagnostics_topic: /diagnostics  # diagnostic_msgs/DiagnosticArray
    t_c: 0.01  # control period [s]: commands change and estimates are published on multiples of it
    joint_state_rate: 1000.0  # nominal joint-state rate [Hz]
    lambda0: 2.0  # eq. (4) gain on L^(1/3) (standard 2 or 3)
    lambda1: 1.5  # eq. (4) gain on L^(1/2) (standard 1.5)
    lambda2: 1.1  # eq. (4) gain on L (standard 1.1)
    L: [520.0, 520.0, 520.0, 520.0, 1000.0, 1000.0, 1000.0]  # eq. (4) bound on |z''| per joint [rad/s^3]: acceleration limit / T_min
    T_min: 0.01  # lower bound of T_m [s]
    T_max: 0.5  # upper bound of T_m [s]
    T_m_nominal: 0.05  # start value of T_m [s]
    excitation_threshold: 0.005  # min |q̇_0 - q̇_d| [rad/s] of a period (within-period fit) and min sqrt of the forgotten sum of command steps squared (tick fit) for T_m to update (else held)
    settle_samples: 1  # samples after a tick left out of the T_m fit
    theta_rate: 4.0  # random-walk intensity of 1/T_m [1/s per sqrt(s)]: tracking speed
    c_rate: 1.0  # random-walk intensity of the non-decaying acceleration c [rad/s^2 per sqrt(s)]
    kappa2_noise: 1.0  # effective std of κ2 about the model [rad/s^2]
    jump_fit_samples: 9  # samples each side of a control tick in the tick-jump fit of T_m (2 .. samples per period - 1)
    fit_window_s: 0.3  # forgetting time constant of the tick-jump fit and of the within-period fit's residual level [s]
    decouple_with_model: true  # decouple the joints in both T_m fits with M(q) of the shared Gen3 model (q from /joint_states); false = the paper's independent per-joint estimate
    T_m_filter_s: 0.0  # low-pass time constant of the published T_m [s] (0 = none)
    gap_reset_s: 0.05  # a gap between joint states longer than this resets the observer [s]
    command_timeout_s: 0.05  # sim time a joint state waits for its command before the last one is held (period flagged stale) [s]
    max_buffer: 200  # joint states buffered while waiting for commands
    clock_reset_s: 1.0  # a stamp this far behind the last one is a clock reset (restart) [s]
    diagnostics_period_s: 1.0  # sim time between /diagnostics messages [s]
