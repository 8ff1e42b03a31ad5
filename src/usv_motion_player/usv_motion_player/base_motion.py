"""Base (USV) motion from a bag, as numpy arrays: the one reader the player, the oracle controller and the
evaluation share.

`load_base_motion(path)` accepts the three kinds of source a user has:
- geometry_msgs/PoseStamped (+ TwistStamped / AccelStamped beside it, else differentiated smoothly);
- sensor_msgs/Imu only: attitude and body rates from the sensor; translation either zero or estimated from the
  specific force the way a motion reference unit estimates heave (double integration with a high-pass filter);
- nav_msgs/Odometry: pose + body twist, with the mean drift (and mean heading) removed so that `world` is the
  horizontal frame C_h that moves with the mean vessel motion.
Bad samples (NaN/inf, zero quaternion, stamps not increasing) are skipped and counted in `skipped`.

Pure numpy/scipy (no rclpy node; CDR is decoded with vectorised numpy for the fixed layouts, else rclpy's
deserializer), so it is fast: a 180 s, 100 Hz bag loads in a fraction of a second.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from usv_arm_common.rotations import matrix_to_rpy, quat_conj, quat_mul, quat_normalize, quat_to_matrix, slerp

from .bag_io import BagError, BagReader, message_class, short_type
from .waves import GRAVITY

POSE, TWIST, ACCEL = "geometry_msgs/PoseStamped", "geometry_msgs/TwistStamped", "geometry_msgs/AccelStamped"
IMU, ODOM = "sensor_msgs/Imu", "nav_msgs/Odometry"
# doubles after the header (and, for Odometry, after child_frame_id) in each layout
N_FLOATS = {POSE: 7, TWIST: 6, ACCEL: 6, IMU: 37, ODOM: 85}
BASE_TYPES = (POSE, ODOM, IMU)  # preference order when the user does not name the topic
DEFAULT_NAMES = {POSE: "/usv/pose", TWIST: "/usv/twist", ACCEL: "/usv/accel", IMU: "/usv/imu", ODOM: "/odom"}


@dataclass
class BaseMotionTrack:
    """Base motion samples. ``t`` is bag time in seconds relative to the first sample (bag stamp t0_ns).

    p: (N,3) usv origin in world; quat: (N,4) xyzw usv->world; v_body = R^T p'; w_body: body rates;
    a_body = R^T p'' (classical acceleration); dw_body: body angular acceleration.
    """

    t: np.ndarray
    p: np.ndarray
    quat: np.ndarray
    v_body: np.ndarray
    w_body: np.ndarray
    a_body: np.ndarray
    dw_body: np.ndarray
    t0_ns: int = 0
    source: str = ""
    topic: str = ""
    skipped: dict = field(default_factory=dict)
    companions: tuple = ()  # the bag's other topics this track was built from (a pose's twist and accel)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0

    @property
    def period(self) -> float:
        """Median sample period [s]."""
        return float(np.median(np.diff(self.t))) if self.t.size > 1 else 0.0

    def loop_period(self, start_offset: float = 0.0) -> float:
        """Length of one loop of the segment played from start_offset: its span plus one sample period."""
        seg = self.t[self.t >= start_offset - 1e-12]
        return float(seg[-1] - seg[0]) + self.period

    def to_sim_time(self, t_bag, start_offset: float = 0.0, rate: float = 1.0, loop_index: int = 0):
        """t_sim = (t_bag - t_bag0 - start_offset + loop_index * loop_period) / rate (docs/interfaces.md §Time)."""
        t_bag = np.asarray(t_bag, dtype=float)
        shift = loop_index * self.loop_period(start_offset) if loop_index else 0.0
        return (t_bag - start_offset + shift) / rate

    def bag_time(self, t_sim, start_offset: float = 0.0, rate: float = 1.0, loop: bool = False):
        """Inverse of to_sim_time: the bag-relative time shown at sim time t_sim (wrapped if looping)."""
        tb = np.asarray(t_sim, dtype=float) * rate + start_offset
        if loop:
            seg0 = self.t[self.t >= start_offset - 1e-12][0]
            P = self.loop_period(start_offset)
            tb = seg0 + np.mod(tb - seg0, P)
        return tb

    def sample(self, t) -> dict:
        """Interpolated motion at bag-relative times t (clamped at the ends): linear for vectors, slerp for attitude.

        Returns a dict of arrays p, quat, v_body, w_body, a_body, dw_body (shape (..., 3|4)).
        """
        tq = np.atleast_1d(np.asarray(t, dtype=float))
        n = self.t.size
        i = np.clip(np.searchsorted(self.t, tq, side="right") - 1, 0, max(n - 2, 0))
        j = np.minimum(i + 1, n - 1)
        dt = self.t[j] - self.t[i]
        u = np.where(dt > 0, (tq - self.t[i]) / np.where(dt > 0, dt, 1.0), 0.0)
        u = np.clip(u, 0.0, 1.0)[:, None]
        out = {}
        for name in ("p", "v_body", "w_body", "a_body", "dw_body"):
            a = getattr(self, name)
            out[name] = a[i] * (1 - u) + a[j] * u
        out["quat"] = slerp(self.quat[i], self.quat[j], u[:, 0])
        if np.ndim(t) == 0:
            out = {k: v[0] for k, v in out.items()}
        return out

    def sample_sim(self, t_sim, start_offset: float = 0.0, rate: float = 1.0, loop: bool = False) -> dict:
        """Motion at sim time(s), with the same time mapping as the player."""
        return self.sample(self.bag_time(t_sim, start_offset, rate, loop))

    def euler(self) -> np.ndarray:
        """(N, 3) roll, pitch, yaw of the attitude samples."""
        return matrix_to_rpy(quat_to_matrix(self.quat))


# --------------------------------------------------------------------------------------------
# Math helpers
# --------------------------------------------------------------------------------------------


def quat_continuous(q) -> np.ndarray:
    """Flip signs so consecutive quaternions lie in the same hemisphere (needed before filtering components)."""
    q = np.array(q, float)
    if len(q) > 1:
        flips = np.sum(q[1:] * q[:-1], axis=1) < 0
        sign = np.concatenate([[1.0], np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)])
        q *= sign[:, None]
    return q


def yaw_quat(psi) -> np.ndarray:
    psi = np.asarray(psi, float)
    return np.stack([np.zeros_like(psi), np.zeros_like(psi), np.sin(psi / 2), np.cos(psi / 2)], axis=-1)


def derivatives(t, x, window_s: float = 0.25, polyorder: int = 3):
    """Smoothed value, first and second derivative of samples x(t) (axis 0) by a Savitzky-Golay local cubic fit.

    A least-squares polynomial over a window does not amplify noise the way finite differences do. Non-uniform
    sampling is first interpolated onto a uniform grid at the median period, then mapped back.
    """
    from scipy.signal import savgol_filter

    t = np.asarray(t, float)
    x = np.asarray(x, float)
    n = t.size
    if n < polyorder + 2:
        z = np.zeros_like(x)
        return x.copy(), z, z.copy()
    dt = float(np.median(np.diff(t)))
    uniform = np.allclose(np.diff(t), dt, rtol=0.05, atol=1e-6)
    if uniform:
        tg, xg = t, x
    else:
        tg = np.arange(t[0], t[-1] + 0.5 * dt, dt)
        xg = np.stack([np.interp(tg, t, c) for c in np.atleast_2d(x.T)], axis=-1).reshape((tg.size,) + x.shape[1:])
    win = max(int(round(window_s / dt)), polyorder + 2) | 1  # odd window of about window_s
    win = min(win, tg.size if tg.size % 2 == 1 else tg.size - 1)
    if win <= polyorder:
        z = np.zeros_like(x)
        return x.copy(), z, z.copy()
    xs = savgol_filter(xg, win, polyorder, deriv=0, axis=0, mode="interp")
    d1 = savgol_filter(xg, win, polyorder, deriv=1, delta=dt, axis=0, mode="interp")
    d2 = savgol_filter(xg, win, polyorder, deriv=2, delta=dt, axis=0, mode="interp")
    if uniform:
        return xs, d1, d2
    back = []
    for arr in (xs, d1, d2):
        a2 = arr.reshape(tg.size, -1)
        back.append(np.stack([np.interp(t, tg, a2[:, k]) for k in range(a2.shape[1])], axis=-1).reshape(x.shape))
    return tuple(back)


def body_rates_from_quat(t, q, window_s: float = 0.25):
    """Body angular velocity and acceleration from an attitude series: w = 2 Im(q* (x) q'), smoothed."""
    q = quat_continuous(q)
    _, dq, _ = derivatives(t, q, window_s)
    w = 2.0 * quat_mul(quat_conj(q), dq)[:, :3]
    _, dw, _ = derivatives(t, w, window_s)
    return w, dw


def highpass_translation(t, a_world, cutoff_hz: float = 0.03):
    """Position, velocity, acceleration from a world-frame acceleration record, as a motion reference unit does.

    Double integration in the frequency domain with a zero-phase 4th-order high-pass weighting
    H = (f/fc)^4 / (1 + (f/fc)^4): bias and drift below fc vanish, wave motion passes, and p, p', p'' are
    exact derivatives of one another (same weighting). Needs uniform sampling (resampled here if not).
    """
    t = np.asarray(t, float)
    dt = float(np.median(np.diff(t)))
    tg = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    ag = np.stack([np.interp(tg, t, a_world[:, k]) for k in range(3)], axis=-1)
    ag = ag - ag.mean(axis=0)
    n = tg.size
    # Zero padding keeps the circular wrap away from the record. Like a real MRU's heave filter, the estimate
    # needs about 1/fc to settle: expect larger errors in the first and last ~1/fc seconds.
    ext = ag
    nfft = 1 << int(math.ceil(math.log2(2 * n)))
    f = np.fft.rfftfreq(nfft, dt)
    A = np.fft.rfft(ext, n=nfft, axis=0)
    H = (f / cutoff_hz) ** 4 / (1.0 + (f / cutoff_hz) ** 4)
    w = 2 * math.pi * f
    with np.errstate(divide="ignore", invalid="ignore"):
        P = np.where(f[:, None] > 0, -A * H[:, None] / (w[:, None] ** 2), 0.0)
    p = np.fft.irfft(P, n=nfft, axis=0)[:n]
    v = np.fft.irfft(1j * w[:, None] * P, n=nfft, axis=0)[:n]
    a = np.fft.irfft(-(w[:, None] ** 2) * P, n=nfft, axis=0)[:n]
    back = [np.stack([np.interp(t, tg, arr[:, k]) for k in range(3)], axis=-1) for arr in (p, v, a)]
    return tuple(back)


# --------------------------------------------------------------------------------------------
# Decoding
# --------------------------------------------------------------------------------------------


def _align(off: int, n: int) -> int:
    return (off + n - 1) // n * n


def decode_floats(type_name: str, datas: list[bytes]):
    """(stamps_ns (N,), floats (N, K)) of a fixed-layout message type, vectorised when every message has the
    same length and frame ids (the usual case); else message by message with rclpy."""
    short = short_type(type_name)
    k = N_FLOATS[short]
    n = len(datas)
    if n == 0:
        return np.zeros(0, np.int64), np.zeros((0, k))
    L = len(datas[0])
    if all(len(d) == L for d in datas) and L >= 16:
        arr = np.frombuffer(b"".join(datas), np.uint8).reshape(n, L)
        if np.all(arr[:, 1] == 1):  # CDR little-endian
            sl1 = arr[:, 12:16].copy().view("<u4")[:, 0]
            if np.all(sl1 == sl1[0]):
                off = 12 + int(sl1[0])  # payload offsets (after the 4-byte encapsulation header)
                ok = True
                if short == ODOM:
                    off = _align(off, 4)
                    if off + 4 + 4 <= L:
                        sl2 = arr[:, 4 + off:8 + off].copy().view("<u4")[:, 0]
                        ok = bool(np.all(sl2 == sl2[0]))
                        off = off + 4 + int(sl2[0])
                    else:
                        ok = False
                off = _align(off, 8)
                if ok and 4 + off + 8 * k == L:
                    sec = arr[:, 4:8].copy().view("<i4")[:, 0].astype(np.int64)
                    nsec = arr[:, 8:12].copy().view("<u4")[:, 0].astype(np.int64)
                    vals = arr[:, 4 + off:4 + off + 8 * k].copy().view("<f8")
                    return sec * 1_000_000_000 + nsec, vals
    return _decode_slow(short, datas)


def _decode_slow(short: str, datas):
    from rclpy.serialization import deserialize_message

    cls = message_class(short)
    k = N_FLOATS[short]
    stamps = np.zeros(len(datas), np.int64)
    vals = np.full((len(datas), k), np.nan)
    for i, d in enumerate(datas):
        try:
            m = deserialize_message(d, cls)
        except Exception:
            continue  # undecodable sample: NaN row, skipped and counted by the caller
        stamps[i] = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        if short == POSE:
            pp, o = m.pose.position, m.pose.orientation
            vals[i] = [pp.x, pp.y, pp.z, o.x, o.y, o.z, o.w]
        elif short in (TWIST, ACCEL):
            a = m.twist if short == TWIST else m.accel
            vals[i] = [a.linear.x, a.linear.y, a.linear.z, a.angular.x, a.angular.y, a.angular.z]
        elif short == IMU:
            o, w, la = m.orientation, m.angular_velocity, m.linear_acceleration
            vals[i] = ([o.x, o.y, o.z, o.w] + list(m.orientation_covariance) + [w.x, w.y, w.z]
                       + list(m.angular_velocity_covariance) + [la.x, la.y, la.z]
                       + list(m.linear_acceleration_covariance))
        elif short == ODOM:
            pp, o = m.pose.pose.position, m.pose.pose.orientation
            tw = m.twist.twist
            vals[i] = ([pp.x, pp.y, pp.z, o.x, o.y, o.z, o.w] + list(m.pose.covariance)
                       + [tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z]
                       + list(m.twist.covariance))
    return stamps, vals


def _clean(t_ns, vals, cols, counts: dict):
    """Keep rows with finite values in `cols` and strictly increasing stamps; count what is dropped."""
    good = np.all(np.isfinite(vals[:, cols]), axis=1)
    counts["non_finite"] = counts.get("non_finite", 0) + int((~good).sum())
    keep = np.zeros(len(t_ns), bool)
    last = None
    back = 0
    for i in np.flatnonzero(good):  # sequential: a backwards stamp is judged against the last kept one
        if last is None or t_ns[i] > last:
            keep[i] = True
            last = t_ns[i]
        else:
            back += 1
    counts["stamp_not_increasing"] = counts.get("stamp_not_increasing", 0) + back
    return keep


def _topic_arrays(reader: BagReader, topic: str, raw_all: dict):
    tname = short_type(reader.type_of(topic))
    raw = raw_all[topic]
    log_ns = np.asarray(raw[0], np.int64)
    stamps, vals = decode_floats(tname, raw[1])
    if stamps.size and np.all(stamps == 0):
        stamps = log_ns  # unstamped publisher: use the recording time
    return stamps, vals


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------


def choose_base_topic(reader: BagReader, base_topic: str | None = None) -> tuple[str, str]:
    """(topic, short type) of the base-motion source: the named one, else by type (PoseStamped > Odometry > Imu)."""
    types = {}
    for name, info in reader.topics.items():
        try:
            types[name] = short_type(info.type)
        except BagError:
            continue
    if base_topic:
        if base_topic not in types:
            raise BagError(f"{reader.path}: topic '{base_topic}' not in the bag (it has: {', '.join(sorted(types))})")
        if types[base_topic] not in BASE_TYPES:
            raise BagError(f"{reader.path}: topic '{base_topic}' is {types[base_topic]}; expected one of "
                           + ", ".join(BASE_TYPES))
        return base_topic, types[base_topic]
    for bt in BASE_TYPES:
        cands = [n for n, ty in types.items() if ty == bt and reader.topics[n].count > 0]
        if len(cands) == 1:
            return cands[0], bt
        if len(cands) > 1:
            if DEFAULT_NAMES[bt] in cands:
                return DEFAULT_NAMES[bt], bt
            raise BagError(f"{reader.path}: several {bt} topics ({', '.join(sorted(cands))}); "
                           "choose one with base_topic")
    raise BagError(f"{reader.path}: no usable base-motion topic (need PoseStamped, Odometry or Imu; "
                   f"the bag has: {', '.join(f'{n} [{t}]' for n, t in sorted(types.items())) or 'nothing'})")


def check_bag(path, base_topic: str | None = None) -> tuple[str, str]:
    """(topic, short type) of the base-motion source, from the bag's summary alone (no message decoded): BagError
    unless it opens and has a base-motion topic with 2 samples or more. What run_experiment.py checks before it
    starts a node; the samples' own values are checked where they are read (load_base_motion, in the player)."""
    reader = BagReader(path)
    topic, kind = choose_base_topic(reader, base_topic)
    if reader.topics[topic].count < 2:
        raise BagError(f"{reader.path}: topic '{topic}' has {reader.topics[topic].count} samples; a base motion "
                       "needs 2 or more")
    return topic, kind


def _companion(reader: BagReader, base_topic: str, want: str) -> str | None:
    cands = [n for n, i in reader.topics.items() if i.type and short_type(i.type) == want and i.count > 0]
    if not cands:
        return None
    ns = base_topic.rsplit("/", 1)[0]
    same_ns = [c for c in cands if c.rsplit("/", 1)[0] == ns]
    if len(same_ns) == 1:
        return same_ns[0]
    return cands[0] if len(cands) == 1 else None


def _interp_rows(t_src, v_src, t_dst):
    return np.stack([np.interp(t_dst, t_src, v_src[:, k]) for k in range(v_src.shape[1])], axis=-1)


def load_base_motion(path, base_topic: str | None = None, imu_translation: str = "zero",
                     odom_remove_drift: bool = True, smoothing_window_s: float = 0.25,
                     highpass_cutoff_hz: float = 0.03, reader: BagReader | None = None) -> BaseMotionTrack:
    """Read the base motion of a bag (rosbag2 dir or .mcap) into a BaseMotionTrack. Raises BagError."""
    if imu_translation not in ("zero", "highpass"):
        raise BagError(f"imu_translation is '{imu_translation}'; expected 'zero' or 'highpass'")
    reader = reader or BagReader(path)
    topic, kind = choose_base_topic(reader, base_topic)
    counts: dict = {}
    wanted = [topic] + ([c for c in (_companion(reader, topic, TWIST), _companion(reader, topic, ACCEL)) if c]
                        if kind == POSE else [])
    raw = reader.raw_by_topic(wanted)  # one pass over the file for all needed topics
    t_ns, vals = _topic_arrays(reader, topic, raw)
    if kind == POSE:
        cols = list(range(7))
    elif kind == IMU:
        cols = list(range(4)) + list(range(13, 16)) + list(range(25, 28))
    else:
        cols = list(range(7)) + list(range(43, 49))
    keep = _clean(t_ns, vals, cols, counts)
    qidx = slice(3, 7) if kind in (POSE, ODOM) else slice(0, 4)
    norms = np.linalg.norm(np.nan_to_num(vals[:, qidx]), axis=1)
    bad_q = keep & (norms < 1e-6)
    counts["zero_quaternion"] = int(bad_q.sum())
    keep &= ~bad_q
    t_ns, vals = t_ns[keep], vals[keep]
    if t_ns.size < 2:
        raise BagError(f"{reader.path}: topic '{topic}': fewer than 2 usable samples "
                       f"({sum(counts.values())} skipped: {counts})")
    t0 = int(t_ns[0])
    t = (t_ns - t0) * 1e-9
    w_win = smoothing_window_s

    if kind == POSE:
        p = vals[:, :3]
        q = quat_continuous(quat_normalize(vals[:, 3:7]))
        R = quat_to_matrix(q)
        comp = {}
        for want in (TWIST, ACCEL):
            ct = _companion(reader, topic, want)
            if ct is not None:
                ct_ns, cv = _topic_arrays(reader, ct, raw)
                ck = _clean(ct_ns, cv, list(range(6)), {})
                if ck.sum() >= 2:
                    comp[want] = _interp_rows((ct_ns[ck] - t0) * 1e-9, cv[ck], t)
        if TWIST not in comp or ACCEL not in comp:  # (a pose+twist+accel bag needs no Savitzky-Golay: no scipy)
            _, dp, ddp = derivatives(t, p, w_win)
        if TWIST in comp:
            v_body, w_body = comp[TWIST][:, :3], comp[TWIST][:, 3:]
        else:
            v_body = np.einsum("nji,nj->ni", R, dp)
            w_body, _ = body_rates_from_quat(t, q, w_win)
        if ACCEL in comp:
            a_body, dw_body = comp[ACCEL][:, :3], comp[ACCEL][:, 3:]
        else:
            a_body = np.einsum("nji,nj->ni", R, ddp)
            _, dw_body, _ = derivatives(t, w_body, w_win)
        source = "pose" + ("+twist" if TWIST in comp else "") + ("+accel" if ACCEL in comp else "")
    elif kind == IMU:
        q = quat_continuous(quat_normalize(vals[:, 0:4]))
        w_body = vals[:, 13:16]
        _, dw_body, _ = derivatives(t, w_body, w_win)
        R = quat_to_matrix(q)
        if imu_translation == "highpass":
            f = vals[:, 25:28]
            a_world = np.einsum("nij,nj->ni", R, f) + GRAVITY  # p'' = R f + g
            p, dp, ddp = highpass_translation(t, a_world, highpass_cutoff_hz)
            v_body = np.einsum("nji,nj->ni", R, dp)
            a_body = np.einsum("nji,nj->ni", R, ddp)
        else:
            p = np.zeros((t.size, 3))
            v_body = np.zeros((t.size, 3))
            a_body = np.zeros((t.size, 3))
        source = f"imu(translation={imu_translation})"
    else:  # Odometry
        p = vals[:, :3].copy()
        q = quat_continuous(quat_normalize(vals[:, 3:7]))
        v_body, w_body = vals[:, 43:46].copy(), vals[:, 46:49].copy()
        R = quat_to_matrix(q)
        v_world = np.einsum("nij,nj->ni", R, v_body)
        if odom_remove_drift:
            p, q, v_world = remove_drift(t, p, q, v_world)
            R = quat_to_matrix(q)
            v_body = np.einsum("nji,nj->ni", R, v_world)
        _, ddp, _ = derivatives(t, v_world, w_win)
        a_body = np.einsum("nji,nj->ni", R, ddp)
        _, dw_body, _ = derivatives(t, w_body, w_win)
        source = "odometry" + ("(drift removed)" if odom_remove_drift else "")
    return BaseMotionTrack(t=t, p=np.ascontiguousarray(p), quat=q, v_body=np.ascontiguousarray(v_body),
                           w_body=np.ascontiguousarray(w_body), a_body=np.ascontiguousarray(a_body),
                           dw_body=np.ascontiguousarray(dw_body), t0_ns=t0, source=source, topic=topic,
                           skipped={k: v for k, v in counts.items() if v}, companions=tuple(wanted[1:]))


def remove_drift(t, p, q, v_world=None):
    """Remove the mean motion: linear trend of position (and its slope from the velocity) and the mean heading.

    What remains is the wave-frequency motion in a frame that moves and turns with the vessel's mean course.
    """
    A = np.column_stack([np.ones_like(t), t])
    coef, *_ = np.linalg.lstsq(A, p, rcond=None)
    p = p - A @ coef
    R = quat_to_matrix(q)
    heading = matrix_to_rpy(R)[:, 2]
    mean_yaw = float(np.angle(np.mean(np.exp(1j * heading))))
    qz = yaw_quat(np.full(len(t), -mean_yaw))
    q = quat_continuous(quat_mul(qz, q))
    Rz = quat_to_matrix(qz[:1])[0]
    p = p @ Rz.T
    if v_world is not None:
        v_world = (v_world - coef[1]) @ Rz.T
        return p, q, v_world
    return p, q
