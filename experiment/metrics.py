"""Metrics of one experiment run, computed from its recording only (pure: numpy + mcap + rclpy.serialization).

The recording is the truth: the simulator's end-effector pose in `world`, the vessel's true pose, the
observer's T_m next to the simulator's true T_m, and the nodes' diagnostics. The reference every run is scored
against is computed here from the task's parameters (task_reference), not taken from the controller (whose
published reference is a diagnostic). Nothing here asks a node for a number.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from usv_arm_common.rotations import (gravity_tilt_angle, matrix_to_rpy, quat_to_matrix, rotation_angle, slerp,
                                      tilt_angle)

EE_TOPIC = "/arm/end_effector_pose"
REF_TOPIC = "/arm/reference_pose"
TM_TOPIC = "/uncertainty_observer/time_constants"
TRUE_TM_TOPIC = "/gen3_sim/true_time_constants"
CMD_TOPIC = "/arm/joint_velocity_command"
DIAG_TOPIC = "/diagnostics"
BASE_POSE_TOPIC = "/usv/pose"          # what the controllers saw: the estimator's output, or the relayed truth
TRUTH_POSE_TOPIC = "/usv/truth/pose"   # the vessel's true pose (the player's ground truth)


@dataclass
class PoseSeries:
    t: np.ndarray  # s (sim time)
    p: np.ndarray  # (N, 3)
    quat: np.ndarray  # (N, 4) xyzw

    @property
    def R(self) -> np.ndarray:
        return quat_to_matrix(self.quat)


@dataclass
class RunRecording:
    """The topics of one run that the metrics and plots need, as arrays keyed by sim-time stamp."""

    ee: PoseSeries
    ref: PoseSeries
    base: PoseSeries | None
    base_truth: PoseSeries | None
    tm_est: tuple[np.ndarray, np.ndarray, list[str]] | None  # t, (N, 7) T_m, names
    tm_true: tuple[np.ndarray, np.ndarray, list[str]] | None
    cmd: tuple[np.ndarray, np.ndarray] | None  # t, (N, 7) velocities
    diagnostics: dict[str, list[tuple[float, dict[str, str]]]] = field(default_factory=dict)
    # The task the run is scored against (ReferenceParams), set by whoever knows it (run_experiment: the
    # controller's parameters); None: the recording's own published reference (tracking_errors).
    task: object | None = None


def _ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def read_recording(path: str | Path) -> RunRecording:
    """Read one run's mcap (written by the experiment's recorder) into arrays."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    types = {
        EE_TOPIC: PoseStamped,
        REF_TOPIC: PoseStamped,
        BASE_POSE_TOPIC: PoseStamped,
        TRUTH_POSE_TOPIC: PoseStamped,
        TM_TOPIC: JointState,
        TRUE_TM_TOPIC: JointState,
        CMD_TOPIC: JointState,
        DIAG_TOPIC: DiagnosticArray,
    }
    poses: dict[str, dict[int, tuple]] = {EE_TOPIC: {}, REF_TOPIC: {}, BASE_POSE_TOPIC: {}, TRUTH_POSE_TOPIC: {}}
    joints: dict[str, dict[int, tuple]] = {TM_TOPIC: {}, TRUE_TM_TOPIC: {}, CMD_TOPIC: {}}
    diags: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _schema, channel, message in reader.iter_messages(topics=list(types)):
            msg = deserialize_message(message.data, types[channel.topic])
            if channel.topic in poses:
                o, q = msg.pose.position, msg.pose.orientation
                poses[channel.topic][_ns(msg.header.stamp)] = (o.x, o.y, o.z, q.x, q.y, q.z, q.w)
            elif channel.topic in joints:
                values = msg.position if channel.topic != CMD_TOPIC else msg.velocity
                joints[channel.topic][_ns(msg.header.stamp)] = (list(msg.name), list(values))
            else:
                t = _ns(msg.header.stamp) / 1e9
                for st in msg.status:
                    diags.setdefault(st.name, []).append((t, {kv.key: kv.value for kv in st.values}))

    def pose_series(topic):
        d = poses[topic]
        if not d:
            return None
        keys = sorted(d)
        a = np.array([d[k] for k in keys], dtype=float)
        return PoseSeries(np.array(keys) / 1e9, a[:, :3], a[:, 3:])

    def joint_series(topic, names=None):
        d = joints[topic]
        if not d:
            return None
        keys = sorted(d)
        names = names or d[keys[0]][0]
        rows = []
        for k in keys:
            n, v = d[k]
            idx = {name: i for i, name in enumerate(n)}
            rows.append([v[idx[j]] if j in idx and idx[j] < len(v) else math.nan for j in names])
        return np.array(keys) / 1e9, np.array(rows, dtype=float), list(names)

    ee, ref = pose_series(EE_TOPIC), pose_series(REF_TOPIC)
    if ee is None or ref is None:
        missing = EE_TOPIC if ee is None else REF_TOPIC
        raise ValueError(f"{path}: the recording has no {missing} messages; the run produced nothing to evaluate")
    true_tm = joint_series(TRUE_TM_TOPIC)
    cmd = joint_series(CMD_TOPIC)
    truth = pose_series(TRUTH_POSE_TOPIC)
    return RunRecording(
        ee=ee,
        ref=ref,
        base=pose_series(BASE_POSE_TOPIC),
        base_truth=truth,
        tm_est=joint_series(TM_TOPIC, true_tm[2] if true_tm else None),
        tm_true=true_tm,
        cmd=(cmd[0], cmd[1]) if cmd else None,
        diagnostics=diags,
    )


