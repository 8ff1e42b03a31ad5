"""observer_node in-process: message layout, stamps, name matching, bad messages, stale commands, time backwards."""
import math
import time

import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402

from usv_arm_common.node_utils import ns_to_stamp, reliable_qos, stamp_to_ns  # noqa: E402
from uncertainty_observer.observer_node import ObserverNode  # noqa: E402

pytestmark = pytest.mark.integration
JOINTS = [f"joint_{i}" for i in range(1, 8)]
MS = 1_000_000


@pytest.fixture
def rig():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    obs = ObserverNode(context=ctx, parameter_overrides=[Parameter("diagnostics_period_s", value=0.01)])
    peer = rclpy.create_node("observer_test_peer", context=ctx)
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
    ex.add_node(obs)
    ex.add_node(peer)
    got, diags = [], []
    peer.create_subscription(JointState, "/uncertainty_observer/time_constants", got.append, reliable_qos())
    peer.create_subscription(DiagnosticArray, "/diagnostics", diags.append, reliable_qos())
    js = peer.create_publisher(JointState, "/joint_states", reliable_qos())
    cmd = peer.create_publisher(JointState, "/arm/joint_velocity_command", reliable_qos())

    def spin_until(cond, timeout=10.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end and not cond():
            ex.spin_once(timeout_sec=0.02)
        return cond()

    def msg(ns, names=JOINTS, vel=None):
        m = JointState()
        m.header.stamp = ns_to_stamp(ns)
        m.name = list(names)
        m.position = [0.0] * len(names)
        m.velocity = list(vel) if vel is not None else [0.0] * len(names)
        return m

    # wait for discovery both ways
    assert spin_until(lambda: js.get_subscription_count() > 0 and cmd.get_subscription_count() > 0
                      and obs.pub.get_subscription_count() > 0)
    yield dict(obs=obs, got=got, diags=diags, js=js, cmd=cmd, spin_until=spin_until, msg=msg)
    ex.shutdown()
    obs.destroy_node()
    peer.destroy_node()
    rclpy.shutdown(context=ctx)


def test_layout_lockstep_buffering_and_names(rig):
    obs, got, js, cmd, spin_until, msg = (rig[k] for k in ("obs", "got", "js", "cmd", "spin_until", "msg"))
    js.publish(msg(0))
    assert spin_until(lambda: len(got) == 1)
    m = got[0]
    assert m.header.frame_id == "T_m" and list(m.name) == JOINTS and stamp_to_ns(m.header.stamp) == 0
    assert list(m.position) == [0.05] * 7 and len(m.velocity) == 7 and len(m.effort) == 7
    assert list(m.velocity) == [0.5] * 7  # the std: T_max while nothing is known
    # joint states of (0, 10 ms] wait for the command stamped 0; names reordered in both streams
    rev = JOINTS[::-1]
    for i in range(1, 11):
        js.publish(msg(i * MS, rev, [0.01 * (7 - k) for k in range(7)]))
    assert spin_until(lambda: obs.count["joint_states"] == 11)
    assert len(obs.buffer) == 10 and len(got) == 1
    cmd.publish(msg(0, rev, [0.02 * (7 - k) for k in range(7)]))
    assert spin_until(lambda: len(got) == 2)
    m = got[1]
    assert stamp_to_ns(m.header.stamp) == 10 * MS and len(obs.buffer) == 0
    # κ1 (effort) ≈ q̇ − q̇_d = 0.01 j − 0.02 j for joint_j: the names were matched, not the positions
    # (eq. 4 is still converging on the step the velocities made at 1 ms: the order is what shows the matching)
    assert all(m.effort[j] > m.effort[j + 1] for j in range(6)) and m.effort[0] == pytest.approx(-0.01, rel=0.3)
    assert all(math.isfinite(x) for x in list(m.position) + list(m.velocity))
    assert spin_until(lambda: obs.obs.counters.commands == 1)


def test_bad_messages_time_backwards_and_stale_commands(rig):
    obs, got, diags, js, cmd, spin_until, msg = (rig[k] for k in
                                                 ("obs", "got", "diags", "js", "cmd", "spin_until", "msg"))
    js.publish(msg(0))
    js.publish(msg(MS, JOINTS[:6]))  # missing joint_7
    js.publish(msg(MS, JOINTS + ["gripper"]))  # unknown extra joint
    js.publish(msg(MS, vel=[0.0] * 6 + [float("nan")]))
    cmd.publish(msg(0, vel=[float("nan")] * 7))
    assert spin_until(lambda: obs.count["rejected_names"] == 2 and obs.count["rejected_nan"] == 2)
    js.publish(msg(2 * MS))
    js.publish(msg(2 * MS))  # duplicate (lockstep re-send)
    js.publish(msg(1 * MS))  # backwards, small: dropped
    assert spin_until(lambda: obs.count["duplicates"] == 1 and obs.count["time_backwards"] == 1)
    # No command for tick 0 ever: the test's command publisher is matched, so after LOCKSTEP_COMMAND_WAIT_S of wall
    # time the last one is held
    for i in range(3, 80):
        js.publish(msg(i * MS))
    assert spin_until(lambda: len(got) >= 3 and obs.count["stale_commands"] >= 1)
    stamps = [stamp_to_ns(m.header.stamp) for m in got]
    assert stamps[:3] == [0, 10 * MS, 20 * MS]
    assert all(list(m.position) == [0.05] * 7 for m in got)
    assert spin_until(lambda: any(d.status[0].level == b"\x01" for d in diags))
    keys = {kv.key for kv in diags[-1].status[0].values}
    assert {"stale_commands", "rejected_nan", "excitation", "T_m_spread", "time_backwards", "T_m_std",
            "command_delay_estimate_s", "estimator"} <= keys
    # Clock reset: a jump back by more than clock_reset_s restarts at nominal and processes again
    js.publish(msg(5000 * MS))
    js.publish(msg(0))
    assert spin_until(lambda: obs.count["clock_resets"] == 1 and stamp_to_ns(got[-1].header.stamp) == 0)


def test_positions_feed_the_decoupling_and_missing_ones_are_counted(rig):
    obs, got, diags, js, cmd, spin_until, msg = (rig[k] for k in
                                                 ("obs", "got", "diags", "js", "cmd", "spin_until", "msg"))
    assert obs.obs.inertia is not None  # decouple_with_model defaults to true: M(q) of the shared model
    M = obs.obs.inertia([0.0] * 7)
    assert M.shape == (7, 7) and all(M[i, i] > 0 for i in range(7))
    js.publish(msg(0))
    no_pos = msg(MS)
    no_pos.position = []
    js.publish(no_pos)
    cmd.publish(msg(0))
    for i in range(2, 12):
        js.publish(msg(i * MS))
    cmd.publish(msg(10 * MS))
    assert spin_until(lambda: obs.count["no_positions"] == 1 and len(got) >= 2)
    assert spin_until(lambda: obs.obs.counters.commands == 2)
    assert spin_until(lambda: any(kv.key == "decoupled" and kv.value == "True"
                                  for d in diags for kv in d.status[0].values))


def test_config_file_holds_known_parameters_with_valid_values():
    # config/uncertainty_observer.yaml holds what an installation changes; the defaults live in the table.
    import pathlib

    import yaml

    from usv_arm_common import node_utils as nu
    from uncertainty_observer.params import PARAMS

    cfg = pathlib.Path(__file__).resolve().parents[3] / "config" / "uncertainty_observer.yaml"
    assert set(yaml.safe_load(cfg.read_text())) == {"observer_node"}
    values = nu.check_params_file(str(cfg), "observer_node", PARAMS)
    assert values and set(values) <= set(PARAMS)


def test_independent_mode_has_no_inertia():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = ObserverNode(context=ctx, parameter_overrides=[Parameter("decouple_with_model", value=False)])
        assert node.obs.inertia is None
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


# -- joint states as a robot gives them: any rate, any phase, jitter, gaps ---------------------------------------
T_TRUE = [0.04, 0.05, 0.06, 0.07, 0.05, 0.08, 0.06]


def lag_data(rate_hz, seconds=4.0, seed=0, jitter_s=2e-4, drop=0.01):
    """Commands on the 10 ms ticks and the joint states of first-order lags (T_TRUE) sampled off the grid:
    a random phase, uniform jitter and dropped samples. Returns (commands [(ns, u)], samples [(ns, q, v)])."""
    import numpy as np

    rng = np.random.default_rng(seed)
    T = np.array(T_TRUE)
    n_ticks = int(seconds / 0.01)
    t_tick = np.arange(n_ticks) * 0.01
    phase = rng.uniform(0, 2 * np.pi, 7)
    u = 0.1 * np.sin(2 * np.pi * 0.5 * t_tick[:, None] + phase) + 0.02 * rng.standard_normal((n_ticks, 7))
    period = 1.0 / rate_hz
    s = rng.uniform(0, period) + np.arange(int(seconds * rate_hz) - 1) * period
    s = np.sort(s + rng.uniform(-jitter_s, jitter_s, s.size))
    s = s[(s > 0.0005) & (rng.uniform(size=s.size) >= drop)]
    # exact lag response: state at each tick, then within the tick from it
    v_tick, q_tick = np.zeros((n_ticks, 7)), np.zeros((n_ticks, 7))
    v, q = np.zeros(7), np.zeros(7)
    for k in range(n_ticks):
        v_tick[k], q_tick[k] = v, q
        a = np.exp(-0.01 / T)
        q = q + u[k] * 0.01 + (v - u[k]) * T * (1 - a)
        v = u[k] + (v - u[k]) * a
    samples = []
    for t in s:
        k = min(int(t / 0.01), n_ticks - 1)
        dt = t - t_tick[k]
        a = np.exp(-dt / T)
        samples.append((int(round(t * 1e9)), q_tick[k] + u[k] * dt + (v_tick[k] - u[k]) * T * (1 - a),
                        u[k] + (v_tick[k] - u[k]) * a))
    commands = [(int(round(t_tick[k] * 1e9)), u[k]) for k in range(n_ticks)]
    return commands, samples


def _js(ns, q, v):
    m = JointState()
    m.header.stamp = ns_to_stamp(ns)
    m.name = list(JOINTS)
    m.position = [float(x) for x in q]
    m.velocity = [float(x) for x in v]
    return m


def _feed(ex, obs, pubs, events):
    """Publish (ns, kind, msg) events in stamp order, each taken by the observer before the next goes out (the
    order a robot's topics arrive in; lockstep's protocol too)."""
    key = {"js": "joint_states", "cmd": "commands"}
    for _, kind, m in events:
        before = obs.count[key[kind]] if kind in key else None
        pubs[kind].publish(m)
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.001)
            if before is None or obs.count[key[kind]] > before:
                break


