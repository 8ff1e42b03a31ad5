"""Small bag builders shared by the tests (use the package's own writer)."""
import numpy as np

from usv_motion_player.bag_io import BagWriter
from usv_motion_player.make_bags import SCENARIOS
from usv_motion_player.waves import ImuNoise, imu_from_motion, motion, synthesise_components

T0 = 1_700_000_000 * 10**9


def truth(duration=20.0, rate=100.0, seed=5, scenario="open_sea_ss3"):
    t = np.arange(int(duration * rate)) / rate
    return motion(synthesise_components(SCENARIOS[scenario], seed), t)


def write_pose_bag(path, m, rate=100.0, nan_at=(), backwards_at=(), twist=True, gap=None):
    """gap: (t_start, t_end) [s from the first sample] in which no sample is written."""
    from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped

    dt = int(1e9 / rate)
    with BagWriter(path) as w:
        last = None
        for i in range(m.t.size):
            if gap is not None and gap[0] < i / rate < gap[1]:
                continue
            ns = T0 + i * dt
            if i in backwards_at:
                ns = last - 5 * dt
            last = ns
            ps = PoseStamped()
            ps.header.frame_id = "world"
            ps.header.stamp.sec, ps.header.stamp.nanosec = divmod(ns, 10**9)
            x = m.p[i].tolist()
            if i in nan_at:
                x[0] = float("nan")
            ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = x
            o = ps.pose.orientation
            o.x, o.y, o.z, o.w = m.quat[i].tolist()
            w.write("/usv/pose", ns, ps)
            if twist:
                tw, ac = TwistStamped(), AccelStamped()
                tw.header = ac.header = ps.header
                tw.twist.linear.x, tw.twist.linear.y, tw.twist.linear.z = m.v_body[i].tolist()
                tw.twist.angular.x, tw.twist.angular.y, tw.twist.angular.z = m.w_body[i].tolist()
                ac.accel.linear.x, ac.accel.linear.y, ac.accel.linear.z = m.a_body[i].tolist()
                ac.accel.angular.x, ac.accel.angular.y, ac.accel.angular.z = m.dw_body[i].tolist()
                w.write("/usv/twist", ns, tw)
                w.write("/usv/accel", ns, ac)


def write_imu_bag(path, m, rate=100.0, noise=ImuNoise(), extra_topic=True, nan_at=()):
    from sensor_msgs.msg import Imu
    from std_msgs.msg import Float64MultiArray

    imu = imu_from_motion(m, rate, noise, 9)
    dt = int(1e9 / rate)
    with BagWriter(path) as w:
        for i in range(m.t.size):
            ns = T0 + i * dt
            msg = Imu()
            msg.header.frame_id = "usv"
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 10**9)
            o = msg.orientation
            o.x, o.y, o.z, o.w = imu.quat[i].tolist()
            a, b = msg.angular_velocity, msg.linear_acceleration
            a.x, a.y, a.z = imu.gyro[i].tolist()
            if i in nan_at:
                o.w = float("nan")
            b.x, b.y, b.z = imu.accel[i].tolist()
            w.write("/sensors/imu", ns, msg)
            if extra_topic and i % 10 == 0:
                w.write("/other/data", ns, Float64MultiArray(data=[float(i)]))
                from sensor_msgs.msg import JointState

                js = JointState(name=["a"], position=[float(i)])
                js.header.stamp = msg.header.stamp
                w.write("/other/js", ns, js)
    return imu


def write_odom_bag(path, m, rate=100.0, drift=(1.5, 0.5, 0.0), heading=0.7, nan_at=()):
    from nav_msgs.msg import Odometry
    from usv_motion_player.base_motion import yaw_quat
    from usv_arm_common.rotations import quat_mul, quat_to_matrix

    dt = int(1e9 / rate)
    qz = yaw_quat(np.full(m.t.size, heading))
    q = quat_mul(qz, m.quat)
    Rz = quat_to_matrix(qz[:1])[0]
    vd = np.array(drift)
    p = m.p @ Rz.T + m.t[:, None] * vd
    R = quat_to_matrix(q)
    v_world = np.einsum("nij,nj->ni", quat_to_matrix(m.quat), m.v_body) @ Rz.T + vd
    v_body = np.einsum("nji,nj->ni", R, v_world)
    with BagWriter(path) as w:
        for i in range(m.t.size):
            ns = T0 + i * dt
            o = Odometry()
            o.header.frame_id, o.child_frame_id = "odom", "usv"
            o.header.stamp.sec, o.header.stamp.nanosec = divmod(ns, 10**9)
            pp = o.pose.pose.position
            pp.x, pp.y, pp.z = p[i].tolist()
            if i in nan_at:
                pp.x = float("nan")
            qq = o.pose.pose.orientation
            qq.x, qq.y, qq.z, qq.w = q[i].tolist()
            tl, ta = o.twist.twist.linear, o.twist.twist.angular
            tl.x, tl.y, tl.z = v_body[i].tolist()
            ta.x, ta.y, ta.z = m.w_body[i].tolist()
            w.write("/odom", ns, o)
