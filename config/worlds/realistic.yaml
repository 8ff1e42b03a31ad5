# The realistic world: what a small USV's sensors give the controllers (README "Worlds" has the sources in full).
# Truth (/usv/truth/*) reaches only the simulator and the evaluation. The controllers read /usv/pose, twist, accel
# from usv_state_estimator, which fuses a simulated hull IMU and an RTK GNSS receiver; the joint states come from
# quantised encoders. What the estimator is told (lever arms, latencies, noise densities) is what a datasheet and
# the installation drawing give; the drawn biases and scale factors it is not told. Schema: config/worlds/README.md.
description: hull IMU (Xsens MTi-630 figures) + RTK GNSS (u-blox ZED-F9P class) through usv_state_estimator, quantised joint encoders; a 1 kg plate, inertia errors, friction and a 2 ms command delay in the plant
estimator: true
nodes:
  player_node:
    relay_truth: false                  # the estimator publishes the controllers' topics
    passthrough_exclude: ["/usv/imu"]   # the bag's own IMU stream: the simulated one publishes there
    lookahead_s: 0.25                   # sensors are measured as soon as the truth covers them; GNSS epochs are 0.1 s apart
  sim_node:
    # Hull IMU: Xsens MTi-630 (MTi 600-series datasheet, document MT1603P)
    imu_enabled: true
    imu_rate_hz: 100.0                  # the datasheet allows up to 400 Hz; 100 Hz is the controllers' rate
    imu_latency_s: &imu_latency 0.005   # reasoned: serial transport at 100 Hz plus the driver (the unit's own processing is faster)
    imu_phase_s: 0.003                  # the IMU's clock is not in phase with the control ticks
    imu_lever_arm: &imu_lever [-1.0, 0.3, 0.1]        # installation: 1 m aft of the vessel origin, 0.3 m to port
    imu_gyro_noise_density: &gyro_nd 1.22e-4           # datasheet: 0.007 deg/s/sqrt(Hz)
    imu_gyro_bias_random_walk: &gyro_rw 3.9e-6         # datasheet: in-run bias stability 8 deg/h, reached over ~100 s
    imu_gyro_turn_on_bias: 8.7e-4                      # assumption: 0.05 deg/s left after the unit's field calibration
    imu_gyro_scale_factor: 0.001                       # assumption: 0.1 % (the MTi series' stated non-linearity)
    imu_accel_noise_density: &acc_nd 5.9e-4            # datasheet: 60 ug/sqrt(Hz)
    imu_accel_bias_random_walk: &acc_rw 9.8e-6         # datasheet: in-run bias stability 10 ug, reached over ~100 s
    imu_accel_turn_on_bias: 0.01                       # assumption: 1 mg
    imu_accel_scale_factor: 0.001                      # assumption: 0.1 %
    imu_mounting_rpy: &imu_mounting [0.0, 0.0, 0.0]    # installed square to the hull (the survey's error: below)
    # RTK GNSS: u-blox ZED-F9P class receiver (integration manual: RTK 0.01 m + 1 ppm horizontal)
    gnss_enabled: true
    gnss_rate_hz: 10.0                  # RTK navigation rate (the F9P allows up to 20 Hz)
    gnss_latency_s: &gnss_latency 0.03  # 20-50 ms for an RTK fix to reach the host: the middle of it
    gnss_phase_s: 0.0
    gnss_lever_arm: &gnss_lever [-1.2, 0.0, 1.5]       # installation: antenna on a 1.5 m mast
    # Its error: the data sheet's RTK accuracy (ZED-F9P-02B, UBX-21023276, Table 3: 0.01 m + 1 ppm CEP
    # horizontal; the vertical about twice, the usual RTK ratio) split into white noise and a slow part: RTK
    # carrier-phase errors stay correlated for ~115 s on short baselines (Miller, O'Keefe & Gao, "Time
    # Correlation in GNSS Positioning over Short Baselines", J. Surv. Eng. 138, 2012), a first-order Gauss-Markov
    # process here. The receiver's reported sigma is optimistic: about 3 mm horizontal in RTK fixed as ublox_dgnss
    # reports it (fusioncore PR #15, GitHub), against the ~9 mm it is.
    gnss_sigma_horizontal: 0.005        # white, per axis
    gnss_sigma_vertical: 0.01
    gnss_gm_sigma_horizontal: 0.0075    # Gauss-Markov, per axis (sqrt(5^2 + 7.5^2) = 9 mm: 1 cm CEP)
    gnss_gm_sigma_vertical: 0.015
    gnss_gm_time_constant_s: 115.0
    gnss_reported_sigma_horizontal: 0.003
    gnss_reported_sigma_vertical: 0.006
    # Heading: a moving-base pair of the same receivers, the secondary antenna 2 m forward of the primary on the
    # same mast height. ZED-F9P-02B data sheet: 0.4 deg at 1 m baseline, falling as 1/sqrt(L) (its Fig. 1:
    # 0.28 deg at 2 m), up to 8 Hz with four constellations (Table 5). Split as white and Gauss-Markov halves of
    # the variance (reasoned: multipath on a moving deck decorrelates over tens of seconds); the receiver reports
    # the data sheet's figure. Its latency is the position's (the same receivers and link).
    heading_enabled: true
    heading_rate_hz: 8.0
    heading_latency_s: *gnss_latency
    heading_secondary_lever_arm: &heading_secondary [0.8, 0.0, 1.5]
    heading_sigma: 0.0035               # 0.2 deg white
    heading_gm_sigma: 0.0035            # 0.2 deg Gauss-Markov (0.28 deg in all)
    heading_gm_time_constant_s: 30.0
    heading_reported_sigma: 0.0049      # 0.28 deg
    # The IMU's magnetometer (simulated for the magnetometer world, realistic_magnetometer.yaml; this world takes
    # the heading from the receivers): the field at the datum from the World Magnetic Model WMM2025 for
    # 2026-12 (NOAA's wmm-calculator: D 5.36 deg E, I 74.96 deg, F 52,304 nT), noise 0.5 mG RMS (Movella MTi-300
    # leaflet: the MTi-600 series' magnetometer figures are not in its public data sheet), what is left of the
    # hull's hard and soft iron after the unit's Magnetic Field Mapping (assumption: 1 % of the field and 1 % per
    # entry; the MTi reference manual MT1600P says constant disturbances "can be completely calibrated for"), and
    # the propulsion's field, linear in its current (ArduPilot's compass set-up notes: interference "linear with
    # current drawn", under 30 % of the Earth's field at full throttle acceptable on a drone): 5 % at full load
    # here (assumption: a motor a metre or two from the IMU), with a 10 % throttle fluctuation.
    mag_enabled: false
    mag_declination_deg: &declination 5.36
    mag_inclination_deg: 74.96
    mag_intensity_t: 5.2304e-5
    mag_noise_sigma_t: 5.0e-8
    mag_hard_iron_sigma_t: 5.2e-7
    mag_soft_iron_sigma: 0.01
    mag_current_field_t: 2.6e-6
    mag_full_load_speed: 3.0
    mag_load_fluctuation: 0.1
    # Gen3 joint encoders: Kinova publishes no resolution. A 14-bit motor-side encoder behind the ~100:1 harmonic
    # drive (the ratio usv_arm_common.model.ARMATURE assumes) gives 2*pi/(2^14*100) rad at the joint; the drive's
    # velocity is the difference of consecutive positions over the 1 ms loop (~1.6e-3 rad/s RMS of quantisation).
    encoder_resolution_rad: 3.835e-6
    encoder_velocity_source: difference
    # The joint states as ros2_control publishes them (they act in sim mode realtime only; lockstep stamps them on
    # its ticks, its sync token). ros2_kortex's controller manager runs at 1 kHz (kortex_description
    # arms/gen3/7dof/config/ros2_controllers.yaml: update_rate 1000) and stamps each sample with the host's clock:
    # off the arm's cycle by a phase (assumption: any, here 0.37 ms), jittered by the kernel's timer wake-up
    # (reasoned: ~0.1-0.2 ms on a non-real-time Linux kernel, the reason ros2_control recommends PREEMPT_RT), and now
    # and then one is lost (reasoned: 1 in 1000, the joint_state_broadcaster's real-time publisher skips a sample
    # while its thread is still busy with the previous one).
    joint_state_phase_s: 0.00037
    joint_state_jitter_s: 0.0002
    joint_state_drop_probability: 0.001
    # -- the plant is not the model (the controllers and the observer keep the URDF's nominal model) ----------
    # Command path: Kortex's 1 kHz low-level path. A command is taken at the arm's next 1 ms cycle after an
    # Ethernet hop: reasoned 2 ms +- 0.5 ms (one cycle for transport and queueing, one for the drive's loop).
    command_delay_s: 0.002
    command_jitter_s: 0.0005
    # Payload the model lacks: the landing plate and its mount, 1.0 kg with its centre 5 cm out along the tool
    # axis (the design figure), a 0.3 m disc.
    payload_mass: 1.0
    payload_com: [0.0, 0.0, 0.05]
    payload_radius: 0.15
    # Gearbox inertias known to +-25 % (the armature is an estimate: usv_arm_common/model.py), link masses to +-5 %
    # (CAD figures against a real arm with cables), drawn per run from plant_seed.
    armature_error: 0.25
    link_mass_error: 0.05
    # Joint friction the servo does not know. Harmonic-drive arms of the Gen3's class: Gaz et al. (IEEE RA-L
    # 2019) identified Coulomb-like levels of 0.3-1.3 N m on the Franka Panda. The Gen3 closes a torque loop on
    # the torque sensor of every actuator, which rejects most of the gearbox's friction; what its velocity loop
    # still meets is taken as 10 % of 0.8 N m (large actuators) and 0.2 N m (small): an assumption, with static
    # friction 1.3x that (a Stribeck dip) and a little viscous friction.
    friction_coulomb: [0.08, 0.08, 0.08, 0.08, 0.02, 0.02, 0.02]
    friction_static: [0.104, 0.104, 0.104, 0.104, 0.026, 0.026, 0.026]
    friction_viscous: [0.05, 0.05, 0.05, 0.05, 0.01, 0.01, 0.01]
  # The controllers are told the path's nominal latency, 2 ms, and plan for the instant their command acts (delay
  # compensation). The plant's realised delay is 2 or 3 ms, 2.5 ms on average: each command's effect is rounded up
  # to the next 1 ms cycle (gen3_sim/command_path.py), which the nominal figure leaves out, as a user's datasheet
  # figure would; the observer's delay estimate finds the rest online. Their tuning for this world: bench/sweep.py --world realistic --seeds 3 (docs/sweep_realistic.md).
  mpc_node:
    command_delay_s: 0.002
    predictor: cv                       # on the estimate, constant velocity scored best (the AR: ideal world)
  ik_node:
    command_delay_s: 0.002
    ik_gain_pos: 100.0                  # bench/ik_gain.py's choice in this world (edge: 160 / 60 and 250 / 30)
    ik_gain_rot: 30.0
  dls_node:
    command_delay_s: 0.002              # dls_gain: the default 15 is this world's choice too (edge: 30)
  observer_node:
    # The command latency a user measures on the arm (a step test) or takes from the path's description: the
    # observer places each command switch there and refines it online within +-4 ms (jitter, the 1 ms cycle).
    command_delay_s: 0.002
  usv_state_estimator:
    imu_rate_hz: 100.0
    imu_lever_arm: *imu_lever
    gnss_lever_arm: *gnss_lever
    imu_latency_s: *imu_latency
    gnss_latency_s: *gnss_latency
    imu_mounting_rpy: *imu_mounting
    heading_aiding: gnss_heading
    heading_baseline: [2.0, 0.0, 0.0]   # secondary minus primary antenna: [0.8, 0, 1.5] - [-1.2, 0, 1.5]
    heading_latency_s: *gnss_latency
    mag_declination_deg: *declination
    gyro_noise_density: *gyro_nd
    accel_noise_density: *acc_nd
    gyro_bias_random_walk: *gyro_rw
    accel_bias_random_walk: *acc_rw
# What the estimator is told of the installation is the truth above plus a survey error drawn per run
# (experiment/world.py, World.surveyed). Simrad MS70 installation manual, "Dimensional survey accuracy
# requirements": MRU roll +-0.02 deg, pitch and heading +-0.05 deg, positions +-0.05 m, a heading sensor +-0.1 deg,
# taken as 2 sigma; a survey contractor's +-0.02 m (95 %) for the lever arms (geosight3d.com), so 1 cm per axis;
# latencies known to 2 ms (time stamping on the receiver's PPS is within 1 ms, QPS "Timing in QINSy"; the
# driver's part of the latency less well); the declination to WMM2025's uncertainty at the datum's horizontal field
# (NOAA's GeomagnetismHeader.h: sqrt(0.26^2 + (5417 / 13,569 nT)^2) = 0.48 deg).
survey:
  lever_arm_m: 0.01
  mounting_deg: [0.01, 0.025, 0.025]
  heading_baseline_deg: 0.05
  latency_s: 0.002
  declination_deg: 0.48