@pytest.mark.parametrize("rate_hz", [250, 500, 1000])
@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_off_grid_jittered_joint_states_are_paired_and_T_m_is_found(rate_hz, mode):
    """Joint states at 250 Hz - 1 kHz with a random phase, jitter and gaps: the observer pairs each with the
    command in force at its stamp, publishes once per control period (lockstep: at every tick; realtime: on its
    timer of ROS time, here /clock) and finds T_m within 20 % from 500 Hz on (at 250 Hz it holds the nominal
    one and says why)."""
    import numpy as np
    from rosgraph_msgs.msg import Clock

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    params = [Parameter("mode", value=mode), Parameter("diagnostics_period_s", value=0.5)]
    if mode == "realtime":  # one callback per message (the batch path: test_the_batch_path_...)
        params += [Parameter("use_sim_time", value=True), Parameter("realtime_batching", value=False)]
    obs = ObserverNode(context=ctx, parameter_overrides=params)
    peer = rclpy.create_node("observer_rate_peer", context=ctx)
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
    ex.add_node(obs)
    ex.add_node(peer)
    try:
        got = []
        peer.create_subscription(JointState, "/uncertainty_observer/time_constants", got.append, reliable_qos())
        pubs = {"js": peer.create_publisher(JointState, "/joint_states", reliable_qos()),
                "cmd": peer.create_publisher(JointState, "/arm/joint_velocity_command", reliable_qos()),
                "clock": peer.create_publisher(Clock, "/clock", reliable_qos())}
        end = time.monotonic() + 10
        while time.monotonic() < end and not (pubs["js"].get_subscription_count() and pubs["cmd"].get_subscription_count()
                                              and obs.pub.get_subscription_count()
                                              and (mode == "lockstep" or pubs["clock"].get_subscription_count())):
            ex.spin_once(timeout_sec=0.02)
        commands, samples = lag_data(rate_hz, seed=rate_hz)
        ev = [(ns, "js", _js(ns, q, v)) for ns, q, v in samples]
        # a command goes out just after its tick (computed from the joint state there): sorts after a sample
        # stamped on the tick itself
        ev += [(ns + 1, "cmd", _js(ns, [0.0] * 7, u)) for ns, u in commands]
        if mode == "realtime":
            ev += [(ns + 2, "clock", Clock(clock=ns_to_stamp(ns))) for ns in range(0, samples[-1][0], MS)]
        ev.sort(key=lambda e: e[0])
        _feed(ex, obs, pubs, ev)
        n_periods = samples[-1][0] // (10 * MS)
        end = time.monotonic() + 20
        while time.monotonic() < end and len(got) < n_periods - 2:
            ex.spin_once(timeout_sec=0.02)
        stamps = [stamp_to_ns(m.header.stamp) for m in got]
        assert n_periods - 3 <= len(got) <= n_periods + 2
        assert all(b > a for a, b in zip(stamps, stamps[1:]))
        if mode == "lockstep":
            assert all(s % (10 * MS) == 0 for s in stamps)  # the ticks, though no sample sits on them
        assert obs.count["stale_commands"] <= 2
        T = np.array(got[-1].position)
        if rate_hz < 500:
            # 4-5 samples per switch window: too few for the tick fit, which says so and holds the nominal T_m
            assert np.all(T == 0.05)
            assert obs.obs.counters.ticks_short > 0.9 * obs.obs.counters.switches
            obs._diagnostics(samples[-1][0])
        else:
            err = np.abs(T / np.array(T_TRUE) - 1.0)
            assert np.all(err <= 0.20), (rate_hz, mode, T, err)
    finally:
        ex.shutdown()
        obs.destroy_node()
        peer.destroy_node()
        rclpy.shutdown(context=ctx)


