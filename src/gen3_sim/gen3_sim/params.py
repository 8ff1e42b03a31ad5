"""sim_node's parameters: the table (defaults, documentation, checks) and the rules between its keys.

No rclpy here: the benches, the experiment and docs/generate_parameters.py read the table without ROS.
"""
from __future__ import annotations

from usv_arm_common import node_utils as nu
from usv_arm_common.command_interfaces import INTERFACES
from usv_arm_common.geodesy import DATUM
from usv_arm_common.model import ARMATURE, Q_HOME

NODE_NAME = "sim_node"
P = nu.Param


def _number(v):
    return None if nu._is_number(v) else "a number"


PARAMS: dict[str, nu.Param] = {
    "mode": P("lockstep", "lockstep: sim waits for each tick's command and base samples (deterministic); "
              "realtime: a wall timer steps the physics, late commands are counted as deadline misses",
              nu.one_of("lockstep", "realtime")),
    "base_motion_source": P("topics", "topics: base motion (the truth) from pose_topic, twist_topic, accel_topic; "
                            "builtin: sinusoids below",
                            nu.one_of("topics", "builtin")),
    "lockstep_wait_for_command": P(True, "in lockstep, wait for the command stamped t_k before integrating "
                                   "(false: free-run without a controller)"),
    "lockstep_resend_s": P(0.2, "wall seconds without progress before the tick's last joint state and /clock "
                           "are re-published (a late joiner then answers)", nu.positive),
    "lockstep_input_timeout_s": P(5.0, "wall seconds to wait for a required input before proceeding without it "
                                  "(counted)", nu.positive),
    "lockstep_min_subscribers": P(0, "tick 0 (both modes) waits until /joint_states and the control-rate topic "
                                  "have this many subscribers together, and the end-effector pose one (0: start "
                                  "at once)", lambda v: None if isinstance(v, int) and v >= 0
                                  else "an integer >= 0"),
    "start_gate_topic": P("", "if set, tick 0 also waits for a message (std_msgs/Empty, transient local) on this "
                          "topic; run_experiment.py sends it once its recorder's subscriptions are matched to the "
                          "sim's publishers ('' = no gate)"),
    "lockstep_startup_timeout_s": P(60.0, "the same wait for tick 0, before any command was heard (the other "
                                    "nodes may still be starting)", nu.positive),
    "initial_joint_positions": P(list(Q_HOME), "q at t = 0 [rad], joint_1..joint_7", nu.each(_number, 7)),
    "physics_dt": P(0.001, "physics step [s] (the Gen3's 1 kHz joint loop)", nu.positive),
    "control_period": P(0.01, "t_c [s]: lockstep tick; a multiple of physics_dt", nu.positive),
    "joint_state_period": P(0.001, "period of /joint_states [s]; a multiple of physics_dt, in lockstep dividing t_c "
                            "(realtime: any multiple, e.g. 0.004 for 250 Hz)", nu.positive),
    # -- the joint states of a real Gen3 under ros2_control (realtime only; lockstep stamps them on its ticks, the
    # sync token); figures and sources: config/worlds/realistic.yaml
    "joint_state_phase_s": P(0.0, "realtime: stamp of the first joint-state sample [s]; a sample between two physics "
                             "steps carries the state interpolated to its stamp", nu.non_negative),
    "joint_state_jitter_s": P(0.0, "realtime: each joint-state stamp jitters uniformly by +- this [s] (drawn with "
                              "noise_seed, its own stream; never out of order)", nu.non_negative),
    "joint_state_drop_probability": P(0.0, "realtime: each joint-state sample is dropped (not published) with this "
                                      "probability (drawn with noise_seed)",
                                      lambda v: None if nu._is_number(v) and 0.0 <= v < 1.0
                                      else "a probability in [0, 1)"),
    "T_m": P([0.05] * 7, "nominal servo time constant per joint at q_home [s] (gain law: dynamics.py)",
             nu.each(nu.positive, 7)),
    "drive_T_m_scale": P(1.0, "the drive slower (> 1) or faster (< 1) than the model: its servo gains are set "
                         "for this times T_m, so its true T_m scales by it while the controllers keep the nominal "
                         "T_m (an unknown drive; bench/tm_mismatch.py)", nu.positive, range=(0.1, 10.0)),
    "servo_T_i": P(1.0, "slow pole of the servo's integrator [s] (> T_m); it trims steady disturbances",
                   nu.positive),
    "armature": P(list(ARMATURE), "reflected rotor inertia per joint [kg m^2] (model.ARMATURE explains it)",
                  nu.each(nu.non_negative, 7)),
    # -- the plant against the model (PlantErrors, CommandPath); figures and sources: config/worlds/realistic.yaml
    "command_delay_s": P(0.0, "transport delay from a command to the drive [s] (Kortex low-level path)",
                         nu.non_negative),
    "command_jitter_s": P(0.0, "uniform jitter of that delay, +- [s] (<= the delay)", nu.non_negative),
    "command_hold_period_s": P(0.0, "> 0: Kinova's high-level path, the robot takes the newest command every "
                               "period [s] (0.025 for its 40 Hz) and holds it", nu.non_negative),
    "command_hold_phase_s": P(0.0, "first sample instant of that path, and of the twist interface's hold [s]",
                              nu.non_negative),
    "payload_mass": P(0.0, "payload on the flange the model lacks [kg] (the landing plate and mount; the Gen3 "
                      "carries up to 4 kg)", lambda v: None if nu._is_number(v) and 0.0 <= v <= 4.0
                      else "a mass in [0, 4] kg"),
    "payload_com": P([0.0, 0.0, 0.0], "its centre of mass in end_effector_link [m]", nu.each(_number, 3)),
    "payload_radius": P(0.0, "its inertia: a disc of this radius about the tool z axis [m]", nu.non_negative),
    "armature_error": P(0.0, "each joint's armature is the model's times 1 + U(-e, e), drawn with plant_seed",
                        lambda v: None if nu._is_number(v) and 0.0 <= v <= 0.9 else "a fraction in [0, 0.9]"),
    "link_mass_error": P(0.0, "each link's mass and inertia: the model's times 1 + U(-e, e), drawn with plant_seed",
                         lambda v: None if nu._is_number(v) and 0.0 <= v <= 0.5 else "a fraction in [0, 0.5]"),
    "plant_seed": P(0, "seed of the plant's drawn errors (armature, link masses) and of the command jitter"),
    "friction_coulomb": P([0.0] * 7, "Coulomb friction per joint [N m] (the servo does not know it)",
                          nu.each(nu.non_negative, 7)),
    "friction_static": P([0.0] * 7, "static (breakaway) friction per joint [N m]; above Coulomb: a Stribeck "
                         "dip (0 or = Coulomb: none)", nu.each(nu.non_negative, 7)),
    "friction_viscous": P([0.0] * 7, "viscous friction per joint [N m s/rad]", nu.each(nu.non_negative, 7)),
    "friction_stribeck_velocity": P(0.01, "Stribeck velocity [rad/s]", nu.positive),
    "friction_smoothing_velocity": P(0.001, "velocity over which the Coulomb sign is smoothed [rad/s]",
                                     nu.positive),
    "limits_profile": P("urdf", "what the drive enforces on the command: urdf (its velocity limits) or "
                        "kortex_driver (ros2_kortex's joint_limits.yaml: 0.8727 rad/s, 1 / 10 rad/s^2)",
                        nu.one_of("urdf", "kortex_driver")),
    "true_time_constants_period_s": P(0.05, "sim seconds between two computations of the true T_m (it follows "
                                      "the pose; about 1 ms of CPU each)", nu.positive),
    "soft_limit_time": P(0.1, "near a position limit the command is cut to (limit - q)/soft_limit_time [s]",
                         nu.positive),
    "gravity_compensation": P(True, "servo adds the upright, still-base gravity torque (as the real arm)"),
    "command_timeout_s": P(0.1, "sim seconds without a command (of the command_interface) after which the servo "
                           "brings joints to rest", nu.positive),
    # -- the command interface the motion is taken from (gen3_sim.command_interfaces; docs/interfaces.md)
    "command_interface": P("joint_velocity", "joint_velocity: from command_topic; forward_velocity, twist, "
                           "joint_trajectory: from that interface's topic below (command_topic's JointState stays "
                           "lockstep's token)", nu.one_of(*INTERFACES)),
    "forward_command_topic": P("/forward_velocity_controller/commands", "forward_velocity input "
                               "(std_msgs/Float64MultiArray: 7 joint velocities [rad/s], joint_1..joint_7)"),
    "twist_command_topic": P("/twist_controller/commands", "twist input (geometry_msgs/TwistStamped: velocity of "
                             "the end_effector_link origin [m/s] and angular velocity [rad/s], in end_effector_link "
                             "axes, relative to base_link; frame_id end_effector_link or '')"),
    "trajectory_command_topic": P("/joint_trajectory_controller/joint_trajectory", "joint_trajectory input "
                                  "(trajectory_msgs/JointTrajectory: all 7 joints, positions and velocities; "
                                  "header.stamp = start, 0 = on arrival)"),
    "twist_rate_hz": P(40.0, "twist: the robot takes the newest twist at this rate and holds it [Hz] (Kinova's "
                       "high-level API: about 40 Hz)", nu.positive),
    "twist_damping": P(0.01, "twist: lambda of the robot's conversion u = J^T (J J^T + lambda^2 I)^-1 xdot (a "
                       "model: Kinova does not publish its own)", nu.positive),
    "trajectory_position_gain": P(5.0, "joint_trajectory: K_p [1/s] of the drive's command qdot_d + K_p (q_d - q) "
                                  "(a modelling choice, 1/(4 T_m): critically damped with the 50 ms lag; Kinova "
                                  "does not publish its position loop)", nu.positive),
    "base_offset_xyz": P([0.0, 0.0, 0.3], "base_link position in usv [m]", nu.each(_number, 3)),
    "base_offset_rpy": P([0.0, 0.0, 0.0], "base_link roll, pitch, yaw in usv [rad]", nu.each(_number, 3)),
    "base_stale_s": P(0.2, "sim seconds past the newest base sample after which the base is held still (flagged)",
                      nu.positive),
    "builtin_amplitudes": P([0.0, 0.0, 0.05, 0.03, 0.02, 0.0], "builtin motion amplitude of x, y, z [m], "
                            "roll, pitch, yaw [rad]", nu.each(nu.non_negative, 6)),
    "builtin_periods": P([8.0, 8.0, 5.0, 6.0, 7.0, 10.0], "builtin motion periods [s]", nu.each(nu.positive, 6)),
    "builtin_phases": P([0.0] * 6, "builtin motion phases [rad]", nu.each(_number, 6)),
    "noise_position_std": P(0.0, "joint position measurement noise std [rad]", nu.non_negative),
    "noise_velocity_std": P(0.0, "joint velocity measurement noise std [rad/s]", nu.non_negative),
    "noise_seed": P(0, "seed of the measurement noise (encoders and hull sensors)"),
    "encoder_resolution_rad": P(0.0, "joint encoders: the reported position is quantised to this [rad] (0 = exact)",
                                nu.non_negative),
    "encoder_velocity_source": P("exact", "joint encoders: the reported velocity is the exact one (+ noise) or "
                                 "the 'difference' of consecutive quantised positions over joint_state_period "
                                 "(+ noise)", nu.one_of("exact", "difference")),
    # -- hull sensors (gen3_sim.sensors); figures and sources: config/worlds/realistic.yaml ------------------
    "imu_enabled": P(False, "simulate the hull IMU and publish sensor_msgs/Imu on imu_topic"),
    "imu_topic": P("/usv/imu", "hull IMU output (sensor_msgs/Imu: rates and specific force, no orientation)"),
    "imu_frame": P("imu_link", "frame_id of the IMU messages (axes of usv, at imu_lever_arm)"),
    "imu_rate_hz": P(100.0, "IMU output rate [Hz]", nu.positive),
    "imu_latency_s": P(0.0, "IMU latency: a sample measured at m is stamped and published at m + latency [s]",
                       nu.non_negative),
    "imu_phase_s": P(0.0, "measurement time of the first IMU sample [s] (off the control grid if not a multiple "
                     "of t_c)", nu.non_negative),
    "imu_lever_arm": P([0.0, 0.0, 0.0], "IMU position in usv [m]", nu.each(_number, 3)),
    "imu_gyro_noise_density": P(0.0, "gyro white noise [rad/s/sqrt(Hz)]", nu.non_negative),
    "imu_gyro_bias_random_walk": P(0.0, "gyro bias random walk [rad/s/sqrt(s)]", nu.non_negative),
    "imu_gyro_turn_on_bias": P(0.0, "gyro turn-on bias sigma [rad/s], drawn once per axis", nu.non_negative),
    "imu_gyro_scale_factor": P(0.0, "gyro scale-factor error sigma [-], drawn once per axis", nu.non_negative),
    "imu_accel_noise_density": P(0.0, "accelerometer white noise [m/s^2/sqrt(Hz)]", nu.non_negative),
    "imu_accel_bias_random_walk": P(0.0, "accelerometer bias random walk [m/s^2/sqrt(s)]", nu.non_negative),
    "imu_accel_turn_on_bias": P(0.0, "accelerometer turn-on bias sigma [m/s^2]", nu.non_negative),
    "imu_accel_scale_factor": P(0.0, "accelerometer scale-factor error sigma [-]", nu.non_negative),
    "imu_mounting_rpy": P([0.0, 0.0, 0.0], "the IMU's axes in usv: roll, pitch, yaw [rad] (it senses in its own "
                          "axes; the magnetometer shares its housing)", nu.each(_number, 3)),
    "gnss_enabled": P(False, "simulate the RTK GNSS receiver and publish sensor_msgs/NavSatFix on gnss_topic"),
    "gnss_topic": P("/usv/gnss", "GNSS output (sensor_msgs/NavSatFix of the antenna; status -1 = no fix)"),
    "gnss_frame": P("gnss_antenna", "frame_id of the GNSS messages"),
    "gnss_rate_hz": P(10.0, "GNSS output rate [Hz] (no-fix epochs included)", nu.positive),
    "gnss_latency_s": P(0.0, "GNSS latency: a fix measured at m is stamped and published at m + latency [s]",
                        nu.non_negative),
    "gnss_phase_s": P(0.0, "measurement time of the first GNSS epoch [s]", nu.non_negative),
    "gnss_lever_arm": P([0.0, 0.0, 0.0], "antenna position in usv [m]", nu.each(_number, 3)),
    "gnss_sigma_horizontal": P(0.0, "GNSS position noise sigma, east and north [m]", nu.non_negative),
    "gnss_sigma_vertical": P(0.0, "GNSS position noise sigma, up [m]", nu.non_negative),
    "gnss_dropouts_s": P([0.0, 0.0], "GNSS outages as [start, end, start, end, ...] of sim time [s] (no fix "
                         "inside; [0, 0] = none)", lambda v: None if len(v) % 2 == 0 and all(
                             nu._is_number(x) and x >= 0 for x in v) and all(
                             v[i] <= v[i + 1] for i in range(0, len(v), 2)) else "pairs of times start <= end >= 0"),
    "gnss_gm_sigma_horizontal": P(0.0, "time-correlated GNSS error (first-order Gauss-Markov per axis), sigma east "
                                  "and north [m]", nu.non_negative),
    "gnss_gm_sigma_vertical": P(0.0, "the same, up [m]", nu.non_negative),
    "gnss_gm_time_constant_s": P(100.0, "its correlation time [s]", nu.positive),
    "gnss_reported_sigma_horizontal": P(0.0, "the sigma the receiver reports in its covariance, east and north [m] "
                                        "(0: the white sigma)", nu.non_negative),
    "gnss_reported_sigma_vertical": P(0.0, "the same, up [m]", nu.non_negative),
    "heading_enabled": P(False, "simulate a moving-base receiver pair's heading (the primary antenna at "
                         "gnss_lever_arm) and publish it as sensor_msgs/Imu (orientation: yaw only) on heading_topic"),
    "heading_topic": P("/usv/gnss/heading", "dual-antenna heading output (sensor_msgs/Imu, as the ublox driver's "
                       "navheading: the baseline's ENU yaw, its variance in orientation_covariance[8])"),
    "heading_frame": P("gnss_antenna", "frame_id of the heading messages"),
    "heading_rate_hz": P(8.0, "heading output rate [Hz]", nu.positive),
    "heading_latency_s": P(0.0, "heading latency [s]", nu.non_negative),
    "heading_phase_s": P(0.0, "measurement time of the first heading epoch [s]", nu.non_negative),
    "heading_secondary_lever_arm": P([1.0, 0.0, 0.0], "the secondary antenna's position in usv [m]",
                                     nu.each(_number, 3)),
    "heading_sigma": P(0.0, "white noise of the heading [rad]", nu.non_negative),
    "heading_gm_sigma": P(0.0, "its time-correlated part (Gauss-Markov) [rad]", nu.non_negative),
    "heading_gm_time_constant_s": P(30.0, "its correlation time [s]", nu.positive),
    "heading_reported_sigma": P(0.0, "the sigma the receiver reports [rad] (0: the total sigma)", nu.non_negative),
    "mag_enabled": P(False, "simulate the IMU's magnetometer and publish sensor_msgs/MagneticField on mag_topic "
                     "(at the IMU's rate, phase and latency, in its axes)"),
    "mag_topic": P("/usv/imu/mag", "magnetometer output (sensor_msgs/MagneticField [T])"),
    "mag_declination_deg": P(0.0, "the site's true magnetic declination, east positive [deg]", _number),
    "mag_inclination_deg": P(70.0, "the site's magnetic inclination, down positive [deg]", _number),
    "mag_intensity_t": P(5e-5, "the site's total field [T]", nu.positive),
    "mag_noise_sigma_t": P(0.0, "white noise per axis and sample [T]", nu.non_negative),
    "mag_hard_iron_sigma_t": P(0.0, "hard iron left after calibration, per axis [T] (drawn with noise_seed)",
                               nu.non_negative),
    "mag_soft_iron_sigma": P(0.0, "soft iron left after calibration, per matrix entry [-]", nu.non_negative),
    "mag_current_field_t": P(0.0, "the propulsion current's field at full load [T] (direction drawn)",
                             nu.non_negative),
    "mag_full_load_speed": P(3.0, "speed at full load [m/s]: the load is (speed / this)^2", nu.positive),
    "mag_load_fluctuation": P(0.0, "sigma of the load's fluctuation (Gauss-Markov, 5 s) [-]", nu.non_negative),
    "gnss_datum": P(list(DATUM), "geodetic origin of world (latitude, longitude [deg], ellipsoidal height [m]); "
                    "world x = east, y = north, z = up there", nu.each(_number, 3)),
    "duration_s": P(0.0, "stop and exit 0 at this sim time [s]; 0 = run forever", nu.non_negative),
    "final_ack_timeout_s": P(10.0, "at duration_s, wall seconds to wait until every reader acknowledged every "
                                   "message before exiting (a reader that lagged gets its lost samples re-sent "
                                   "only with a reliability heartbeat, seconds later)", nu.non_negative),
    "visualization": P(False, "publish the live view for Foxglove / RViz: /robot_description, /viz/markers and, "
                              "where tf2_msgs is installed, /tf and /tf_static (viz_publisher.py)"),
    "visualization_rate_hz": P(20.0, "rate of the live view's /tf and markers [Hz]", nu.positive),
    "diagnostics_period_s": P(1.0, "sim seconds between /diagnostics", nu.positive),
    "log_throttle_s": P(2.0, "minimum wall seconds between two warnings of the same kind", nu.positive),
    "pose_topic": P("/usv/truth/pose", "the vessel's true pose (PoseStamped, world): the simulation's ground "
                    "truth, from the player"),
    "twist_topic": P("/usv/truth/twist", "the vessel's true body velocity (TwistStamped, usv)"),
    "accel_topic": P("/usv/truth/accel", "the vessel's true body acceleration (AccelStamped, usv)"),
    "command_topic": P("/arm/joint_velocity_command", "joint velocity command input (JointState name+velocity)"),
    "joint_states_topic": P("/joint_states", "joint states output"),
    "control_joint_states_topic": P("", "if set, the joint state of each control tick is also published here (a "
                                        "100 Hz stream for the controllers; realtime: every round(t_c / "
                                        "joint_state_period)-th published sample; '' = none)"),
    "joint_state_batch_topic": P("", "lockstep only: if set, each control period's joint-state samples also go out "
                                 "here as one trajectory_msgs/JointTrajectory (usv_arm_common.joint_state_batch), "
                                 "for the observer and the recorder, and joint_states_topic gets its 1 kHz samples "
                                 "only while someone subscribes to it (a real Gen3 has no such topic; '' = none)"),
    "ee_pose_topic": P("/arm/end_effector_pose", "true end-effector pose in world output"),
    "true_time_constants_topic": P("/gen3_sim/true_time_constants", "true T_m output (JointState, frame 'T_m')"),
    "diagnostics_topic": P("/diagnostics", "diagnostics output"),
    "clock_topic": P("/clock", "sim clock output"),
    "command_timing_topic": P("~/command_timing", "real time: per command, std_msgs/Float64MultiArray [stamp, "
                              "stamp on the wall clock, its tick published, received, applied] in ns "
                              "(CLOCK_MONOTONIC; applied: the arm's cycle that takes it), for the latency's parts (experiment.metrics."
                              "latency_parts; '' = none)"),
}


def check_grid(p: dict) -> None:
    """The time grids nest: ValueError unless control_period and joint_state_period are multiples of physics_dt
    and, in lockstep, control_period a multiple of joint_state_period (the ticks are joint-state samples)."""
    dt_ns, tc_ns, js_ns = (round(p[k] * 1e9) for k in ("physics_dt", "control_period", "joint_state_period"))
    if tc_ns % dt_ns or js_ns % dt_ns or (p["mode"] == "lockstep" and tc_ns % js_ns):
        raise ValueError(f"control_period ({p['control_period']}) and joint_state_period ({p['joint_state_period']}) "
                         f"must be multiples of physics_dt ({p['physics_dt']}), and in lockstep control_period a "
                         "multiple of joint_state_period")
    if p.get("joint_state_batch_topic") and p["mode"] != "lockstep":
        raise ValueError("joint_state_batch_topic is for lockstep only (in real time the joint states come on their "
                         "own clock, as a robot's do): set it to '' or mode to lockstep")


def drive_T_m(p: dict) -> list[float]:
    """The time constants the drive's gains are set for: T_m times drive_T_m_scale (the plant, not the model)."""
    return [float(p["drive_T_m_scale"]) * float(t) for t in p["T_m"]]
