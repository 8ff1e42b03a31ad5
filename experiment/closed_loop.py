"""The experiment's closed loop without ROS: the cores the nodes wrap, wired with the nodes' timing (pure).

gen3_sim.dynamics.ArmOnMovingBase at its physics step (1 kHz) with the base motion of a bag, the
arm_mpc_controller Controller at t_c (100 Hz) and, for the laws that use it, the uncertainty observer core
(uncertainty_observer.observer.TimeConstantObserver) on every joint state. Timing as docs/interfaces.md's
lockstep protocol, so a figure from here is the figure the nodes would give on the same bag (in lockstep, bit for
bit: the same functions on the same numbers; test/test_world_loop.py holds it to the node graph):

* time in integer ns as the nodes stamp it; a node's seconds are ns * 1e-9, the evaluation's ns / 1e9;
* tick k at t_k = k·t_c: the controller gets every base sample with stamp <= t_k (the player's stamps: bag time
  − start offset in ns, usv_motion_player.playback.Schedule), the joint state stamped t_k, and the observer's T_m
  stamped t_{k-1} (t_k itself with T_m_previous_tick false; tick 0 always its own);
* its command (stamped t_k) acts over (t_k, t_{k+1}]: the sim integrates physics steps from t_k with it, the
  base at the start of each step from the sim's own truth buffer (usv_arm_common.base_samples, fed with the player's
  samples as the sim builds them from the messages: truth_samples);
* the observer processes every joint state in (t_k, t_{k+1}] with the command stamped t_k;
* errors: the sim's end-effector pose of each tick (as it publishes it) against the task's reference on the
  vessel's true position, scored by the evaluation's own code (metrics.summarise on the same series a recording
  gives), the ticks before the warm-up's end left out.

Only used by benches and tests: the experiment itself runs the nodes (run_experiment.py).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np


@dataclass
class BaseFeed:
    """Base samples as a controller is given them: stamps [s, sim time], usv pose in world, body twist/accel."""

    t: np.ndarray
    p: np.ndarray
    quat: np.ndarray     # xyzw
    v_body: np.ndarray
    w_body: np.ndarray
    a_body: np.ndarray

    @classmethod
    def of_track(cls, track, start_offset_s: float = 0.0) -> "BaseFeed":
        """The truth as the player relays it: its samples, re-stamped to sim time as it stamps them (ns)."""
        from usv_motion_player.playback import Schedule

        sch = Schedule(track, start_offset_s)
        ix = sch.seg_idx
        whole = ix.size == track.t.size and np.array_equal(ix, np.arange(ix.size))
        take = (lambda a: a) if whole else (lambda a: a[ix])  # the whole bag: its arrays themselves, no copy
        return cls(sch.seg_ns * 1e-9, take(track.p), take(track.quat), take(track.v_body), take(track.w_body),
                   take(track.a_body))


@dataclass
class ClosedLoopResult:
    mean_position_error_cm: float
    mean_attitude_error_deg: float
    max_position_error_cm: float
    max_attitude_error_deg: float
    step_cpu_ms_mean: float          # CPU time of Controller.step per tick (law + predictor + model)
    step_cpu_ms_p99: float
    time_constant_error_pct: float | None   # median over joints of the median |T̂ − T| / T (laws with observer)
    ticks: int
    statuses: dict = field(default_factory=dict)
    prediction_nrmse: float | None = None
    mean_tilt_error_deg: float = float("nan")   # the plate normal's angle from the reference's (roll and pitch)
    sensing_floor: dict | None = None           # metrics.sensing_floor's means (position_cm, attitude_deg,
                                                # tilt_deg) when the controller is given base_samples


def truth_samples(track, start_offset_s: float = 0.0, until_s: float | None = None, base_stale_s: float = 0.2):
    """The bag's true base motion as sim_node holds it (a usv_arm_common.base_samples.BaseSampleBuffer: the player's
    samples and stamps, the sim's interpolation in integer ns), up to sim time ``until_s`` (None: the whole bag).
    ``.at(t_ns)[0]`` is the BaseState the sim gives the arm and the hull sensors at sim time t_ns."""
    from usv_motion_player.playback import sim_truth

    return sim_truth(track, start_offset_s, None if until_s is None else int(round(until_s * 1e9)),
                     int(round(base_stale_s * 1e9)))


def run_closed_loop(track, config, duration_s: float, warmup_s: float = 3.0, *, start_offset_s: float = 0.0,
                    sim_kwargs: dict | None = None, observer_params=None, model=None,
                    trace: list | None = None, command_path=None, encoders=None,
                    samples: list | None = None, true_tm_period_s: float = 0.05,
                    base_samples=None, base_stale_s: float = 0.2) -> ClosedLoopResult:
    """Run ``config`` (a ControllerConfig) on ``track`` (a BaseMotionTrack) for ``duration_s`` sim seconds.

    sim_kwargs: keyword arguments of ArmOnMovingBase (q0, dt, T_m, T_i, armature, ...; base offset defaults to
    the controller's). observer_params: ObserverParams for the laws that use T_m (default: its defaults).
    trace: a list that gets one (t_k, q, u, position error [m], attitude error [rad]) per tick, warm-up included
    (for investigations: where a law loses the reference, and in which posture).
    command_path: a gen3_sim.command_path.CommandPath between the controller and the drive (delay, jitter, hold);
    None: the command acts at its tick. encoders: a gen3_sim.sensors.JointEncoders that makes the measured joint
    states (quantisation, differenced velocity, noise); None: the arm's own measure().
    true_tm_period_s: how often mpc_true_tm's true T_m is refreshed (the sim node's true_time_constants_period_s).
    base_samples: what the controller is given as base motion (arrays t [sim time], p, quat, v_body, w_body,
    a_body: an estimator's output, BaseFeed, e.g. experiment.world_loop.estimated_base's); None: the bag's truth, as the player relays
    it. The arm, the oracle and the errors always use the truth, as the sim holds it (truth_samples; base_stale_s:
    the sim's). Times as the nodes have them: integer ns, a node's seconds ns * 1e-9, the evaluation's ns / 1e9.
    samples: a list that gets every joint state as (t, measured q, measured q̇, command stamped t_k) and, at each
    tick, ("T", t_k, true T_m): what an observer sees and what it is scored against (bench/observer_tm.py).
    """
    from gen3_sim.dynamics import ArmOnMovingBase
    from uncertainty_observer.observer import ObserverParams, TimeConstantObserver
    from usv_arm_common.model import load_gen3_model
    from usv_arm_common.rotations import matrix_quat_xyzw, matrix_to_quat
    from usv_motion_player.playback import Schedule

    from arm_mpc_controller.controllers import Controller

    t_true_next, T_true_held = 0, None

    if not duration_s > warmup_s >= 0:
        raise ValueError(f"need duration_s > warmup_s >= 0, got {duration_s}, {warmup_s}")
    model = model if model is not None else load_gen3_model()
    off = config.base_offset
    kw = {"base_offset_xyz": tuple(off.xyz), "q0": tuple(config.posture_q)}
    kw.update(sim_kwargs or {})
    if "base_offset_rpy" not in kw and not np.allclose(off.R, np.eye(3)):
        raise ValueError("sim_kwargs must give base_offset_rpy when the controller's base offset is rotated")
    arm = ArmOnMovingBase(model, **kw)
    ctl = Controller(config, model=model, oracle_track=track if config.kind == "oracle" else None,
                     oracle_time_offset=start_offset_s)
    obs = None
    if ctl.uses_T_m and config.kind != "mpc_true_tm":
        from uncertainty_observer.params import model_inertia  # as the node: M(q) of the shared model
        obs = TimeConstantObserver(observer_params or ObserverParams(t_c=ctl.t_c), inertia=model_inertia(model))
    t_c, dt = ctl.t_c, arm.dt
    n_sub = int(round(t_c / dt))
    if abs(n_sub * dt - t_c) > 1e-9:
        raise ValueError(f"t_c ({t_c}) must be a multiple of the physics step ({dt})")
    n_ticks = int(round(duration_s / t_c))
    tc_ns, dt_ns = int(round(t_c * 1e9)), int(round(dt * 1e9))
    tm_period_ns = int(round(true_tm_period_s * 1e9))
    # The truth as the sim holds it, to a second past the end (the player's duration_s is the run's + 1 s).
    truth = truth_samples(track, start_offset_s, n_ticks * t_c + 1.0, base_stale_s)
    fed = BaseFeed.of_track(track, start_offset_s) if base_samples is None else base_samples
    stamps = np.asarray(fed.t)  # sim time of each sample [s]
    i_next = int(np.searchsorted(stamps, -1e-12))  # first sample at or after sim time 0

    def base_at(t_ns: int):
        return truth.at(t_ns)[0]

    def measure():
        if encoders is None:
            return arm.measure()[:2]
        return encoders.measure(arm.q, arm.v)

    u = np.zeros(arm.n)
    drive_u = np.zeros(arm.n)  # what the drive acts on (the command path's output)
    q0, v0 = measure()
    if obs is not None:
        obs.update(0.0, v0, q0)   # the joint state stamped 0 (no command yet: the drive rests)
    if samples is not None:
        samples.append((0.0, q0, v0, u.copy()))
    cpu, tm_err = [], []
    # What the evaluation reads from a recording, tick by tick from the controller's first output on: the sim's
    # end-effector pose (as it publishes it) and the controller's reference; traced: (tick, q, u) of each.
    ee_rows, ref_rows, traced = [], [], []
    statuses: dict[str, int] = {}

    def publish_ee(t_ns: int):
        p_w, R_w = arm.ee_pose_world(base_at(t_ns))
        ee_rows.append((t_ns, [float(x) for x in p_w], matrix_quat_xyzw(R_w)))

    for k in range(n_ticks):
        t_k_ns = k * tc_ns
        t_k = t_k_ns * 1e-9  # the tick as the nodes have it
        while i_next < stamps.size and stamps[i_next] <= t_k + 1e-9:
            j = i_next
            ctl.add_base_sample(stamps[j], fed.p[j], fed.quat[j], fed.v_body[j], fed.w_body[j], fed.a_body[j])
            i_next += 1
        q, qd = (q0, v0) if k == 0 else (q_s, v_s)
        if obs is not None:
            T_m_now = (obs.T_m.copy(), obs.T_m_std.copy())
        elif config.kind == "mpc_true_tm":  # as the sim publishes it: refreshed every true_tm_period_s
            if k == 0 or t_k_ns >= t_true_next:
                T_true_held = arm.true_time_constants()
                t_true_next = t_k_ns + tm_period_ns
            T_m_now = (T_true_held.copy(), None)
        else:
            T_m_now = (None, None)
        # as the node: tick k uses the T_m stamped t_{k-1} (config.T_m_previous_tick), tick 0 its own
        T_m = T_m_prev if (config.T_m_previous_tick and k > 0) else T_m_now
        T_m_prev = T_m_now
        if not ctl.has_base():  # as the node halts before the first base sample (an estimator's comes later)
            if t_k >= warmup_s - 1e-9:
                raise ValueError(f"closed loop: no base sample by the end of the warm-up ({warmup_s} s)")
            statuses["no_base_motion"] = statuses.get("no_base_motion", 0) + 1
            out = None
            u = np.zeros(arm.n)
        else:
            c0 = time.process_time()
            out = ctl.step(t_k, q, qd, *T_m)
            cpu.append(time.process_time() - c0)
            statuses[out.status] = statuses.get(out.status, 0) + 1
        if out is not None:
            ref_rows.append((t_k_ns, np.asarray(out.p_ref_world, dtype=float), matrix_to_quat(out.R_ref_world)))
        if ref_rows:
            publish_ee(t_k_ns)
            if trace is not None:
                traced.append((t_k, q.copy(), out.u.copy()))
        if t_k >= warmup_s - 1e-9:
            if obs is not None or samples is not None:
                T_true = arm.true_time_constants()
                if obs is not None:
                    tm_err.append(np.abs(obs.T_m - T_true) / T_true)
                if samples is not None:
                    samples.append(("T", t_k, T_true))
        u = out.u if out is not None else u
        if command_path is not None:
            command_path.submit(t_k_ns, u)
        if obs is not None:
            obs.command(t_k, u)
        for s in range(n_sub):
            t_s_ns = t_k_ns + s * dt_ns
            if command_path is None:
                drive_u = u
            else:  # the command in force over this physics step (from its start)
                v_path, _ = command_path.at(t_s_ns)
                drive_u = drive_u if v_path is None else v_path
            arm.step(drive_u, base_at(t_s_ns))
            q_s, v_s = measure()
            t_s = (t_s_ns + dt_ns) * 1e-9
            if obs is not None:
                obs.update(t_s, v_s, q_s)
            if samples is not None:
                samples.append((t_s, q_s, v_s, u.copy()))
    if not ref_rows:
        raise ValueError("closed loop: the controller produced no command (no base sample in the whole run)")
    # The pose after the last command, as the sim publishes it at t = duration (the node graph scores it too).
    publish_ee(n_ticks * tc_ns)
    # Scored as the evaluation scores the node graph's recording (metrics.summarise: the task's reference on the
    # vessel's true position, ticks from the controller's first reference on, the warm-up left out).
    from .metrics import PoseSeries, RunRecording, summarise, tracking_errors

    def series(rows):
        return PoseSeries(np.array([r[0] for r in rows]) / 1e9, np.array([r[1] for r in rows], dtype=float),
                          np.array([r[2] for r in rows], dtype=float))

    sch = Schedule(track, start_offset_s)  # /usv/truth/pose as the player stamps it
    truth_pose = PoseSeries(sch.seg_ns / 1e9, track.p[sch.seg_idx], track.quat[sch.seg_idx])
    est_pose = None if base_samples is None else PoseSeries(
        np.round(np.asarray(base_samples.t) * 1e9) / 1e9, np.asarray(base_samples.p), np.asarray(base_samples.quat))
    rec = RunRecording(ee=series(ee_rows), ref=series(ref_rows), base=est_pose, base_truth=truth_pose,
                       tm_est=None, tm_true=None, cmd=None, task=config.reference)
    m = summarise(rec, warmup_s)
    if trace is not None:
        _, p_err, a_err = tracking_errors(rec)
        trace.extend((*x, float(e_p), float(e_r)) for x, e_p, e_r in zip(traced, p_err, a_err))
    floor = None
    if base_samples is not None and m["sensing_floor_position_cm"] is not None:
        floor = {"position_cm": m["sensing_floor_position_cm"], "attitude_deg": m["sensing_floor_attitude_deg"],
                 "tilt_deg": m["sensing_floor_tilt_deg"]}
    cpu_ms = 1e3 * np.array(cpu)
    tm = None
    if tm_err:
        tm = float(np.median(np.median(np.array(tm_err), axis=0)) * 100.0)
    nrmse = ctl.predictor.error_stats()["nrmse_overall"] if ctl.predictor.realisable else None
    return ClosedLoopResult(
        mean_position_error_cm=m["mean_position_error_cm"], mean_attitude_error_deg=m["mean_attitude_error_deg"],
        max_position_error_cm=m["max_position_error_cm"], max_attitude_error_deg=m["max_attitude_error_deg"],
        step_cpu_ms_mean=float(cpu_ms.mean()), step_cpu_ms_p99=float(np.percentile(cpu_ms, 99)),
        time_constant_error_pct=tm, ticks=m["ticks_evaluated"], statuses=statuses,
        prediction_nrmse=None if nrmse is None or not np.isfinite(nrmse) else float(nrmse),
        mean_tilt_error_deg=m["mean_tilt_error_deg"], sensing_floor=floor)
