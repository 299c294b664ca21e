"""Foxglove messages (protobuf, from foxglove-schemas-protobuf) for poses, particles, maps and frames.

All messages go through the protobuf library except the per-step particle cloud: encoding thousands of `Pose`
objects one by one costs about 4 us each (benchmarks/particles_encoding.py), so `poses_in_frame` writes the
repeated `poses` field of `foxglove.PosesInFrame` with numpy into its fixed wire layout (every field present,
doubles little-endian), after a header serialized by protobuf. tests/test_record.py decodes it with protobuf to check.
"""

from __future__ import annotations

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.TextPrimitive_pb2 import TextPrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp

from slamcore.metrics import sigma_ellipses
from slamcore.models.motion import wrap_angle

#: the widest landmark ellipse drawn [m]: a wider one (a landmark whose covariance has blown up, 3230 km across)
#: is drawn this wide along its major axis, its shape kept, at `CAPPED_ALPHA` of its colour's opacity
MAX_ELLIPSE_M = 50.0
CAPPED_ALPHA = 0.3


def stamp(t: float) -> Timestamp:
    sec = int(np.floor(t))
    return Timestamp(seconds=sec, nanos=int(round((t - sec) * 1e9)) % 1_000_000_000)


def planar_pose(pose: np.ndarray) -> Pose:
    half = 0.5 * float(pose[2])
    return Pose(position=Vector3(x=float(pose[0]), y=float(pose[1]), z=0.0),
                orientation=Quaternion(x=0.0, y=0.0, z=np.sin(half), w=np.cos(half)))


def pose_in_frame(t: float, pose: np.ndarray, frame: str = "map") -> bytes:
    return PoseInFrame(timestamp=stamp(t), frame_id=frame, pose=planar_pose(pose)).SerializeToString()


def frame_transform(t: float, parent: str, child: str, pose: np.ndarray) -> bytes:
    half = 0.5 * float(pose[2])
    return FrameTransform(timestamp=stamp(t), parent_frame_id=parent, child_frame_id=child,
                          translation=Vector3(x=float(pose[0]), y=float(pose[1]), z=0.0),
                          rotation=Quaternion(x=0.0, y=0.0, z=np.sin(half), w=np.cos(half))).SerializeToString()


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The planar pose a * b (SE(2)): b given in a's frame, expressed in a's parent frame."""
    c, s = np.cos(a[2]), np.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_angle(a[2] + b[2])])


def inverse(a: np.ndarray) -> np.ndarray:
    """The planar pose a^-1 (SE(2))."""
    c, s = np.cos(a[2]), np.sin(a[2])
    return np.array([-c * a[0] - s * a[1], s * a[0] - c * a[1], wrap_angle(-a[2])])


def rotation_quaternion(R: np.ndarray) -> Quaternion:
    """The unit quaternion of a rotation matrix (Shepperd's method, stable for every rotation)."""
    m = np.asarray(R, float)
    tr = np.trace(m)
    if tr > 0:
        k = 2.0 * np.sqrt(1.0 + tr)
        q = (0.25 * k, (m[2, 1] - m[1, 2]) / k, (m[0, 2] - m[2, 0]) / k, (m[1, 0] - m[0, 1]) / k)
    else:
        i = int(np.argmax(np.diag(m)))
        j, n = (i + 1) % 3, (i + 2) % 3
        k = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[n, n])
        v = [0.0, 0.0, 0.0]
        v[i], v[j], v[n] = 0.25 * k, (m[j, i] + m[i, j]) / k, (m[n, i] + m[i, n]) / k
        q = ((m[n, j] - m[j, n]) / k, *v)
    w, x, y, z = q
    return Quaternion(x=x, y=y, z=z, w=w)


