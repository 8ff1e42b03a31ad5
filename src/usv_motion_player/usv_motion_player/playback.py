"""The player's schedule, without ROS: which sample (base motion or pass-through message) is due at which sim time.

Sim time (docs/interfaces.md §Time): t_sim = (t_bag - t_bag0 - start_offset) / rate, continuous across loops
(loop k adds k * loop_period / rate, loop_period = segment span + one sample period). Base samples are either
the bag's own (interpolation-free) or resampled at `publish_rate` on a uniform sim-time grid. `emit_until(limit)`
returns, in time order and once each, every item with stamp <= limit: the node calls it with clock + lookahead
(lockstep) or with the elapsed wall time (real time).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base_motion import BaseMotionTrack


@dataclass
class BaseSample:
    stamp_ns: int
    p: np.ndarray
    quat: np.ndarray
    v_body: np.ndarray
    w_body: np.ndarray
    a_body: np.ndarray
    dw_body: np.ndarray


@dataclass
class PassThrough:
    stamp_ns: int
    topic: str
    data: bytes


class Schedule:
    def __init__(self, track: BaseMotionTrack, start_offset: float = 0.0, rate: float = 1.0, loop: bool = False,
                 duration_s: float = 0.0, publish_rate: float = 0.0, passthrough=()):
        """passthrough: iterable of (topic, bag_time_ns, cdr bytes); times are mapped like the base samples."""
        if start_offset < 0 or start_offset >= track.duration:
            raise ValueError(f"start_offset_s {start_offset} is outside the bag (0 .. {track.duration:.3f} s)")
        self.track = track
        self.start_offset = float(start_offset)
        self.rate = float(rate)
        self.loop = bool(loop)
        self.duration_ns = int(round(duration_s * 1e9)) if duration_s > 0 else None
        self.publish_rate = float(publish_rate)
        seg = np.flatnonzero(track.t >= start_offset - 1e-12)
        self.seg_idx = seg
        # sim times of one loop, in ns (rounded once so lockstep stamps compare exactly)
        self.seg_ns = np.round((track.t[seg] - start_offset) / rate * 1e9).astype(np.int64)
        self.loop_ns = int(round(track.loop_period(start_offset) / rate * 1e9))
        pt = []
        for topic, t_ns, data in passthrough:
            t_rel = (t_ns - track.t0_ns) * 1e-9
            if t_rel < start_offset - 1e-12 or t_rel > track.t[-1] + 1e-12:
                continue
            pt.append((int(round((t_rel - start_offset) / rate * 1e9)), topic, data))
        pt.sort(key=lambda x: x[0])
        self.pt_ns = np.array([x[0] for x in pt], np.int64)
        self.pt_items = pt
        self.i = 0  # next base index in the loop (or grid index with publish_rate)
        self.j = 0  # next pass-through index in the loop
        self.loop_base = 0
        self.loop_pt = 0
        self.done = False
        self.published = 0
        self.newest_base_ns: int | None = None  # stamp of the newest base sample emitted

    @property
    def loops(self) -> int:
        """Completed loops of the base samples."""
        return self.loop_base

    def _next_base_ns(self) -> int | None:
        if self.publish_rate > 0:
            ns = int(round(self.i * 1e9 / self.publish_rate))
            if not self.loop and ns > self.seg_ns[-1]:
                return None
            return ns
        if self.i >= self.seg_ns.size:
            if not self.loop:
                return None
            self.i, self.loop_base = 0, self.loop_base + 1
        return int(self.seg_ns[self.i]) + self.loop_base * self.loop_ns

    def _next_pt_ns(self) -> int | None:
        if not self.pt_items:
            return None
        if self.j >= len(self.pt_items):
            if not self.loop:
                return None
            self.j, self.loop_pt = 0, self.loop_pt + 1
        return int(self.pt_ns[self.j]) + self.loop_pt * self.loop_ns

    def _base_at(self, ns: int) -> BaseSample:
        if self.publish_rate > 0:
            s = self.track.sample_sim(ns * 1e-9, self.start_offset, self.rate, self.loop)
            return BaseSample(ns, s["p"], s["quat"], s["v_body"], s["w_body"], s["a_body"], s["dw_body"])
        k = self.seg_idx[self.i]
        tr = self.track
        return BaseSample(ns, tr.p[k], tr.quat[k], tr.v_body[k], tr.w_body[k], tr.a_body[k], tr.dw_body[k])

    def emit_through(self, limit_ns: int) -> list:
        """Like emit_until, and on past limit_ns up to and including the first base sample at or after it (if
        the record has one): a consumer that interpolates at limit_ns then has a sample on each side of it,
        however sparse or gappy the record is."""
        out = self.emit_until(limit_ns)
        while not self.done and (self.newest_base_ns is None or self.newest_base_ns < limit_ns):
            nb = self._next_base_ns()
            if nb is None or (self.duration_ns is not None and nb > self.duration_ns):
                break
            more = self.emit_until(nb)
            if not more:
                break
            out += more
        return out

    def emit_until(self, limit_ns: int) -> list:
        """Every not-yet-emitted item with stamp <= limit_ns (and within duration_s), in stamp order."""
        out = []
        if self.done:
            return out
        while True:
            nb, npt = self._next_base_ns(), self._next_pt_ns()
            if nb is None and npt is None:
                self.done = True
                break
            nxt = min(x for x in (nb, npt) if x is not None)
            if self.duration_ns is not None and nxt > self.duration_ns:
                self.done = True
                break
            if nxt > limit_ns:
                break
            if nb is not None and nb == nxt:
                out.append(self._base_at(nb))
                self.newest_base_ns = nb
                if self.publish_rate > 0 and self.loop:
                    self.loop_base = nb // self.loop_ns  # completed loops of the resampled record
                self.i += 1
                self.published += 1
            else:
                _, topic, data = self.pt_items[self.j]
                out.append(PassThrough(npt, topic, data))
                self.j += 1
        return out


def sim_truth(track: BaseMotionTrack, start_offset: float = 0.0, until_ns: int | None = None,
              stale_ns: int = 200_000_000):
    """The truth as sim_node holds it in lockstep: the player's base samples up to ``until_ns`` (a Schedule's
    stamps and values, as the player publishes them on /usv/truth/*) built into BaseStates as the sim builds them
    from the messages (usv_arm_common.base_samples). ``stale_ns``: the sim's base_stale_s. For the closed loop without
    ROS: the base it gives the arm and the hull sensors is then the sim's, bit for bit."""
    from usv_arm_common.base_samples import BaseSampleBuffer, base_state_from_fields

    sch = Schedule(track, start_offset)
    buf = BaseSampleBuffer(stale_ns)
    items = sch.emit_until(until_ns if until_ns is not None else int(sch.seg_ns[-1]))
    for s in items:
        buf.add(s.stamp_ns, base_state_from_fields((*s.p, *s.quat), (*s.v_body, *s.w_body), (*s.a_body, *s.dw_body)))
    return buf


def gaps(track: BaseMotionTrack, longer_than_s: float) -> list[tuple[float, float]]:
    """(start, end) of every interval between consecutive usable samples longer than ``longer_than_s`` [s, bag
    time from the first sample]: where a bag (or its skipped NaN samples) leaves the motion unknown."""
    d = np.diff(track.t)
    idx = np.flatnonzero(d > longer_than_s)
    return [(float(track.t[i]), float(track.t[i + 1])) for i in idx]


def restamp_cdr(data: bytes, stamp_ns: int) -> bytes:
    """Overwrite header.stamp of a CDR message whose first field is std_msgs/Header (LE or BE)."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    order = "little" if data[1] == 1 else "big"
    return (data[:4] + int(sec).to_bytes(4, order, signed=True) + int(nsec).to_bytes(4, order) + data[12:])


def finite(x) -> bool:
    return bool(np.all(np.isfinite(x)))


__all__ = ["Schedule", "BaseSample", "PassThrough", "restamp_cdr", "gaps", "sim_truth"]