def test_by_arrival_the_command_acts_when_it_reached_the_robots_computer():
    """Real time on a busy computer: the commands come 3-8 ms after their stamps, and the drive acts on each when
    it arrives. Paired by arrival (on the joint states' clock) the observer still finds T_m within 20 %."""
    import numpy as np
    from rosgraph_msgs.msg import Clock

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    obs = ObserverNode(context=ctx, parameter_overrides=[Parameter("mode", value="realtime"),
                                                         Parameter("command_time", value="arrival"),
                                                         Parameter("use_sim_time", value=True),
                                                         Parameter("realtime_batching", value=False)])
    peer = rclpy.create_node("observer_arrival_peer", context=ctx)
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
    ex.add_node(obs)
    ex.add_node(peer)
    try:
        pubs = {"js": peer.create_publisher(JointState, "/joint_states", reliable_qos()),
                "cmd": peer.create_publisher(JointState, "/arm/joint_velocity_command", reliable_qos()),
                "clock": peer.create_publisher(Clock, "/clock", reliable_qos())}
        end = time.monotonic() + 10
        while time.monotonic() < end and not all(p.get_subscription_count() for p in pubs.values()):
            ex.spin_once(timeout_sec=0.02)
        commands, samples = lag_data(1000, seed=7)  # each command acts from its tick: when it arrives
        rng = np.random.default_rng(7)
        ev = [(ns, "js", _js(ns, q, v)) for ns, q, v in samples]
        ev += [(ns + 1, "cmd", _js(max(ns - int(rng.integers(3, 9)) * MS, 0), [0.0] * 7, u)) for ns, u in commands]
        ev += [(ns + 2, "clock", Clock(clock=ns_to_stamp(ns))) for ns in range(0, samples[-1][0], 10 * MS)]
        ev.sort(key=lambda e: e[0])
        _feed(ex, obs, pubs, ev)
        T = np.array(obs.obs.T_m)
        err = np.abs(T / np.array(T_TRUE) - 1.0)
        assert np.all(err <= 0.20), (T, err)
        assert obs.count["stale_commands"] == 0
    finally:
        ex.shutdown()
        obs.destroy_node()
        peer.destroy_node()
        rclpy.shutdown(context=ctx)