def task_reference(t: np.ndarray, reference, truth: PoseSeries | None = None,
                   start_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The task's reference in world at times t, computed by the evaluation itself: (p (N, 3), R (N, 3, 3)).

    ``reference`` is the task (arm_mpc_controller.reference.ReferenceParams: the circle, its period and yaw, and
    what is compensated). With ``compensate='attitude_only'`` the circle rides with the vessel's TRUE position
    (``truth``: /usv/truth/pose, interpolated as the simulator interpolates the bag), not with any controller's
    estimate of it. Every controller is scored against this one reference.
    """
    from arm_mpc_controller.reference import WorldReference

    t = np.asarray(t, dtype=float)
    usv_p = None
    slow = getattr(reference, "frame", "world") == "slow"
    if reference.compensate == "attitude_only" or slow:
        if truth is None or truth.t.size < 2:
            why = ("rides with the vessel (compensate: attitude_only)" if not slow else
                   "is set in the vessel's slow frame (reference_frame: slow)")
            raise ValueError(f"the task's reference {why} but the recording has no {TRUTH_POSE_TOPIC}; record it "
                             "to evaluate the run")
    S = true_slow_frame(t, reference, truth, start_s) if slow else None
    if reference.compensate == "attitude_only":
        usv_p = np.stack([np.interp(t, truth.t, truth.p[:, k]) for k in range(3)], axis=1)
        if S is not None:  # the vessel's position in S
            usv_p = np.einsum("nji,nj->ni", S[1], usv_p - S[0])
    ref = WorldReference(reference).at(t, usv_p=usv_p)
    if S is None:
        return ref.p, ref.R
    from usv_arm_common.slow_frame import compose

    p, R, _v, _w = compose(S, ref.p, ref.R, ref.v, ref.w)
    return p, R


def true_slow_frame(t: np.ndarray, reference, truth: PoseSeries, start_s: float | None = None):
    """S at times t (p, R, v, ω): the slow-frame filter of the task run over the vessel's true pose samples in the
    recording as a controller runs it over its estimate (usv_arm_common.slow_frame): at each time, the samples
    stamped at or before it, extrapolated to it; from ``start_s`` on (the controller's first base sample: the
    estimator publishes once aligned), held at the first sample from there before it."""
    from usv_arm_common.slow_frame import SlowFrameFilter

    t = np.asarray(t, dtype=float)
    f = SlowFrameFilter(reference.slow)
    R = truth.R
    n = t.size
    out = (np.zeros((n, 3)), np.zeros((n, 3, 3)), np.zeros((n, 3)), np.zeros((n, 3)))
    j = 0 if start_s is None else min(int(np.searchsorted(truth.t, start_s - 1e-9)), truth.t.size - 1)
    for i in np.argsort(t, kind="stable"):
        while j < truth.t.size and truth.t[j] <= t[i] + 1e-9:
            f.update(truth.t[j], truth.p[j], R[j])
            j += 1
        if not f.started:  # before the first sample: the first one's
            f.update(truth.t[j], truth.p[j], R[j])
            j += 1
        for k, a in enumerate(f.at([t[i]])):
            out[k][i] = a[0]
    return out


def frame_start(rec: RunRecording) -> float | None:
    """When the task's slow frame starts: at the first base sample the controllers had (/usv/pose), the same
    samples' time for the truth's frame; None without one (the truth's first sample then)."""
    return float(rec.base.t[0]) if rec.base is not None and rec.base.t.size else None


def scored_ticks(rec: RunRecording) -> np.ndarray:
    """Indices into rec.ee of the ticks scored: every end-effector pose the simulator published from the
    controller's first reference on (a controller that stops publishing is still scored, against the task)."""
    return np.flatnonzero(rec.ee.t >= rec.ref.t[0] - 1e-9)


def tracking_errors(rec: RunRecording, reference=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per tick: sim time, position error |p - p_ref| (m) and attitude error angle(R_refᵀ R) (rad) of the arm's
    true pose in world.

    ``reference`` (ReferenceParams): against the task's reference (task_reference), the scorer of every run.
    None: against the reference the controller published for the same tick (matched by exact stamp), for a
    recording whose task is not known; that one is the controller's own view (its estimate of the vessel).
    """
    reference = reference if reference is not None else rec.task
    if reference is not None:
        i = scored_ticks(rec)
        t = rec.ee.t[i]
        p_ref, R_ref = task_reference(t, reference, rec.base_truth, frame_start(rec))
        R_rel = np.einsum("nji,njk->nik", R_ref, rec.ee.R[i])
        return t, np.linalg.norm(rec.ee.p[i] - p_ref, axis=1), rotation_angle(R_rel)
    common, i_ee, i_ref = np.intersect1d(np.round(rec.ee.t * 1e9).astype(np.int64),
                                         np.round(rec.ref.t * 1e9).astype(np.int64), return_indices=True)
    p_err = np.linalg.norm(rec.ee.p[i_ee] - rec.ref.p[i_ref], axis=1)
    R_rel = np.einsum("nji,njk->nik", rec.ref.R[i_ref], rec.ee.R[i_ee])
    return common / 1e9, p_err, rotation_angle(R_rel)


def tilt_errors(rec: RunRecording, reference=None) -> np.ndarray:
    """Per tick (the ticks of tracking_errors): the plate normal's tilt from the reference's [rad]. The task's
    plate is level, so against the task this is the tilt from vertical in C_h (the paper's roll and pitch)."""
    reference = reference if reference is not None else rec.task
    if reference is not None:
        i = scored_ticks(rec)
        _, R_ref = task_reference(rec.ee.t[i], reference, rec.base_truth, frame_start(rec))
        return tilt_angle(rec.ee.R[i], R_ref)
    _, i_ee, i_ref = np.intersect1d(np.round(rec.ee.t * 1e9).astype(np.int64),
                                    np.round(rec.ref.t * 1e9).astype(np.int64), return_indices=True)
    return tilt_angle(rec.ee.R[i_ee], rec.ref.R[i_ref])


def published_reference_offset(rec: RunRecording, reference, warmup_s: float) -> dict:
    """A diagnostic: how far the reference a controller published (its own view: the task seen through its
    estimate of the vessel) lies from the task's, mean over the ticks after the warm-up: position [cm] and
    angle [deg]."""
    t = rec.ref.t[rec.ref.t >= warmup_s]
    if t.size == 0:
        return {"position_cm": None, "attitude_deg": None}
    keep = rec.ref.t >= warmup_s
    p_ref, R_ref = task_reference(t, reference, rec.base_truth, frame_start(rec))
    R_rel = np.einsum("nji,njk->nik", R_ref, rec.ref.R[keep])
    return {"position_cm": float(100.0 * np.linalg.norm(rec.ref.p[keep] - p_ref, axis=1).mean()),
            "attitude_deg": float(np.degrees(rotation_angle(R_rel)).mean())}


def time_constant_error_pct(rec: RunRecording, warmup_s: float) -> float | None:
    """Median over joints of the median |T_hat - T_true| / T_true (%), after warm-up, matched by stamp."""
    if rec.tm_est is None or rec.tm_true is None:
        return None
    te, est, _ = rec.tm_est
    tt, true, _ = rec.tm_true
    common, ie, it = np.intersect1d(np.round(te * 1e9).astype(np.int64), np.round(tt * 1e9).astype(np.int64),
                                    return_indices=True)
    keep = common / 1e9 >= warmup_s
    if not keep.any():
        return None
    rel = np.abs(est[ie][keep] - true[it][keep]) / true[it][keep]
    return float(np.median(np.nanmedian(rel, axis=0)) * 100.0)


def true_time_constant_median_ms(rec: RunRecording, warmup_s: float) -> float | None:
    """Median over joints and time (after the warm-up) of the simulator's true T_m [ms]."""
    if rec.tm_true is None:
        return None
    t, true, _ = rec.tm_true
    keep = t >= warmup_s
    return float(np.median(true[keep]) * 1e3) if keep.any() else None


def _diag_values(rec: RunRecording, node: str, key: str) -> np.ndarray:
    vals = []
    for _t, kv in rec.diagnostics.get(node, []):
        if key in kv:
            try:
                vals.append(float(kv[key]))
            except ValueError:
                pass
    return np.array(vals, dtype=float)


def last_diag(rec: RunRecording, node_prefix: str, key: str) -> float | None:
    for node, entries in rec.diagnostics.items():
        if node.startswith(node_prefix):
            v = _diag_values(rec, node, key)
            if v.size:
                return float(v[-1])
    return None


def saturated_command_pct(rec: RunRecording, u_max, warmup_s: float = 0.0, tol: float = 1e-3) -> float | None:
    """Share (%) of the recorded commands after warm-up with at least one joint at its velocity limit
    (|u_i| >= u_max_i (1 - tol)): how often the arm, not the law, set the pace."""
    if rec.cmd is None:
        return None
    t, u = rec.cmd
    keep = t >= warmup_s
    if not keep.any():
        return None
    at_limit = np.any(np.abs(u[keep]) >= np.asarray(u_max, dtype=float) * (1.0 - tol), axis=1)
    return float(100.0 * at_limit.mean())


def slerp_series(t_src: np.ndarray, q_src: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(N, 4) xyzw quaternions of a series interpolated at times t (slerp; clamped at the ends)."""
    i = np.clip(np.searchsorted(t_src, t, side="right") - 1, 0, len(t_src) - 2)
    dt = t_src[i + 1] - t_src[i]
    u = np.clip((t - t_src[i]) / np.where(dt > 0, dt, 1.0), 0.0, 1.0)
    return slerp(q_src[i], q_src[i + 1], u)


def pose_estimate_errors(t, p, quat, t_true, p_true, quat_true) -> dict:
    """Errors of an estimated pose series against the truth interpolated at its stamps (an estimate stamped t
    is compared with the truth at t: its latency counts as error). Position |Δp| [m]; tilt: the angle between
    the world's vertical in the estimated and in the true body frame (roll and pitch together, what an MRU's
    roll/pitch figure measures, whatever the heading error) [rad];
    heading: the yaw difference [rad]; attitude_full: the angle of R_trueᵀR [rad]. Arrays of per-sample errors."""
    inside = (t >= t_true[0]) & (t <= t_true[-1])
    t, p, quat = t[inside], p[inside], quat[inside]
    pt = np.stack([np.interp(t, t_true, p_true[:, k]) for k in range(3)], axis=1)
    R, Rt = quat_to_matrix(quat), quat_to_matrix(slerp_series(t_true, quat_true, t))
    tilt = gravity_tilt_angle(R, Rt)
    yaw = matrix_to_rpy(R)[:, 2] - matrix_to_rpy(Rt)[:, 2]
    yaw = (yaw + np.pi) % (2 * np.pi) - np.pi
    return {"t": t, "position": np.linalg.norm(p - pt, axis=1), "heave": p[:, 2] - pt[:, 2], "tilt": tilt,
            "heading": yaw, "attitude_full": rotation_angle(np.einsum("nji,njk->nik", Rt, R))}


def base_estimate_rms(rec: RunRecording, warmup_s: float) -> dict:
    """RMS of the base motion the controllers saw (/usv/pose) against the truth (/usv/truth/pose), after the
    warm-up: {'position_cm', 'attitude_deg' (tilt), 'heading_deg'}; None values if either is not recorded."""
    none = {"position_cm": None, "attitude_deg": None, "heading_deg": None}
    if rec.base is None or rec.base_truth is None or rec.base_truth.t.size < 2:
        return none
    e = pose_estimate_errors(rec.base.t, rec.base.p, rec.base.quat, rec.base_truth.t, rec.base_truth.p,
                             rec.base_truth.quat)
    # After the warm-up and up to the run's last tick: the estimator runs ahead of the sim clock in lockstep, and
    # how many of its estimates beyond the end reached the recorder depends on timing, not on the run.
    keep = (e["t"] >= warmup_s) & (e["t"] <= rec.ee.t[-1])
    if not keep.any():
        return none
    rms = lambda x: float(np.sqrt(np.mean(x[keep] ** 2)))  # noqa: E731
    return {"position_cm": rms(e["position"]) * 100.0, "attitude_deg": math.degrees(rms(e["tilt"])),
            "heading_deg": math.degrees(rms(e["heading"]))}


def sensing_floor(ref: PoseSeries, est: PoseSeries, truth: PoseSeries) -> dict:
    """What a perfect arm would still miss by: the plate placed exactly on the reference as the controller sees
    it from the estimated vessel pose (T_true · T_est⁻¹ · T_ref), at each reference stamp within both series.
    Per-sample arrays (t, position [m], attitude [rad], tilt [rad]); no controller can do better on average
    (in lockstep the estimate at a tick is the newest one stamped at or before it)."""
    t = ref.t[(ref.t >= max(est.t[0], truth.t[0])) & (ref.t <= min(est.t[-1], truth.t[-1]))]
    i = np.clip(np.searchsorted(est.t, t + 1e-9, side="right") - 1, 0, est.t.size - 1)  # (float stamps)
    k = np.searchsorted(ref.t, t)
    p_e, R_e = est.p[i], est.R[i]
    p_t = np.stack([np.interp(t, truth.t, truth.p[:, d]) for d in range(3)], axis=1)
    R_t = quat_to_matrix(slerp_series(truth.t, truth.quat, t))
    p_ref, R_ref = ref.p[k], ref.R[k]
    D = np.einsum("nij,nkj->nik", R_t, R_e)   # R_true R_estᵀ
    p_act = np.einsum("nij,nj->ni", D, p_ref - p_e) + p_t
    R_act = np.einsum("nij,njk->nik", D, R_ref)
    return {"t": t, "position": np.linalg.norm(p_act - p_ref, axis=1), "attitude": rotation_angle(D),
            "tilt": tilt_angle(R_act, R_ref)}


def summarise(rec: RunRecording, warmup_s: float, reference=None) -> dict:
    """The error figures of summary.json for one run (errors after `warmup_s` of sim time), against the task's
    reference (``reference``: ReferenceParams; None: rec.task, else the published one, see tracking_errors)."""
    reference = reference if reference is not None else rec.task
    t, p_err, a_err = tracking_errors(rec, reference)
    keep = t >= warmup_s
    if not keep.any():
        raise ValueError(f"the run has no ticks after the {warmup_s} s warm-up: run longer than that")
    p_cm, a_deg = p_err[keep] * 100.0, np.degrees(a_err[keep])
    floor = {"position_cm": None, "attitude_deg": None, "tilt_deg": None}
    if rec.base is not None and rec.base_truth is not None and rec.base.t.size > 1 and rec.base_truth.t.size > 1:
        f = sensing_floor(PoseSeries(rec.ref.t[rec.ref.t >= warmup_s], rec.ref.p[rec.ref.t >= warmup_s],
                                     rec.ref.quat[rec.ref.t >= warmup_s]), rec.base, rec.base_truth)
        if f["t"].size:
            floor = {"position_cm": float(f["position"].mean() * 100.0),
                     "attitude_deg": float(np.degrees(f["attitude"].mean())),
                     "tilt_deg": float(np.degrees(f["tilt"].mean()))}
    return {
        "ticks_evaluated": int(keep.sum()),
        "mean_position_error_cm": float(p_cm.mean()),
        "rms_position_error_cm": float(np.sqrt((p_cm**2).mean())),
        "max_position_error_cm": float(p_cm.max()),
        "mean_attitude_error_deg": float(a_deg.mean()),
        "rms_attitude_error_deg": float(np.sqrt((a_deg**2).mean())),
        "max_attitude_error_deg": float(a_deg.max()),
        "mean_tilt_error_deg": float(np.degrees(tilt_errors(rec, reference)[keep]).mean()),
        "time_constant_error_pct": time_constant_error_pct(rec, warmup_s),
        # the sensing floor: a perfect arm on the estimated vessel pose (= 0 when the truth is relayed)
        "sensing_floor_position_cm": floor["position_cm"],
        "sensing_floor_attitude_deg": floor["attitude_deg"],
        "sensing_floor_tilt_deg": floor["tilt_deg"],
        **({} if reference is None else {
            f"published_reference_offset_{k}": v
            for k, v in published_reference_offset(rec, reference, warmup_s).items()}),
    }


def solve_times_ms(rec: RunRecording, node_prefix: str = "mpc_node") -> tuple[float | None, float | None]:
    """MPC solve time p50 and p99 (ms) over the run, from the controller's diagnostics.

    The node keeps the distribution of every solve and reports its running percentiles; where a recording
    carries per-tick `solve_time_ms` values instead, the percentiles are taken over those.
    """
    p50 = last_diag(rec, node_prefix, "solve_time_p50_ms")
    p99 = last_diag(rec, node_prefix, "solve_time_p99_ms")
    if p50 is not None and p99 is not None:
        return p50, p99
    for node in rec.diagnostics:
        if node.startswith(node_prefix):
            v = _diag_values(rec, node, "solve_time_ms")
            if v.size:
                return float(np.percentile(v, 50)), float(np.percentile(v, 99))
    return None, None


# --------------------------------------------------------------------------------------------------
# Real time: the latency in parts (usv_arm_common.timing's messages)
# --------------------------------------------------------------------------------------------------

# They add up to a command's age at the arm's cycle applying it, counted from its stamp on the wall clock.
LATENCY_PARTS = ("robot_late", "input", "compute", "transport", "pickup")
MISS_CAUSES = ("input", "compute", "transport")  # what makes a command arrive late in the robot's own time


def read_timing(path: str | Path) -> dict[str, np.ndarray]:
    """{topic: rows [stamp, instants...] in ns} of every timing topic (…/timing, …/command_timing) recorded."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray

    rows: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        topics = [c.topic for c in reader.get_summary().channels.values()
                  if c.topic.endswith("/timing") or c.topic.endswith("/command_timing")]
        for _s, channel, message in reader.iter_messages(topics=topics):
            rows.setdefault(channel.topic, []).append(list(deserialize_message(message.data, Float64MultiArray).data))
    return {t: np.array(r, dtype=float) for t, r in rows.items() if r}


def _pcts(x: np.ndarray) -> dict:
    return {"p50": float(np.percentile(x, 50)), "p99": float(np.percentile(x, 99)), "max": float(x.max())}


def latency_parts(controller: np.ndarray, sim: np.ndarray, t_c_s: float, warmup_s: float = 0.0) -> dict | None:
    """Each command's way from its stamp to the arm, joined by stamp (ms; p50/p99/max over the ticks after the
    warm-up): ``robot_late`` (the stamp's instant on the wall clock -> the sim published that tick: the simulated
    robot behind the wall clock, which a real Gen3 never is), ``input`` (-> the newest input the law used came),
    ``compute`` (-> the command published), ``transport`` (-> the sim took it), ``pickup`` (-> the arm's cycle
    applying it: the drive's own delay and its 1 ms cycle). Their sum is the ``age`` at the arm;
    ``age_on_arrival`` is the command's age when the sim took it, from the tick it answers (the robot's own
    time). A command that arrives more than t_c after its tick is a deadline miss, charged to the largest of
    input, compute and transport. Rows: controller [stamp, input_received, published], sim [stamp,
    stamp_on_wall_clock, tick_published, received, applied] (usv_arm_common.timing)."""
    if controller is None or sim is None or not len(controller) or not len(sim):
        return None
    c = {int(r[0]): r for r in controller}
    rows = [(s, c[int(s[0])]) for s in sim if int(s[0]) in c and s[0] >= warmup_s * 1e9]
    if not rows:
        return None
    s = np.array([r[0] for r in rows]) * 1e-6  # ms
    k = np.array([r[1] for r in rows]) * 1e-6
    parts = {"robot_late": s[:, 2] - s[:, 1], "input": k[:, 1] - s[:, 2], "compute": k[:, 2] - k[:, 1],
             "transport": s[:, 3] - k[:, 2], "pickup": s[:, 4] - s[:, 3]}
    age = s[:, 4] - s[:, 1]
    arrival = s[:, 3] - s[:, 2]
    late = arrival > t_c_s * 1e3
    cause = np.argmax(np.stack([parts[p] for p in MISS_CAUSES]), axis=0)
    return {"ticks": len(rows), **{p: _pcts(v) for p, v in parts.items()}, "age": _pcts(age),
            "age_on_arrival": _pcts(arrival), "deadline_misses": int(late.sum()),
            "deadline_misses_by_cause": {p: int((late & (cause == i)).sum()) for i, p in enumerate(MISS_CAUSES)},
            "parts_sum_error_ms": float(np.max(np.abs(sum(parts.values()) - age)))}


def observer_timing(observer: np.ndarray, t_c_s: float, duration_s: float, warmup_s: float = 0.0) -> dict | None:
    """The observer's estimates in real time: its compute (newest joint state received -> published, ms) and the
    share of the control periods after the warm-up in which it published one. Rows [stamp, received, published]."""
    if observer is None or not len(observer):
        return None
    o = observer[observer[:, 0] >= warmup_s * 1e9]
    if not len(o):
        return None
    periods = (duration_s - warmup_s) / t_c_s
    return {"compute": _pcts((o[:, 2] - o[:, 1]) * 1e-6), "periods_published_pct": 100.0 * min(len(o) / periods, 1.0)}
