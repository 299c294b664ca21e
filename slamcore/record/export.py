"""`slamcore export`: a pose topic of a slamcore MCAP as a TUM trajectory, which evo and most SLAM tools read.

(A ROS 2 MCAP export would need ROS message definitions and mcap-ros2-support's CDR writer beside the default
install; TUM already reaches evo, rpg_trajectory_evaluation and the TUM benchmark's scripts.)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from slamcore.errors import ConfigError
from slamcore.metrics import write_tum
from slamcore.record import channels as ch
from slamcore.record.reader import open_log

POSE_TOPICS = (ch.POSE, ch.GROUND_TRUTH)


def export_tum(log: str | Path, out: str | Path, topic: str = ch.POSE) -> int:
    """Write `topic`'s poses (a `foxglove.PoseInFrame` topic) as TUM rows at their timestamps; returns the count."""
    from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

    f, reader, summary = open_log(log)
    try:
        topics = {c.topic for c in summary.channels.values()}
        if topic not in topics:
            have = ", ".join(t for t in POSE_TOPICS if t in topics) or "none"
            raise ConfigError(f"{log}: no {topic} channel (pose topics here: {have}); choose one with --topic")
        t, poses = [], []
        for _, _, m in reader.iter_messages(topics=[topic], log_time_order=True):
            msg = PoseInFrame.FromString(m.data)
            q = msg.pose.orientation
            t.append(msg.timestamp.seconds + 1e-9 * msg.timestamp.nanos)
            poses.append((msg.pose.position.x, msg.pose.position.y,
                          np.arctan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))))
    finally:
        f.close()
    write_tum(out, np.array(t), np.array(poses).reshape(-1, 3))
    return len(t)