def mount_transform(t: float, child: str, translation: tuple[float, float, float], R: np.ndarray,
                    parent: str = "base_link") -> bytes:
    """A `foxglove.FrameTransform` placing a sensor's frame on the vehicle: its origin and its axes (the columns
    of R) in the parent frame."""
    x, y, z = (float(v) for v in translation)
    return FrameTransform(timestamp=stamp(t), parent_frame_id=parent, child_frame_id=child,
                          translation=Vector3(x=x, y=y, z=z), rotation=rotation_quaternion(R)).SerializeToString()


def position_marker(t: float, xy: np.ndarray, entity: str, rgba: tuple, frame: str, size: float = 0.5) -> bytes:
    """A `foxglove.SceneUpdate` with one sphere at a measured position (GPS: no orientation), replacing the
    entity's previous one."""
    sphere = SpherePrimitive(pose=Pose(position=Vector3(x=float(xy[0]), y=float(xy[1]), z=0.0),
                                       orientation=Quaternion(w=1.0)),
                             size=Vector3(x=size, y=size, z=size), color=Color(r=rgba[0], g=rgba[1], b=rgba[2],
                                                                                a=rgba[3]))
    return SceneUpdate(entities=[SceneEntity(timestamp=stamp(t), frame_id=frame, id=entity, frame_locked=False,
                                             spheres=[sphere])]).SerializeToString()


def _pose_record_dtype() -> tuple[np.dtype, np.ndarray]:
    """The wire layout of one `poses` entry: tag, length, position {x, y, z}, orientation {x, y, z, w}."""
    f_pose = PosesInFrame.DESCRIPTOR.fields_by_name["poses"].number
    f_pos = Pose.DESCRIPTOR.fields_by_name["position"].number
    f_ori = Pose.DESCRIPTOR.fields_by_name["orientation"].number
    vec = [Vector3.DESCRIPTOR.fields_by_name[c].number for c in "xyz"]
    quat = [Quaternion.DESCRIPTOR.fields_by_name[c].number for c in "xyzw"]
    header, names, offsets = bytearray(), [], []
    header += bytes([(f_pose << 3) | 2, 2 + 27 + 2 + 36, (f_pos << 3) | 2, 27])
    for name, number in zip("xyz", vec, strict=True):
        header.append((number << 3) | 1)
        names.append("p" + name)
        offsets.append(len(header))
        header += bytes(8)
    header += bytes([(f_ori << 3) | 2, 36])
    for name, number in zip("xyzw", quat, strict=True):
        header.append((number << 3) | 1)
        names.append("q" + name)
        offsets.append(len(header))
        header += bytes(8)
    dtype = np.dtype({"names": ["raw"] + names, "formats": [f"V{len(header)}"] + ["<f8"] * len(names),
                      "offsets": [0] + offsets, "itemsize": len(header)})
    return dtype, np.frombuffer(bytes(header), dtype=f"V{len(header)}")[0]


_POSE_DTYPE, _POSE_TEMPLATE = _pose_record_dtype()


def poses_in_frame(t: float, poses: np.ndarray, frame: str = "map") -> bytes:
    """A `foxglove.PosesInFrame` of planar poses (N, 3), encoded with numpy."""
    head = PosesInFrame(timestamp=stamp(t), frame_id=frame).SerializeToString()
    rec = np.empty(len(poses), _POSE_DTYPE)
    rec["raw"] = _POSE_TEMPLATE
    half = 0.5 * poses[:, 2]
    rec["px"], rec["py"], rec["pz"] = poses[:, 0], poses[:, 1], 0.0
    rec["qx"], rec["qy"], rec["qz"], rec["qw"] = 0.0, 0.0, np.sin(half), np.cos(half)
    return head + rec.tobytes()


