"""The laser's raw data (`Step.raw["laser"]`): the scans since the previous step (`slamcore.sources.Scan`), each
a `foxglove.LaserScan` on /laser/scan at its own time in the vehicle frame, the sensor's mounting as its pose;
the mounting once more on /tf (frame `laser`) with the first scan and again now and then (`LogChannels.due`)."""

from __future__ import annotations

import numpy as np
from foxglove_schemas_protobuf.LaserScan_pb2 import LaserScan

from slamcore.record import LogChannels, Modality
from slamcore.record.foxglove import mount_transform, planar_pose, stamp
from slamcore.sources import LASER, Scan

SCAN = "/laser/scan"
TF = "/tf"


def laser_scan(scan: Scan, frame: str = "base_link") -> bytes:
    """A `foxglove.LaserScan` in the vehicle frame, the sensor's mounting as its pose."""
    msg = LaserScan(timestamp=stamp(scan.t), frame_id=frame, pose=planar_pose(np.asarray(scan.mount, float)),
                    start_angle=float(scan.angle_min), end_angle=float(scan.angle_max))
    msg.ranges.extend(np.asarray(scan.ranges, float).tolist())
    if scan.intensities is not None:
        msg.intensities.extend(np.asarray(scan.intensities, float).tolist())
    return msg.SerializeToString()


def _rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class LaserScans(Modality):
    """Any number of scans a step, each at its own time."""

    key = LASER
    topic = SCAN
    channels = {SCAN: "LaserScan", TF: "FrameTransform"}

    def encode(self, log: LogChannels, t: float, data: list[Scan]) -> None:
        for scan in data:
            if log.due("laser mount", scan.t):  # with the first scan, and again now and then (`LogChannels.due`)
                x, y, yaw = scan.mount
                log.put(TF, scan.t, mount_transform(scan.t, "laser", (x, y, 0.0), _rot_z(yaw)))
            log.put(SCAN, scan.t, laser_scan(scan))

    def decode(self, data: bytes) -> Scan:
        """The Scan a logged foxglove.LaserScan was written from (the mounting from its planar pose)."""
        m = LaserScan.FromString(data)
        q = m.pose.orientation
        yaw = 2.0 * float(np.arctan2(q.z, q.w))
        t = m.timestamp.seconds + 1e-9 * m.timestamp.nanos
        return Scan(t, np.array(m.ranges, float), m.start_angle, m.end_angle,
                    (m.pose.position.x, m.pose.position.y, yaw),
                    np.array(m.intensities, float) if len(m.intensities) else None)
