"""The topics of a slamcore MCAP log, and the JSON schemas of slamcore's own messages.

`/odometry` and `/observations` carry the filter's exact inputs per step (JSON numbers print as the shortest
string that reads back to the same float64, so replay is bit-exact). `/slam/pose_covariance` and
`/slamcore/timing` are JSON of slamcore's schemas too (below); everything else uses Foxglove's schemas. The
raw data's channels are the modalities' own (`slamcore.record.Modality`, declared by their plugins).
"""

from __future__ import annotations

import copy
import json

ODOMETRY = "/odometry"
OBSERVATIONS = "/observations"
TIMING = "/slamcore/timing"
POSE = "/slam/pose"
PARTICLES = "/slam/particles"
LANDMARKS = "/slam/landmarks"
PATH = "/slam/path"
POSE_COVARIANCE = "/slam/pose_covariance"  # the estimate's covariance, JSON (slamcore.PoseCovariance)
POSE_ELLIPSE = "/slam/pose_ellipse"  # its x-y 2-sigma ellipse, drawn at the estimate
ASSOCIATIONS = "/slam/associations"  # the step's observations as lines from the sensor to their landmarks
ASSOCIATION_IDS = "/slam/association_ids"  # each observation's landmark id in the best particle's map, JSON
DEAD_RECKONING = "/odometry/dead_reckoning"  # the controls integrated from the initial pose, in frame odom
POSE_RAW = "/slam/pose_raw"  # under filter.estimate_follow: the estimate before it was followed
EVENTS = "/slam/events"  # what happened at a step, JSON (slamcore.Event): a hypothesis_change
GROUND_TRUTH = "/ground_truth/pose"
GROUND_TRUTH_LANDMARKS = "/ground_truth/landmarks"
GROUND_TRUTH_PATH = "/ground_truth/path"
GPS = "/ground_truth/gps"
GPS_PATH = "/ground_truth/gps_path"
TF = "/tf"
MAP = "/map"  # a laser run's occupancy grid (foxglove.Grid), once at the end

METADATA_RUN = "slamcore.run"  # config (YAML), version
METADATA_SOURCE = "slamcore.source"  # initial pose, true landmarks (JSON)
METADATA_SUMMARY = "slamcore.summary"  # summary.json of the run (written last)
METADATA_DIGEST = "slamcore.digest"  # sha256 of the run and source records: what a replay trusts (integrity.py)

_NUM_ARRAY = {"type": "array", "items": {"type": "number"}}

SCHEMAS = {
    "slamcore.Odometry": {
        "title": "slamcore.Odometry", "type": "object",
        "description": "the control readings (u1, u2, dt) of the motion model applied in one step",
        "properties": {"step": {"type": "integer"}, "t": {"type": "number"},
                       "controls": {"type": "array", "items": _NUM_ARRAY}},
    },
    "slamcore.Observations": {
        "title": "slamcore.Observations", "type": "object",
        "description": "the step's observations z (range [m], bearing [rad]; pixels (u, v) for the camera) and "
                       "their landmark ids (or null)",
        "properties": {"step": {"type": "integer"}, "t": {"type": "number"},
                       "z": {"type": "array", "items": _NUM_ARRAY},
                       "ids": {"type": ["array", "null"], "items": {"type": "integer"}},
                       "truth": {"type": ["array", "null"], "items": {"type": "number"}},
                       "desc": {"type": ["array", "null"], "items": {"type": "number"},
                                "description": "a descriptor per observation (a trunk's diameter [m])"}},
    },
    "slamcore.PoseCovariance": {
        "title": "slamcore.PoseCovariance", "type": "object",
        "description": "the covariance of the estimate (x [m], y [m], yaw [rad]): the weighted covariance of the "
                       "particles it averages (the dominant cluster's, or all under filter.estimate: mean), yaw "
                       "differences wrapped to (-pi, pi]",
        "properties": {"step": {"type": "integer"}, "t": {"type": "number"}, "frame_id": {"type": "string"},
                       "covariance": {**_NUM_ARRAY, "minItems": 9, "maxItems": 9,
                                      "description": "3 x 3, row-major, over (x, y, yaw)"}},
    },
    "slamcore.Event": {
        "title": "slamcore.Event", "type": "object",
        "description": "something that happened at a step; kind hypothesis_change: the estimate moved further "
                       "from the followed answer than filter.estimate_follow_m / _deg allow (a change of the "
                       "dominant hypothesis), and the answer starts to catch up a bounded correction a step",
        "properties": {"step": {"type": "integer"}, "t": {"type": "number"}, "kind": {"type": "string"},
                       "jump_m": {"type": "number", "description": "the position jump the estimate would have "
                                  "made [m]"},
                       "jump_deg": {"type": "number", "description": "the heading jump it would have made [deg]"}},
    },
    "slamcore.AssociationIds": {
        "title": "slamcore.AssociationIds", "type": "object",
        "description": "per observation of the step, in its order: the id of the landmark it went to in the best "
                       "particle's map and how (matched; new: the id FB4 gave the landmark it started; gated: the "
                       "landmark it failed the gate against, an outlier; ignored: not used, id -1)",
        "properties": {"step": {"type": "integer"}, "t": {"type": "number"},
                       "ids": {"type": "array", "items": {"type": "integer"}},
                       "status": {"type": "array",
                                  "items": {"enum": ["matched", "new", "gated", "ignored"]}}},
    },
    "slamcore.Timing": {
        "title": "slamcore.Timing", "type": "object",
        "description": "per-block compute time and transfers of one step",
        "properties": {"step": {"type": "integer"}, "block_ms": {"type": "object"},
                       "transfer_ms": {"type": "object"}, "transfer_bytes": {"type": "object"},
                       "neff": {"type": "number"}, "resampled": {"type": "boolean"}},
    },
}


def observations_schema(step_fields: list[tuple[str, str]]) -> dict:
    """The schema of /observations with a boolean field per modality of one message a step: (name, description)
    of `Modality.step_field`, after `truth`."""
    schema = copy.deepcopy(SCHEMAS["slamcore.Observations"])
    props = list(schema["properties"].items())
    at = [k for k, _ in props].index("truth") + 1
    flags = [(name, {"type": "boolean", "description": text}) for name, text in step_fields]
    schema["properties"] = dict(props[:at] + flags + props[at:])
    return schema


def schema_bytes(schema: dict) -> bytes:
    return json.dumps(schema).encode()
