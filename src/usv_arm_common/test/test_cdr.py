"""JointStateDecoder against rclpy's own serialisation, and Intake's reception order."""
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from usv_arm_common.cdr import CdrError, JointStateDecoder  # noqa: E402
from usv_arm_common.node_utils import reliable_qos  # noqa: E402


def _msg(names, frame, n_pos, n_vel, n_eff, rng, sec=12, nsec=345):
    m = JointState()
    m.name, m.header.frame_id = list(names), frame
    m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
    m.position, m.velocity, m.effort = (list(rng.standard_normal(k)) for k in (n_pos, n_vel, n_eff))
    return m


@pytest.mark.parametrize("names, frame, counts", [
    ([f"joint_{i}" for i in range(1, 8)], "", (7, 7, 7)),
    (["a", "bb", "ccc"], "base", (3, 3, 0)),       # odd string lengths: the padding before the arrays
    (["j"], "abcdefg", (0, 1, 1)),                 # an empty array before the velocities
    ([], "", (0, 0, 0))])
def test_the_decoder_reads_what_rclpy_wrote(names, frame, counts):
    rng = np.random.default_rng(len(names))
    dec = JointStateDecoder()
    for k in range(3):  # the first parses the layout, the next reuse it: the new stamp and values are read
        m = _msg(names, frame, *counts, rng, sec=12 + k, nsec=345 + k)
        ns, got_names, p, v, e = dec.decode(serialize_message(m))
        assert ns == (12 + k) * 1_000_000_000 + 345 + k and list(got_names) == names
        for a, b in zip((p, v, e), (m.position, m.velocity, m.effort)):
            assert a.dtype == np.float64 and np.array_equal(a, np.asarray(b, dtype=float))


def test_a_new_layout_is_parsed_again_and_garbage_is_refused():
    rng = np.random.default_rng(0)
    dec = JointStateDecoder()
    a = _msg(["x1", "x2"], "", 2, 2, 2, rng)
    b = _msg(["y1", "y2"], "", 2, 2, 2, rng)  # same length, other names: must not reuse a's names
    assert list(dec.decode(serialize_message(a))[1]) == ["x1", "x2"]
    assert list(dec.decode(serialize_message(b))[1]) == ["y1", "y2"]
    for junk in (b"", b"\x07\x07\x00\x00", serialize_message(a)[:30]):
        with pytest.raises(CdrError):
            JointStateDecoder().decode(junk)


def test_the_intake_hands_over_two_topics_in_the_order_they_were_received():
    from usv_arm_common.intake import Intake

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("intake_test", context=ctx)
    intake = Intake(node)
    got = []
    try:
        intake.subscribe(Float64, "/intake_a", lambda m, t: got.append(("a", m.data, t)), reliable_qos())
        intake.subscribe(Float64, "/intake_b", lambda m, t: got.append(("b", m.data, t)), reliable_qos())
        pa = node.create_publisher(Float64, "/intake_a", reliable_qos())
        pb = node.create_publisher(Float64, "/intake_b", reliable_qos())
        end = time.monotonic() + 10
        while time.monotonic() < end and not (pa.get_subscription_count() and pb.get_subscription_count()):
            time.sleep(0.01)
        order = ["a", "b", "b", "a", "b", "a", "a", "b"]
        for i, k in enumerate(order):
            (pa if k == "a" else pb).publish(Float64(data=float(i)))
            time.sleep(0.005)
        time.sleep(0.1)
        t0 = time.monotonic()
        assert intake.take() == len(order)
        assert [(k, d) for k, d, _t in got] == [(k, float(i)) for i, k in enumerate(order)]
        stamps = [t for _k, _d, t in got]
        assert all(b >= a for a, b in zip(stamps, stamps[1:])) and t0 - 1.0 < stamps[0] < t0
        assert intake.take() == 0
    finally:
        intake.destroy()
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def test_the_encoder_writes_what_rclpy_reads():
    from rclpy.serialization import deserialize_message

    from usv_arm_common.cdr import JointStateEncoder

    names = [f"joint_{i}" for i in range(1, 8)]
    enc = JointStateEncoder(names)
    rng = np.random.default_rng(5)
    for stamp in (0, 1_999_999_999, 123_456_789_012):
        q, v, tau = rng.standard_normal((3, 7))
        m = deserialize_message(enc.encode(stamp, q, v, tau), JointState)
        assert m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec == stamp
        assert list(m.name) == names and m.header.frame_id == ""
        assert np.array_equal(m.position, q) and np.array_equal(m.velocity, v) and np.array_equal(m.effort, tau)