def test_arrival_pairing_needs_real_time():
    from usv_arm_common.node_utils import ParameterError

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        with pytest.raises(ParameterError, match="command_time"):
            ObserverNode(context=ctx, parameter_overrides=[Parameter("command_time", value="arrival")])
    finally:
        rclpy.shutdown(context=ctx)


def test_the_parameter_table_imports_without_rclpy():
    import os
    import subprocess
    import sys

    code = "import sys, uncertainty_observer.params; assert 'rclpy' not in sys.modules, 'rclpy imported'"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert r.returncode == 0, r.stderr


def test_a_lockstep_batch_gives_the_estimates_of_its_samples_one_by_one():
    """The lockstep sim's batch (usv_arm_common.joint_state_batch, a period's samples in one message) and the same
    samples as single JointStates give the same T_m messages, bit for bit; a re-sent batch is one duplicate (its
    tick's T_m goes out again), and a point with too few velocities is rejected alone."""
    import numpy as np
    from trajectory_msgs.msg import JointTrajectory

    from usv_arm_common.joint_state_batch import BatchWriter

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    single = ObserverNode(context=ctx, parameter_overrides=[Parameter("output_topic", value="/tm_single")])
    batched = ObserverNode(context=ctx, parameter_overrides=[Parameter("output_topic", value="/tm_batch"),
                                                             Parameter("joint_state_batch_topic", value="/batch")])
    peer = rclpy.create_node("observer_batch_peer", context=ctx)
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
    for n in (single, batched, peer):
        ex.add_node(n)
    try:
        got = {"single": [], "batch": []}
        peer.create_subscription(JointState, "/tm_single", got["single"].append, reliable_qos())
        peer.create_subscription(JointState, "/tm_batch", got["batch"].append, reliable_qos())
        pub_js = peer.create_publisher(JointState, "/joint_states", reliable_qos())
        pub_batch = peer.create_publisher(JointTrajectory, "/batch", reliable_qos())
        pub_cmd = peer.create_publisher(JointState, "/arm/joint_velocity_command", reliable_qos())

        def spin_until(cond, timeout=5.0):
            end = time.monotonic() + timeout
            while time.monotonic() < end and not cond():
                ex.spin_once(timeout_sec=0.001)
            return cond()

        assert spin_until(lambda: pub_js.get_subscription_count() and pub_batch.get_subscription_count()
                          and pub_cmd.get_subscription_count() == 2 and single.pub.get_subscription_count()
                          and batched.pub.get_subscription_count(), 10.0)
        commands, samples = lag_data(1000, seconds=1.5, seed=3)
        tc = 10 * MS
        periods: dict = {}
        for ns, q, v in samples:  # a period (t_k, t_k + t_c] per batch, stamped t_k
            periods.setdefault((ns - 1) // tc, []).append((ns, q, v))
        tau = np.zeros(7)
        n_single = n_batch = 0
        for k, (c_ns, u) in enumerate(commands):
            pub_cmd.publish(_js(c_ns, [0.0] * 7, u))
            assert spin_until(lambda: single.count["commands"] == k + 1 and batched.count["commands"] == k + 1)
            w = BatchWriter(JOINTS)
            for ns, q, v in periods.get(k, []):
                pub_js.publish(_js(ns, q, v))
                w.add(ns, np.asarray(q, float), np.asarray(v, float), tau)
            n_single += len(periods.get(k, []))
            m = w.take()
            if m is not None:
                n_batch += len(m.points)
                pub_batch.publish(m)
            assert spin_until(lambda: single.count["joint_states"] == n_single
                              and batched.count["joint_states"] == n_batch)
        assert spin_until(lambda: len(got["batch"]) == len(got["single"]) >= 140)
        for a, b in zip(got["single"], got["batch"]):
            assert a.header.stamp == b.header.stamp
            assert (list(a.position), list(a.velocity), list(a.effort)) == \
                (list(b.position), list(b.velocity), list(b.effort))
        assert not np.all(np.array(got["batch"][-1].position) == 0.05)  # it estimated something
        # the last batch again: one duplicate, nothing counted as going backwards
        pub_batch.publish(m)
        assert spin_until(lambda: batched.count["duplicates"] == 1)
        assert batched.count["time_backwards"] == 0 and batched.count["joint_states"] == n_batch
        # a point with six velocities: rejected, the others taken
        last = stamp_to_ns(m.header.stamp) + (m.points[-1].time_from_start.nanosec)
        w = BatchWriter(JOINTS)
        w.add(last + MS, np.zeros(7), np.zeros(7), tau)
        w.add(last + 2 * MS, np.zeros(7), np.zeros(7), tau)
        bad = w.take()
        bad.points[0].velocities = [0.0] * 6
        pub_batch.publish(bad)
        assert spin_until(lambda: batched.count["rejected_names"] == 1 and batched.count["joint_states"] == n_batch + 1)
    finally:
        ex.shutdown()
        for n in (single, batched, peer):
            n.destroy_node()
        rclpy.shutdown(context=ctx)


def test_a_batch_topic_in_real_time_is_refused_naming_the_parameter():
    from usv_arm_common.node_utils import defaults
    from uncertainty_observer.params import PARAMS, check_values

    values = {**defaults(PARAMS), "mode": "realtime", "joint_state_batch_topic": "/b"}
    with pytest.raises(ValueError, match="joint_state_batch_topic"):
        check_values(values)
    check_values({**values, "mode": "lockstep"})


def test_the_batch_path_gives_the_per_sample_paths_T_m():
    """Real time, by arrival: the same recorded sequence (joint states at 1 kHz with jitter and gaps, commands 3-8 ms
    late, a bad sample among them) handed to one observer message by message and to another as the intake gives
    it (joint states as bytes, through JointStateDecoder, in reception order) gives the same T_m, bit for bit, and
    the same counts."""
    import numpy as np
    from rclpy.serialization import serialize_message

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    common = [Parameter("mode", value="realtime"), Parameter("command_time", value="arrival")]
    one = ObserverNode(context=ctx, parameter_overrides=common + [Parameter("realtime_batching", value=False)])
    batch = ObserverNode(context=ctx, parameter_overrides=common)
    try:
        assert one.intake is None and batch.intake is not None
        commands, samples = lag_data(1000, seed=11)
        rng = np.random.default_rng(11)
        ev = [(ns, "js", _js(ns, q, v)) for ns, q, v in samples]
        ev += [(ns + 1, "cmd", _js(max(ns - int(rng.integers(3, 9)) * MS, 0), [0.0] * 7, u)) for ns, u in commands]
        bad = _js(samples[500][0] + 1, samples[500][1], [float("nan")] * 7)
        ev.append((samples[500][0] + 1, "js", bad))
        ev.sort(key=lambda e: e[0])
        next_tick = 10 * MS
        for i, (ns, kind, m) in enumerate(ev):
            if kind == "js":
                one._on_joint_state(m)
                batch._on_joint_state_bytes(serialize_message(m), 1e-6 * i)
            else:
                one._on_command(m)
                batch._on_command(m)
            while ns >= next_tick:  # the period's timer: the drain at ROS time
                one._drain(next_tick)
                batch._drain(next_tick)
                next_tick += 10 * MS
        assert one.count["joint_states"] > 3000 and one.count["rejected_nan"] == 1
        assert one.count == batch.count
        assert np.array_equal(one.obs.T_m, batch.obs.T_m) and np.array_equal(one.obs.T_m_std, batch.obs.T_m_std)
        err = np.abs(np.array(batch.obs.T_m) / np.array(T_TRUE) - 1.0)
        assert np.all(err <= 0.20), (batch.obs.T_m, err)
    finally:
        one.destroy_node()
        batch.destroy_node()
        rclpy.shutdown(context=ctx)