def landmark_scene(t: float, means: np.ndarray, covs: np.ndarray, entity: str, rgba: tuple, frame: str = "map",
                   n_sigma: float = 2.0, ids: np.ndarray | None = None, max_size: float = MAX_ELLIPSE_M) -> bytes:
    """A `foxglove.SceneUpdate` with one entity: a flat ellipsoid per landmark (points (N, 2) on the floor or
    (N, 3)), its n-sigma ellipse in x-y (one wider than `max_size` [m] shrunk to it and drawn fainter), and with
    `ids` (N,) each landmark's id as a label above it."""
    spheres, texts = [], []
    if len(means):
        major, minor, yaw = sigma_ellipses(covs, n_sigma)
        color = Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
        faint = Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3] * CAPPED_ALPHA)
        for p, a, b, th in zip(means, major, minor, yaw, strict=True):
            pose = planar_pose(np.array([p[0], p[1], th]))
            if len(p) > 2:
                pose.position.z = float(p[2])
            capped = not a <= max_size  # a NaN axis too
            if capped:
                shrink = max_size / a if np.isfinite(a) and a > 0 else 0.0
                a, b = max_size, min(max_size, b * shrink) if np.isfinite(b) else max_size
            spheres.append(SpherePrimitive(pose=pose, size=Vector3(x=max(a, 1e-3), y=max(b, 1e-3), z=0.02),
                                           color=faint if capped else color))
        for p, i in zip(means, () if ids is None else ids, strict=ids is not None):
            label = planar_pose(np.array([p[0], p[1], 0.0]))
            label.position.z = (float(p[2]) if len(p) > 2 else 0.0) + 0.3
            texts.append(TextPrimitive(pose=label, billboard=True, font_size=12.0, scale_invariant=True,
                                       color=color, text=str(int(i))))
    entity_msg = SceneEntity(timestamp=stamp(t), frame_id=frame, id=entity, frame_locked=False, spheres=spheres,
                             texts=texts)
    return SceneUpdate(entities=[entity_msg]).SerializeToString()


def grid(t: float, cells: np.ndarray, origin: tuple[float, float], resolution: float, field: str,
         frame: str = "map") -> bytes:
    """A `foxglove.Grid` of one uint8 field named `field`: `cells` (rows, cols) row-major, row 0 the one at
    `origin` (its lowest y), each cell `resolution` [m] square, the grid's corner at `origin` in `frame`."""
    from foxglove_schemas_protobuf.Grid_pb2 import Grid
    from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
    from foxglove_schemas_protobuf.Vector2_pb2 import Vector2

    data = np.ascontiguousarray(cells, np.uint8)
    rows, cols = data.shape
    return Grid(timestamp=stamp(t), frame_id=frame, pose=planar_pose(np.array([origin[0], origin[1], 0.0])),
                column_count=cols, cell_size=Vector2(x=resolution, y=resolution), row_stride=cols, cell_stride=1,
                fields=[PackedElementField(name=field, offset=0, type=PackedElementField.UINT8)],
                data=data.tobytes()).SerializeToString()


ASSOCIATION_COLORS = {"matched": (0.2, 0.9, 0.3, 0.9), "new": (0.2, 0.6, 1.0, 0.9), "gated": (1.0, 0.2, 0.2, 0.9)}


def line_scene(t: float, segments: dict[str, np.ndarray], entity: str, frame: str = "map",
               colors: dict[str, tuple] = ASSOCIATION_COLORS, thickness: float = 2.0) -> bytes:
    """A `foxglove.SceneUpdate` with one entity of line segments (each kind's (N, 2, 3): from, to), a line list
    per kind in its colour, `thickness` pixels wide at any zoom; an empty entity clears the previous lines."""
    lines = []
    for kind, seg in segments.items():
        if len(seg):
            r, g, b, a = colors[kind]
            lines.append(LinePrimitive(type=LinePrimitive.LINE_LIST, pose=Pose(orientation=Quaternion(w=1.0)),
                                       thickness=thickness, scale_invariant=True,
                                       points=[Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                                               for p in np.asarray(seg, float).reshape(-1, 3)],
                                       color=Color(r=r, g=g, b=b, a=a)))
    return SceneUpdate(entities=[SceneEntity(timestamp=stamp(t), frame_id=frame, id=entity, frame_locked=False,
                                             lines=lines)]).SerializeToString()
