"""What a 3-D viewer (Foxglove, RViz) needs to show the arm on the vessel: pure, no rclpy.

* :func:`robot_description` -- the Gen3 URDF with visuals added (the project's URDF carries kinematics and inertia
  only): a cylinder from each link's origin to its child joint, so the viewer draws the arm from /tf.
* :class:`TransformTree` -- the transforms ``world → usv → base_link → every link`` as tf2_msgs/TFMessage
  dictionaries (the layout of geometry_msgs/TransformStamped), split into the static ones (usv → base_link and
  the fixed joints: /tf_static) and the moving ones (/tf), from the joint positions and the vessel's pose.
* :func:`scene_markers` -- visualization_msgs/MarkerArray dictionaries: the deck as a box, the landing plate on the
  flange, the reference circle and the reference plate (a ghost), the true and the estimated vessel frames.

Dictionaries, not message objects, so the same data is encoded into a recording by mcap_ros2 (from the schema
text, which is how tf2_msgs, not shipped with these wheels, gets into a file) and filled into rclpy messages by
a node. The sizes of the deck and the plate are a viewer's cues; the plate's radius is sim_node's payload_radius.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from usv_arm_common.rotations import matrix_quat_xyzw, quat_xyzw_matrix, rpy_matrix

DECK_SIZE = (2.5, 1.5, 0.05)    # m: a box for the deck around the usv origin, its top at z = 0
LINK_RADIUS = 0.04              # m: the cylinders drawn for the links (the Gen3's links are 7-10 cm across)
PLATE_THICKNESS = 0.01          # m
EE_LINK = "end_effector_link"


def stamp(t_ns: int) -> dict:
    return {"sec": int(t_ns // 1_000_000_000), "nanosec": int(t_ns % 1_000_000_000)}


def transform(t_ns: int, parent: str, child: str, p, quat_xyzw) -> dict:
    """One geometry_msgs/TransformStamped as a dictionary."""
    x, y, z = (float(v) for v in p)
    qx, qy, qz, qw = (float(v) for v in quat_xyzw)
    return {"header": {"stamp": stamp(t_ns), "frame_id": parent}, "child_frame_id": child,
            "transform": {"translation": {"x": x, "y": y, "z": z},
                          "rotation": {"x": qx, "y": qy, "z": qz, "w": qw}}}


def _body_chain(model: pin.Model) -> list[tuple[int, int, bool]]:
    """(frame, parent body frame, static) for every body frame but the root: static when the path from the parent
    body holds no moving joint (a URDF fixed joint)."""
    out = []
    for i, f in enumerate(model.frames):
        if f.type != pin.FrameType.BODY or f.parentFrame == 0 and i == 1:
            continue
        j, static = f.parentFrame, True
        while model.frames[j].type != pin.FrameType.BODY:
            static = static and model.frames[j].type == pin.FrameType.FIXED_JOINT
            j = model.frames[j].parentFrame
        out.append((i, j, static))
    return out


def robot_description(gen3) -> str:
    """The URDF text of ``gen3`` (usv_arm_common.model.Gen3Model) with a cylinder visual on every link towards its
    child joint, for the viewer's robot model (/robot_description)."""
    model = gen3.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    root = ET.parse(gen3.urdf).getroot()
    links = {ln.get("name"): ln for ln in root.findall("link")}
    for i, parent, _ in _body_chain(model):
        d = data.oMf[parent].actInv(data.oMf[i]).translation  # the child's origin in the parent link
        length = float(np.linalg.norm(d))
        if length < 1e-6 or model.frames[parent].name not in links:
            continue
        z = d / length
        a = np.cross([0.0, 0.0, 1.0], z)
        R = pin.exp3(a / np.linalg.norm(a) * math.acos(np.clip(z[2], -1, 1))) if np.linalg.norm(a) > 1e-9 \
            else (np.eye(3) if z[2] > 0 else np.diag([1.0, -1.0, -1.0]))
        rpy = pin.rpy.matrixToRpy(R)
        vis = ET.SubElement(links[model.frames[parent].name], "visual")
        ET.SubElement(vis, "origin", xyz=" ".join(f"{v:.6g}" for v in d / 2), rpy=" ".join(f"{v:.6g}" for v in rpy))
        geom = ET.SubElement(vis, "geometry")
        ET.SubElement(geom, "cylinder", radius=f"{LINK_RADIUS:g}", length=f"{length:.6g}")
        mat = ET.SubElement(vis, "material", name="kinova_grey")
        ET.SubElement(mat, "color", rgba="0.55 0.57 0.6 1")
    return ET.tostring(root, encoding="unicode")


class TransformTree:
    """The transform tree of the arm on the vessel (see the module docstring)."""

    def __init__(self, gen3, base_offset_xyz=(0.0, 0.0, 0.3), base_offset_rpy=(0.0, 0.0, 0.0),
                 world_frame: str = "world", usv_frame: str = "usv"):
        self.gen3 = gen3
        self.model = gen3.model
        self.data = self.model.createData()
        self.chain = _body_chain(self.model)
        self.base_xyz = np.asarray(base_offset_xyz, dtype=float)
        self.base_quat = matrix_quat_xyzw(rpy_matrix(base_offset_rpy))  # the offset the dynamics is built with
        self.world, self.usv = world_frame, usv_frame
        self.root = self.model.frames[1].name  # base_link

    def _relative(self, i: int, parent: int):
        M = self.data.oMf[parent].actInv(self.data.oMf[i])
        return M.translation, matrix_quat_xyzw(M.rotation)

    def static(self, t_ns: int = 0) -> list[dict]:
        """usv → base_link and the links behind fixed joints (for /tf_static, latched)."""
        pin.framesForwardKinematics(self.model, self.data, pin.neutral(self.model))
        out = [transform(t_ns, self.usv, self.root, self.base_xyz, self.base_quat)]
        for i, parent, static in self.chain:
            if static:
                out.append(transform(t_ns, self.model.frames[parent].name, self.model.frames[i].name,
                                     *self._relative(i, parent)))
        return out

    def moving(self, t_ns: int, q, usv_p, usv_quat_xyzw) -> list[dict]:
        """world → usv (the vessel's pose) and every link behind a moving joint at joint positions q (for /tf)."""
        pin.framesForwardKinematics(self.model, self.data, self.gen3.pin_q(np.asarray(q, dtype=float)))
        out = [transform(t_ns, self.world, self.usv, usv_p, usv_quat_xyzw)]
        for i, parent, static in self.chain:
            if not static:
                out.append(transform(t_ns, self.model.frames[parent].name, self.model.frames[i].name,
                                     *self._relative(i, parent)))
        return out


