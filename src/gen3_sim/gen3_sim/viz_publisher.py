"""sim_node's live view (parameter ``visualization``): /robot_description, /tf, /tf_static and /viz/markers on the
wire, for Foxglove (foxglove_bridge) or RViz watching a running simulation. The content is gen3_sim.visualization's,
the same a recording gets from experiment/visualization.py.

/tf and /tf_static need the tf2_msgs interface package, which a full ROS 2 install has and these wheels do not:
without it the transforms are left out with one warning (recordings still carry them).
"""
from __future__ import annotations

from usv_arm_common import node_utils as nu

from .visualization import TransformTree, robot_description, scene_markers


def fill(msg, values: dict):
    """Set a message's fields from a dictionary of the same layout (nested messages and lists of them too)."""
    import importlib

    types = type(msg).get_fields_and_field_types()
    for key, v in values.items():
        if isinstance(v, dict):
            fill(getattr(msg, key), v)
        elif isinstance(v, list):
            if not v:
                continue
            if isinstance(v[0], dict):  # 'sequence<pkg/Type>'
                pkg, name = types[key][types[key].index("<") + 1:types[key].rindex(">")].split("/")
                cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
                v = [fill(cls(), x) for x in v]
            setattr(msg, key, v)
        else:
            setattr(msg, key, v)
    return msg


class LiveVisualization:
    """Publishers of the live view, owned by sim_node; :meth:`publish` at the view's rate."""

    def __init__(self, node, gen3, base_offset_xyz, base_offset_rpy, plate_radius: float, rate_hz: float):
        from std_msgs.msg import String
        from visualization_msgs.msg import MarkerArray

        self.node = node
        self.tree = TransformTree(gen3, base_offset_xyz, base_offset_rpy)
        self.plate_radius = plate_radius
        self.period_ns = round(1e9 / rate_hz)
        self.next_ns = 0
        self.MarkerArray = MarkerArray
        latched = nu.reliable_qos(transient_local=True)
        self.pub_desc = node.create_publisher(String, "/robot_description", latched)
        self.pub_desc.publish(String(data=robot_description(gen3)))
        self.pub_markers = node.create_publisher(MarkerArray, "/viz/markers", nu.reliable_qos())
        self.reference = None  # the newest /arm/reference_pose: the ghost plate
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:
            self.TFMessage = None
            node.get_logger().warning("visualization: tf2_msgs is not installed, so /tf and /tf_static are not "
                                      "published (a full ROS 2 install has it; recordings carry them regardless)")
        else:
            self.TFMessage = TFMessage
            self.pub_tf = node.create_publisher(TFMessage, "/tf", nu.reliable_qos())
            self.pub_tf_static = node.create_publisher(TFMessage, "/tf_static", latched)
            self.pub_tf_static.publish(self._tf(self.tree.static(0)))
        from geometry_msgs.msg import PoseStamped

        node.create_subscription(PoseStamped, "/arm/reference_pose", self._on_reference, nu.reliable_qos())

    def _tf(self, transforms: list[dict]):
        from geometry_msgs.msg import TransformStamped

        return self.TFMessage(transforms=[fill(TransformStamped(), d) for d in transforms])

    def _on_reference(self, msg):
        o, q = msg.pose.position, msg.pose.orientation
        self.reference = ((o.x, o.y, o.z), (q.x, q.y, q.z, q.w))

    def publish(self, t_ns: int, q, base) -> None:
        """The view at sim time t_ns for joint positions q and the vessel's BaseState, if its period is due."""
        if t_ns < self.next_ns:
            return
        self.next_ns = t_ns + self.period_ns
        from visualization_msgs.msg import Marker

        from usv_arm_common.rotations import matrix_quat_xyzw

        usv_q = matrix_quat_xyzw(base.R)
        if self.TFMessage is not None:
            self.pub_tf.publish(self._tf(self.tree.moving(t_ns, q, base.p, usv_q)))
        marks = scene_markers(t_ns, plate_radius=self.plate_radius, reference_pose=self.reference)
        self.pub_markers.publish(self.MarkerArray(markers=[fill(Marker(), m) for m in marks]))
