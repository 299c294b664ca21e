"""`slamcore export`: a pose topic of a slamcore MCAP as a TUM trajectory, which evo and most SLAM tools read.

(A ROS 2 MCAP export would need ROS message definitions and mcap-ros2-support's CDR writer beside the default
install; TUM already reaches evo, rpg_trajectory_evaluation and the TUM benchmark's scripts.)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from slamcore.errors import ConfigError
from slamcore.metrics import pose_to_tum_row
from slamcore.outdir import TUM, TUM_HEADER, check_output_file, write_output
from slamcore.record import channels as ch
from slamcore.record.reader import open_log

POSE_TOPICS = (ch.POSE, ch.GROUND_TRUTH)


def export_tum(log: str | Path, out: str | Path, topic: str = ch.POSE) -> int:
    """Write `topic`'s poses (a `foxglove.PoseInFrame` topic) as TUM rows at their timestamps, after a `# slamcore`
    comment line (`slamcore.outdir.write_output`: an existing `out` is replaced only if slamcore exported it, and
    never when it is the log); returns the count."""
    from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

    check_output_file(out, TUM, [log])  # before reading: a refused -o costs nothing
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
    rows = [f"{TUM_HEADER} export: {' '.join(topic.split())}"]  # slamcore's mark: a later export may replace it
    rows += [pose_to_tum_row(ti, p) for ti, p in zip(t, np.array(poses).reshape(-1, 3), strict=True)]
    write_output(out, TUM, "\n".join(rows) + "\n", [log])
    return len(t)
