"""`slamcore export`: a pose topic of a slamcore MCAP as a TUM trajectory, which evo and most SLAM tools read.

(A ROS 2 or ROS 1 bag of the run is `slamcore.ros_export`, with the `[ros]` extra.)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from slamcore.errors import ConfigError
from slamcore.metrics import pose_to_tum_row, quaternion_yaw
from slamcore.outdir import TUM, TUM_HEADER, check_output_file, write_output
from slamcore.record import channels as ch
from slamcore.record.reader import log_messages, open_log

POSE_TOPICS = (ch.POSE, ch.GROUND_TRUTH)

#: the schemas `export` converts, each to one planar pose a message: what a TUM row holds
CONVERTIBLE = {
    "foxglove.PoseInFrame": "its pose",
    "foxglove.PosesInFrame": "the last pose of each message",
    "foxglove.FrameTransform": "the transform of one parent and child frame (map to base_link where several)",
}


def _planar(position, q, where: str) -> tuple[float, float, float]:
    """x, y and the yaw of a position and a quaternion; one line for a value that is not finite or a quaternion
    of length zero (no orientation: its yaw would silently read as 0)."""
    values = (position.x, position.y, q.x, q.y, q.z, q.w)
    if not np.all(np.isfinite(values)):
        raise ConfigError(f"{where}: a NaN or infinite pose; the log is damaged or was not written by slamcore")
    if not any(values[2:]):
        raise ConfigError(f"{where}: a zero quaternion (no orientation); the log is damaged or was not written by "
                          "slamcore")
    return position.x, position.y, float(quaternion_yaw(np.array([values[2:]]))[0])


def convertible_topics(summary) -> dict[str, str]:
    """The log's topics that `export` can write as TUM, with their schema names (`CONVERTIBLE`)."""
    out = {}
    for c in summary.channels.values():
        schema = summary.schemas.get(c.schema_id)
        if schema is not None and schema.name in CONVERTIBLE and c.message_encoding == "protobuf":
            out[c.topic] = schema.name
    return out


def _decode(schema: str, data: bytes, where: str) -> tuple[str, float, tuple[float, float, float]] | None:
    """(frame pair, time, planar pose) of one message of a convertible schema, None for one without a pose."""
    from google.protobuf.message import DecodeError

    try:
        if schema == "foxglove.PoseInFrame":
            from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

            msg = PoseInFrame.FromString(data)
            key, pose = msg.frame_id, msg.pose
            position, q = pose.position, pose.orientation
        elif schema == "foxglove.PosesInFrame":
            from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame

            msg = PosesInFrame.FromString(data)
            if not msg.poses:
                return None
            key, position, q = msg.frame_id, msg.poses[-1].position, msg.poses[-1].orientation
        else:
            from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform

            msg = FrameTransform.FromString(data)
            key, position, q = f"{msg.parent_frame_id} -> {msg.child_frame_id}", msg.translation, msg.rotation
    except DecodeError as exc:
        raise ConfigError(f"{where}: not a {schema} message ({exc}); the log is damaged") from None
    t = msg.timestamp.seconds + 1e-9 * msg.timestamp.nanos
    return key, t, _planar(position, q, where)


def export_tum(log: str | Path, out: str | Path, topic: str = ch.POSE) -> int:
    """Write `topic`'s poses as TUM rows at their timestamps, after a `# slamcore` comment line
    (`slamcore.outdir.write_output`: an existing `out` is replaced only if slamcore exported it, and never when it
    is the log); returns the count.

    One rule for every topic (`CONVERTIBLE`): a `foxglove.PoseInFrame` topic gives its poses, a
    `foxglove.PosesInFrame` topic the last pose of each message, a `foxglove.FrameTransform` topic the transforms
    of one frame pair (map -> base_link, the estimate, where it holds several: map -> odom times odom -> base_link).
    Any other topic (`/odometry` holds controls, a SceneUpdate holds a map) is refused in one line naming the
    topics that can be exported (or saying the log has none: not a slamcore run's log); so is a message that does
    not decode, a NaN or infinite pose, a zero quaternion and a damaged chunk (ConfigError, exit 2), before anything
    is written."""
    check_output_file(out, TUM, [log])  # before reading: a refused -o costs nothing
    f, reader, summary = open_log(log)
    try:
        topics = {c.topic for c in summary.channels.values()}
        can = convertible_topics(summary)
        if topic not in can:
            why = f"no {topic} channel" if topic not in topics else \
                f"{topic} holds no poses export can convert ({_schema_of(summary, topic)})"
            what = f"the topics it can export: {', '.join(sorted(can))}; choose one with --topic" if can else \
                f"it has no pose topic slamcore can export ({', '.join(CONVERTIBLE)}, protobuf): not a slamcore " \
                "run's log"
            raise ConfigError(f"{log}: {why}; {what}")
        schema = can[topic]
        frames: dict[str, list] = {}  # frame (or parent -> child) -> (t, pose) rows
        for _, m in log_messages(reader, log, [topic]):
            got = _decode(schema, m.data, f"{log}: {topic} at log time {m.log_time} ns")
            if got is not None:
                frames.setdefault(got[0], []).append(got[1:])
    finally:
        f.close()
    if "map -> base_link" not in frames and {"map -> odom", "odom -> base_link"} <= frames.keys():
        frames["map -> base_link"] = _chained(frames["map -> odom"], frames["odom -> base_link"])
    chosen = frames.get("map -> base_link") if len(frames) > 1 else next(iter(frames.values()), [])
    if chosen is None:
        raise ConfigError(f"{log}: {topic} holds poses of several frames ({', '.join(sorted(frames))}); a TUM "
                          "file holds one: export a topic of one frame")
    chosen.sort(key=lambda r: r[0])
    t = [r[0] for r in chosen]
    poses = [r[1] for r in chosen]
    rows = [f"{TUM_HEADER} export: {' '.join(topic.split())}"]  # slamcore's mark: a later export may replace it
    rows += [pose_to_tum_row(ti, p) for ti, p in zip(t, np.array(poses).reshape(-1, 3), strict=True)]
    write_output(out, TUM, "\n".join(rows) + "\n", [log])
    return len(t)


def _chained(above: list, below: list) -> list:
    """(t, pose) rows of a -> c from rows of a -> b and b -> c of the same times (the log's map -> odom and
    odom -> base_link of each step: map -> base_link, the estimate)."""
    from slamcore.record.foxglove import compose

    at = {t: p for t, p in above}
    return [(t, tuple(compose(np.array(at[t]), np.array(p)))) for t, p in below if t in at]


def _schema_of(summary, topic: str) -> str:
    for c in summary.channels.values():
        if c.topic == topic:
            schema = summary.schemas.get(c.schema_id)
            return f"{schema.name if schema else 'no schema'}, {c.message_encoding}"
    return "none"
