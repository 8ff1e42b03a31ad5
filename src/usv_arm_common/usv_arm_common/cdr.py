"""sensor_msgs/JointState read straight from its serialized bytes (CDR, as DDS delivers it), for a node that
takes a thousand of them a second: rclpy's deserialisation builds a Python message object of 23 fields for each,
which costs about five times the take itself (usv_arm_common.intake).

The layout (OMG XCDR1, little or big endian from the encapsulation header): the stamp (int32 s, uint32 ns), the
frame id and the names as strings (uint32 length with the NUL, the bytes, 4-aligned), then position, velocity and
effort as a uint32 count and that many float64, 8-aligned relative to the payload after the 4-byte header.
A sim publishes every sample with the same frame id and names, so the arrays sit at the same offsets in every
message: the decoder remembers the offsets of the last layout it parsed, keyed by its length and the bytes of the
frame id and names, and parses in full whenever those differ.
"""
from __future__ import annotations

import struct

import numpy as np


class CdrError(ValueError):
    """Bytes that are not a serialized JointState."""


class JointStateDecoder:
    def __init__(self):
        self._layout = None  # (length, names_end, header-and-names bytes, names, [(offset, n)] x 3, dtype)

    def decode(self, b: bytes):
        """(stamp_ns, names, position, velocity, effort): names a tuple of str, the arrays float64 (copies)."""
        lay = self._layout
        if lay is None or len(b) != lay[0] or b[12:lay[1]] != lay[2]:
            lay = self._layout = self._parse(b)
        _, _, _, names, arrays, dt = lay
        sec, nsec = struct.unpack_from("<iI" if dt == "<f8" else ">iI", b, 4)
        out = [np.frombuffer(b, dt, n, off).astype(np.float64) for off, n in arrays]
        return sec * 1_000_000_000 + nsec, names, out[0], out[1], out[2]

    @staticmethod
    def _parse(b: bytes):
        if len(b) < 4 or b[0] != 0 or b[1] not in (0, 1):
            raise CdrError("not a CDR payload (encapsulation header)")
        le = b[1] == 1
        u32 = struct.Struct("<I" if le else ">I")
        pos = 12  # encapsulation header, stamp

        def align(pos, k):
            return pos + (-(pos - 4)) % k

        def string(pos):
            pos = align(pos, 4)
            (n,) = u32.unpack_from(b, pos)
            s = b[pos + 4:pos + 4 + n]
            if n < 1 or len(s) != n:
                raise CdrError("string runs past the message")
            return s[:-1].decode(), pos + 4 + n

        try:
            _, pos = string(pos)  # frame_id
            (count,) = u32.unpack_from(b, align(pos, 4))
            pos = align(pos, 4) + 4
            names = []
            for _ in range(count):
                name, pos = string(pos)
                names.append(name)
            names_end = pos
            arrays = []
            for _ in range(3):
                pos = align(pos, 4)
                (n,) = u32.unpack_from(b, pos)
                pos += 4
                if n:
                    pos = align(pos, 8)
                arrays.append((pos, n))
                pos += 8 * n
        except struct.error:
            raise CdrError("message shorter than its counts say") from None
        if pos > len(b):
            raise CdrError("message shorter than its counts say")
        return len(b), names_end, bytes(b[12:names_end]), tuple(names), arrays, "<f8" if le else ">f8"


class JointStateEncoder:
    """The other way: serialized JointState bytes for fixed names and frame id, from the stamp and three arrays of
    the names' length (the sim's 1 kHz joint states: filling a message object and converting it was most of the
    cost of publishing one). The layout is taken once from rclpy's own serialisation of a template, so the bytes
    are what rclpy would write for the same values; rclpy's Publisher.publish takes bytes as they are."""

    def __init__(self, names, frame_id: str = ""):
        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import JointState

        m = JointState()
        m.name, m.header.frame_id = list(names), frame_id
        n = len(m.name)
        m.position = m.velocity = m.effort = [0.0] * n
        self._template = serialize_message(m)
        _, _, _, _, arrays, dt = JointStateDecoder._parse(self._template)
        if dt != "<f8":
            raise CdrError("this encoder writes little-endian CDR only")
        self._offsets = [off for off, _n in arrays]
        self._n = n
        self._stamp = struct.Struct("<iI")

    def encode(self, stamp_ns: int, position, velocity, effort) -> bytes:
        b = bytearray(self._template)
        self._stamp.pack_into(b, 4, *divmod(int(stamp_ns), 1_000_000_000))
        k = 8 * self._n
        for off, a in zip(self._offsets, (position, velocity, effort)):
            raw = np.asarray(a, dtype="<f8").tobytes()
            if len(raw) != k:
                raise CdrError(f"{len(raw) // 8} values for {self._n} names")
            b[off:off + k] = raw
        return bytes(b)