def _pose(p, quat_xyzw) -> dict:
    x, y, z = (float(v) for v in p)
    qx, qy, qz, qw = (float(v) for v in quat_xyzw)
    return {"position": {"x": x, "y": y, "z": z}, "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}}


def _color(r, g, b, a=1.0) -> dict:
    return {"r": float(r), "g": float(g), "b": float(b), "a": float(a)}


def marker(t_ns: int, frame: str, ns: str, mid: int, kind: int, pose: dict, scale, color: dict,
           points=(), frame_locked: bool = False) -> dict:
    """One visualization_msgs/Marker (ADD, lifetime 0 = until replaced) as a dictionary."""
    sx, sy, sz = (float(v) for v in scale)
    return {"header": {"stamp": stamp(t_ns), "frame_id": frame}, "ns": ns, "id": int(mid), "type": int(kind),
            "action": 0, "pose": pose, "scale": {"x": sx, "y": sy, "z": sz}, "color": color,
            "lifetime": {"sec": 0, "nanosec": 0}, "frame_locked": bool(frame_locked),
            "points": [{"x": float(a), "y": float(b), "z": float(c)} for a, b, c in points], "colors": [],
            "texture_resource": "", "texture": {"header": {"stamp": stamp(0), "frame_id": ""}, "format": "",
                                                "data": []},
            "uv_coordinates": [], "text": "", "mesh_resource": "",
            "mesh_file": {"filename": "", "data": []}, "mesh_use_embedded_materials": False}


CUBE, CYLINDER, ARROW, LINE_STRIP = 1, 3, 0, 4
_IDENTITY = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))


def _axes(t_ns: int, ns: str, p, quat, length: float, alpha: float) -> list[dict]:
    """Three arrows (x red, y green, z blue) for a frame's pose in world."""
    R = quat_xyzw_matrix(*(float(v) for v in quat))
    p = np.asarray(p, dtype=float)
    out = []
    for k, col in enumerate(((1, 0, 0), (0, 0.8, 0), (0, 0.3, 1))):
        out.append(marker(t_ns, "world", ns, k, ARROW, _pose(*_IDENTITY), (0.02, 0.04, 0.06), _color(*col, alpha),
                          points=(p, p + length * R[:, k])))
    return out


def scene_markers(t_ns: int, *, plate_radius: float, reference_pose=None, circle=None, truth_pose=None,
                  estimate_pose=None, world_frame: str = "world", usv_frame: str = "usv") -> list[dict]:
    """The markers of one instant: the deck (in usv), the plate (on end_effector_link), the reference plate as a
    ghost (``reference_pose`` (p, quat) in world), the reference circle (``circle`` (N, 3) points in world), and
    the true and estimated vessel frames when an estimate is given that differs from the truth."""
    out = [marker(t_ns, usv_frame, "deck", 0, CUBE, _pose((0.0, 0.0, -DECK_SIZE[2] / 2), _IDENTITY[1]), DECK_SIZE,
                  _color(0.35, 0.4, 0.45, 0.9), frame_locked=True),
           marker(t_ns, EE_LINK, "plate", 0, CYLINDER, _pose((0.0, 0.0, PLATE_THICKNESS / 2), _IDENTITY[1]),
                  (2 * plate_radius, 2 * plate_radius, PLATE_THICKNESS), _color(1.0, 0.55, 0.0, 1.0),
                  frame_locked=True)]
    if reference_pose is not None:
        out.append(marker(t_ns, world_frame, "reference_plate", 0, CYLINDER, _pose(*reference_pose),
                          (2 * plate_radius, 2 * plate_radius, PLATE_THICKNESS), _color(0.1, 0.8, 0.3, 0.35)))
    if circle is not None and len(circle) > 1:
        out.append(marker(t_ns, world_frame, "reference_circle", 0, LINE_STRIP, _pose(*_IDENTITY),
                          (0.005, 0.0, 0.0), _color(0.1, 0.8, 0.3, 0.8), points=circle))
    if truth_pose is not None and estimate_pose is not None:
        dp = np.linalg.norm(np.asarray(truth_pose[0], float) - np.asarray(estimate_pose[0], float))
        dq = 1.0 - abs(float(np.dot(truth_pose[1], estimate_pose[1])))
        if dp > 1e-9 or dq > 1e-12:
            out += _axes(t_ns, "vessel_truth", *truth_pose, 0.6, 1.0)
            out += _axes(t_ns, "vessel_estimate", *estimate_pose, 0.6, 0.45)
    return out


__all__ = ["robot_description", "TransformTree", "scene_markers", "marker", "transform", "DECK_SIZE"]
