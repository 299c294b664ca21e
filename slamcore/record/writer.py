"""A run's MCAP log: inputs, outputs, timings and the resolved config, in Foxglove's schemas.

The recorder writes what replay needs of each step (the inputs) and the filter's outputs. The step's raw data
is written by its modality (`slamcore.record.Modality`, registered by a plugin: the camera's images, the laser's
scans) and what a sensor saw by the sensor (`Sensor.channels`, `Sensor.write_log`), both through the
`LogChannels` the recorder hands them; the recorder names no sensor."""

from __future__ import annotations

import importlib
import json
import time
from pathlib import Path
from typing import Any, Literal

import numpy as np
from mcap_protobuf.schema import build_file_descriptor_set
from pydantic import Field

from slamcore.blocks import StepInputs
from slamcore.errors import ConfigError
from slamcore.pose_estimate import normalised_weights, weighted_pose
from slamcore.record import channels as ch
from slamcore.record import foxglove as fx
from slamcore.record.integrity import digest
from slamcore.record.modality import LogChannels, modalities
from slamcore.record.transport import Channel, Destination, LogStream, McapFile
from slamcore.sinks.base import SinkOptions
from slamcore.state import FREE, GATED, ID_STRIDE, NEW


class LogOptions(SinkOptions):
    """What a log holds and how it is packed: the mcap sink's options (`output.sinks.mcap`), and `slamcore import`'s."""

    enabled: bool = Field(True, description="write run.mcap (inputs, outputs, timings, config)")
    particles_every: int = Field(1, ge=0, description="log all particle poses every N steps (0: never)")
    landmarks_every: int = Field(10, ge=0, description="log the best particle's map every N steps (0: at the end)")
    path_every: int = Field(50, ge=0, description="log the estimated path (and the ground truth's and GPS's "
                            "trails) every N steps (0: at the end)")
    associations_every: int = Field(1, ge=0, description="draw the step's observations as lines to their "
                                    "landmarks every N steps (0: never)")
    association_ids: bool = Field(True, description="log each observation's landmark id in the best particle's "
                                  "map every step on /slam/association_ids (what `slamcore smooth` reads)")
    statics_every_s: float = Field(1.0, gt=0, description="send the static transforms (mounts) again every this "
                                   "many seconds of log time, so a viewer that seeks has them [s]")
    compression: Literal["lz4", "zstd", "none"] = Field("lz4", description="MCAP chunk compression")
    chunk_kib: int = Field(1024, gt=0, le=65536, description="MCAP chunk size [KiB]")


PROTOBUF = {ch.POSE: "PoseInFrame", ch.PARTICLES: "PosesInFrame", ch.PATH: "PosesInFrame",
            ch.LANDMARKS: "SceneUpdate", ch.GROUND_TRUTH: "PoseInFrame", ch.GROUND_TRUTH_LANDMARKS: "SceneUpdate",
            ch.TF: "FrameTransform", ch.GPS: "SceneUpdate", ch.MAP: "Grid", ch.POSE_ELLIPSE: "SceneUpdate",
            ch.ASSOCIATIONS: "SceneUpdate", ch.DEAD_RECKONING: "PoseInFrame", ch.GROUND_TRUTH_PATH: "PosesInFrame",
            ch.GPS_PATH: "PosesInFrame", ch.POSE_RAW: "PoseInFrame"}
EAGER = (ch.ODOMETRY, ch.OBSERVATIONS)  # declared even when empty: they make a file a slamcore log
JSON = {ch.ODOMETRY: "slamcore.Odometry", ch.OBSERVATIONS: "slamcore.Observations", ch.TIMING: "slamcore.Timing",
        ch.POSE_COVARIANCE: "slamcore.PoseCovariance", ch.EVENTS: "slamcore.Event",
        ch.ASSOCIATION_IDS: "slamcore.AssociationIds"}
LATCHED = (ch.GROUND_TRUTH_LANDMARKS,)  # sent once and meant to stay: a late live viewer is sent them again




def ns(t: float) -> int:
    return max(0, int(round(t * 1e9)))


class Trail:
    """A growing path on a PosesInFrame topic, sent in segments (each from the previous one's last pose on, so
    the log grows linearly) and whole once at the end."""

    def __init__(self, topic: str, frame: str = "map") -> None:
        self.topic, self.frame = topic, frame
        self.t: list[float] = []
        self.poses: list[np.ndarray] = []
        self.sent = 0  # poses already on the topic

    def add(self, t: float, pose: np.ndarray) -> None:
        self.t.append(t)
        self.poses.append(np.asarray(pose, float))

    def segment(self, put) -> None:
        if len(self.poses) > self.sent:
            start, t = max(self.sent - 1, 0), self.t[-1]
            put(self.topic, t, fx.poses_in_frame(t, np.array(self.poses[start:]), self.frame))
            self.sent = len(self.poses)

    def whole(self, put) -> None:
        if self.poses:
            t = self.t[-1]
            put(self.topic, t, fx.poses_in_frame(t, np.array(self.poses), self.frame))


def log_topics(declared: list[tuple[str, dict[str, str]]]) -> dict[str, str]:
    """Every channel of a log, topic -> schema name: the recorder's own and those its modalities and sensor
    declare (who, their channels). A topic declared with another schema than it has is one line (ConfigError)."""
    topics = {**PROTOBUF, **JSON}
    for who, channels in declared:
        for topic, name in channels.items():
            if topics.setdefault(topic, name) != name:
                raise ConfigError(f"{who} declares the log channel {topic} as {name}, but it is {topics[topic]}; "
                                  "give it a topic of its own")
    return topics


def foxglove_message(name: str) -> type:
    """The protobuf class of a Foxglove schema name (`LaserScan`: foxglove_schemas_protobuf's LaserScan)."""
    return getattr(importlib.import_module(f"foxglove_schemas_protobuf.{name}_pb2"), name)


class RunRecorder:
    """Writes one run's log stream (`slamcore.record.transport`): to its MCAP at `path` (None: no file), flushed
    after every step so a killed run leaves every complete chunk, and to the `live` destination (the live view's
    server, `slamcore.live`) when given. Each message is encoded once, whatever the destinations."""

    def __init__(self, path: str | Path | None, config_yaml: str, output: LogOptions, source_meta: dict[str, Any],
                 version: str, sensor=None, measurement=None, live: Destination | None = None):
        self.out = output
        self.modalities = [cls(measurement) for cls in modalities()]
        declared = [(f"modality '{m.key}'", m.channels) for m in self.modalities]
        if sensor is not None:
            declared.append((f"sensor '{type(sensor).kind}'", type(sensor).channels))
        self.topics = log_topics(declared)  # before the file: a clash leaves none behind
        self.sensor = sensor
        self.log = LogChannels(self._put, output.statics_every_s)
        step_fields = [(m.step_field, f"{m.description} of this step is on {m.topic}") for m in self.modalities
                       if m.step_field]
        self.json_schemas = {name: schema for m in self.modalities for name, schema in m.schemas.items()}
        self.json_schemas.update({**ch.SCHEMAS, "slamcore.Observations": ch.observations_schema(step_fields)})
        # a new file, never through a link (closed in finish())
        self.file = None if path is None else McapFile(path, version, output.compression, output.chunk_kib)
        self.stream = LogStream([d for d in (self.file, live) if d is not None], self.topics, self._channel)
        for topic in EAGER:  # the others are declared with their first message: no empty channels
            self.stream.declare(topic)
        if self.file is not None:
            self._metadata(config_yaml, source_meta, version)
        self.path = Trail(ch.PATH)
        self.truth_path = Trail(ch.GROUND_TRUTH_PATH)
        self.measurement = measurement
        ref = source_meta.get("reference")
        self.gps = None if not ref else np.asarray(ref, float).reshape(-1, 3)
        self.gps_sent = 0
        self.gps_frame = "gps" if source_meta.get("align_reference") else "map"
        self.gps_path = Trail(ch.GPS_PATH, self.gps_frame)
        landmarks = source_meta.get("landmarks")
        self.true_landmarks = None if not landmarks else np.asarray(landmarks, float)

    def _metadata(self, config_yaml: str, source_meta: dict[str, Any], version: str) -> None:
        """The file's own records: the run's config and version, the source's metadata, their digest, and the
        config as an attachment (none of them is on the live view)."""
        meta = {ch.METADATA_RUN: {"config": config_yaml, "version": version,
                                  "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())},
                ch.METADATA_SOURCE: {k: json.dumps(v) for k, v in source_meta.items()}}
        for name, record in meta.items():
            self.file.add_metadata(name, record)
        self.file.add_metadata(ch.METADATA_DIGEST, {"sha256": digest(meta)})
        self.file.add_attachment("config.yaml", "application/yaml", config_yaml.encode())

    def _channel(self, topic: str) -> Channel:
        """A topic's channel in the stream: a JSON schema of the log's own or a Foxglove protobuf message."""
        name = self.topics[topic]
        if name in self.json_schemas:
            return Channel(topic, name, "jsonschema", ch.schema_bytes(self.json_schemas[name]), "json",
                           topic in LATCHED)
        message = foxglove_message(name)
        return Channel(topic, message.DESCRIPTOR.full_name, "protobuf",
                       build_file_descriptor_set(message_class=message).SerializeToString(), "protobuf",
                       topic in LATCHED)

    def _put(self, topic: str, t: float, data: bytes) -> None:
        self.stream.put(topic, ns(t), data)

    def _mounts(self, t: float) -> None:
        """At the first step and again every `statics_every_s` of log time: where the measurement's sensor sits on
        the vehicle (base_link), on /tf, as its model says (`mounting()`: frame, origin, axes; a model without one
        has no frame). A viewer that seeks keeps only the transforms near the time it seeks to, so a static
        transform sent once would be lost; sent again it is never far."""
        mounting = getattr(self.measurement, "mounting", None)
        if mounting is not None and self.log.due("mounts", t):
            frame, origin, axes = mounting()
            self._put(ch.TF, t, fx.mount_transform(t, frame, origin, axes))

    def _gps(self, t: float) -> None:
        """The reference fixes (GPS) up to time t, each a sphere at its own time in the GPS frame."""
        gps = self.gps
        while self.gps_sent < len(gps) and gps[self.gps_sent, 0] <= t:
            tf, x, y = gps[self.gps_sent]
            self._put(ch.GPS, tf, fx.position_marker(tf, np.array([x, y]), "gps", (0.1, 0.8, 0.2, 0.9),
                                                     self.gps_frame))
            self.gps_path.add(tf, np.array([x, y, 0.0]))  # a fix has no heading
            self.gps_sent += 1

    def _json(self, topic: str, t: float, obj: dict) -> None:
        self._put(topic, t, json.dumps(obj, separators=(",", ":")).encode())

    def inputs(self, inp: StepInputs, truth: np.ndarray | None, raw: dict[str, Any] | None = None) -> None:
        """The step's inputs, exactly (what replay reads back), and the raw data behind its observations (each
        registered modality's, `Step.raw`, written by the modality)."""
        if self.true_landmarks is not None:  # once, at the log's first time
            lm, self.true_landmarks = self.true_landmarks, None
            self._put(ch.GROUND_TRUTH_LANDMARKS, inp.t, fx.landmark_scene(
                inp.t, lm, np.tile(np.eye(2) * 0.01, (len(lm), 1, 1)), "true_landmarks", (0.1, 0.1, 0.1, 0.9)))
        raw = raw or {}
        for modality in self.modalities:  # first: its messages are stamped up to the step's time (a laser's scans)
            if raw.get(modality.key) is not None:
                modality.encode(self.log, inp.t, raw[modality.key])
        self._mounts(inp.t)
        if self.gps is not None:
            self._gps(inp.t)
        self._json(ch.ODOMETRY, inp.t, {"step": inp.step, "t": inp.t, "controls": inp.controls.tolist()})
        self._json(ch.OBSERVATIONS, inp.t, {
            "step": inp.step, "t": inp.t, "z": inp.z.tolist(),
            "ids": None if inp.ids is None else np.asarray(inp.ids).tolist(),
            "desc": None if inp.desc is None else np.asarray(inp.desc, float).tolist(),
            "truth": None if truth is None else np.asarray(truth, float).tolist(),
            **{m.step_field: raw.get(m.key) is not None for m in self.modalities if m.step_field}})
        if truth is not None:
            self._put(ch.GROUND_TRUTH, inp.t, fx.pose_in_frame(inp.t, truth))
            self.truth_path.add(inp.t, truth)
        if self.out.path_every and inp.step % self.out.path_every == 0:
            self.truth_path.segment(self._put)
            self.gps_path.segment(self._put)

    def reads_particles(self, k: int) -> bool:
        """Whether step k's record has its particle set read (`outputs`, `pose_covariance` aside): the particles,
        the map, the associations' pairing, or a sensor's own log."""
        o = self.out

        def due(every: int) -> bool:
            return bool(every) and k % every == 0

        return (self.sensor is not None or o.association_ids or due(o.particles_every) or due(o.landmarks_every)
                or due(o.associations_every))

    def step(self, record) -> None:
        """One step of a run (a `slamcore.sinks.StepRecord`): its inputs and raw data, what the sensor saw, the
        filter's outputs."""
        step = record.step
        self.inputs(record.inputs, step.truth, step.raw)
        if self.sensor is not None and record.observations is not None:
            self.sensor.write_log(self.log, record)
        self.outputs(record)

    def outputs(self, record) -> None:
        """The step's estimate (/slam/pose; the one before it was followed on /slam/pose_raw, and the step's
        events on /slam/events, under filter.estimate_follow), its covariance and ellipse, the frames map -> odom ->
        base_link (odom -> base_link the dead reckoning, map -> odom the estimate times its inverse), the particles, the
        observations' associations, the map and the path as `output.sinks.mcap` asks, and the step's timing."""
        t, k, pose = record.inputs.t, record.inputs.step, np.asarray(record.pose, float)
        o = self.out
        self._put(ch.POSE, t, fx.pose_in_frame(t, pose))
        self.pose_covariance(record)
        if record.pose_raw is not None:
            self._put(ch.POSE_RAW, t, fx.pose_in_frame(t, np.asarray(record.pose_raw, float)))
        for event in record.events:
            self._json(ch.EVENTS, t, event)
        dr = np.asarray(record.dead_reckoning, float)
        self._put(ch.TF, t, fx.frame_transform(t, "map", "odom", fx.compose(pose, fx.inverse(dr))))
        self._put(ch.TF, t, fx.frame_transform(t, "odom", "base_link", dr))
        self._put(ch.DEAD_RECKONING, t, fx.pose_in_frame(t, dr, "odom"))
        self.path.add(t, pose)
        if o.particles_every and k % o.particles_every == 0:
            self._put(ch.PARTICLES, t, fx.poses_in_frame(t, record.particles.fetch("pose")["pose"]))
        lines = bool(o.associations_every) and k % o.associations_every == 0
        if lines or o.association_ids:
            pairing = self.pairing(record)
            if o.association_ids:
                self._json(ch.ASSOCIATION_IDS, t, {"step": k, "t": t, "ids": [p[1] for p in pairing],
                                                   "status": [p[0] for p in pairing]})
            if lines:
                self.associations(record, pairing)
        if o.landmarks_every and k % o.landmarks_every == 0:
            self.landmarks(t, record.particles)
        if o.path_every and k % o.path_every == 0:
            self.path.segment(self._put)
        tm = record.timing
        timing = {"step": k,  # the step's blocks, or Scheduler.ONE_CALL's row for blocks that went in one call
                  "block_ms": {b: 1e3 * s for b, s in tm.block_s.items()},
                  "transfer_ms": {b: 1e3 * s for b, s in tm.transfer_s.items()},
                  "transfer_bytes": dict(tm.transfer_bytes)}
        if "neff" in record.outputs:
            timing["neff"] = float(record.outputs["neff"])
            timing["resampled"] = bool(record.outputs["resampled"])
        self._json(ch.TIMING, t, timing)
        self.stream.flush()

    def pose_covariance(self, record) -> None:
        """The estimate's covariance on /slam/pose_covariance (the step's `pose_cov`: its cluster's; under
        filter.estimate: mean, none is computed, so the weighted covariance of all particles) and its x-y 2-sigma
        ellipse at the estimate on /slam/pose_ellipse."""
        t, pose, cov = record.inputs.t, record.pose, record.pose_cov
        if cov is None:
            f = record.particles.fetch("pose", "log_weight")
            cov = weighted_pose(f["pose"], normalised_weights(f["log_weight"]))[1]
        cov = np.asarray(cov, float)
        self._json(ch.POSE_COVARIANCE, t, {"step": record.inputs.step, "t": t, "frame_id": "map",
                                           "covariance": cov.reshape(-1).tolist()})
        self._put(ch.POSE_ELLIPSE, t, fx.landmark_scene(t, np.asarray(pose[None, :2], float), cov[None, :2, :2],
                                                        "pose", (0.6, 0.2, 0.9, 0.35)))

    def pairing(self, record) -> list[tuple[str, int, int | None]]:
        """Each observation of the step, in order: (status, landmark id, slot) in the best particle's map, status
        `matched`, `new` (the id FB4 gave the landmark it started), `gated` (the landmark it failed the gate
        against) or `ignored` (id -1). The pairing is the best particle's `assoc` (its ancestor's row, as FB5
        copied the map but not the step's fields). A landmark FB3 removed this step has no slot (None, id -1);
        were its slot refilled by FB4 in the same step, the pairing would name the new landmark."""
        inp, P = record.inputs, record.particles
        if not inp.K:
            return []
        m = P.best_particle()
        a = int(P.fetch_particle(m, "ancestor")["ancestor"])
        assoc = np.asarray(P.fetch_particle(a, "assoc")["assoc"]).tolist()
        ids = np.asarray(P.fetch_particle(m, "lm_id")["lm_id"])
        known = inp.ids is not None and P.spec.association == "known"
        out: list[tuple[str, int, int | None]] = []
        for k, s in enumerate(assoc):
            if s >= 0:
                kind, slot = "matched", s
            elif s == NEW:  # FB4's id for it (slamcore.reference.initialize)
                new_id = int(inp.ids[k]) if known else inp.step * ID_STRIDE + k
                kind, slot = "new", next(iter(np.flatnonzero(ids == new_id)), None)
            elif s <= GATED:
                kind, slot = "gated", GATED - s
            else:
                kind, slot = "ignored", None
            if slot is not None and ids[slot] == FREE:
                slot = None
            out.append((kind, -1 if slot is None else int(ids[slot]), None if slot is None else int(slot)))
        return out

    def associations(self, record, pairing: list[tuple[str, int, int | None]]) -> None:
        """The step's observations on /slam/associations as lines in the map, from the sensor (its mounting on
        the estimate) to the landmark each was associated with in the best particle's map (`pairing`): matched
        (green), a new landmark at its initialized position (blue), or gated out as an outlier (red, to the
        landmark it failed against). Sensor-neutral: the landmarks are points of the measurement model
        (`points`)."""
        t, P = record.inputs.t, record.particles
        segments: dict[str, list] = {"matched": [], "new": [], "gated": []}
        if any(slot is not None for _, _, slot in pairing):
            lm = P.fetch_particle(P.best_particle(), "lm_mean", "lm_anchor")  # positions only: no lm_cov read back
            mean = np.asarray(lm["lm_mean"], float)
            no_cov = np.zeros(mean.shape + mean.shape[-1:])
            points = np.asarray(P.spec.measurement.points(mean, no_cov, lm["lm_anchor"])[0], float)
            points = np.hstack([points[:, :3], np.zeros((len(points), 3 - points.shape[1]))])
            origin = self._sensor_origin(np.asarray(record.pose, float))
            for kind, _, slot in pairing:
                if slot is not None and kind in segments:
                    segments[kind].append((origin, points[slot]))
        self._put(ch.ASSOCIATIONS, t, fx.line_scene(t, {k: np.array(v) for k, v in segments.items()},
                                                    "associations"))

    def _sensor_origin(self, pose: np.ndarray) -> np.ndarray:
        """Where the sensor is in the map at the vehicle pose: its mounting's origin (the vehicle's when its
        model has none)."""
        mounting = getattr(self.measurement, "mounting", None)
        x, y, z = mounting()[1] if mounting is not None else (0.0, 0.0, 0.0)
        at = fx.compose(pose, np.array([float(x), float(y), 0.0]))
        return np.array([at[0], at[1], float(z)])

    def landmarks(self, t: float, particles) -> None:
        mean, cov, ids = particles.best_map()
        self._put(ch.LANDMARKS, t, fx.landmark_scene(t, mean, cov, "map", (1.0, 0.55, 0.0, 0.8), ids=ids))

    def close(self, summary: dict[str, Any], particles, gps_alignment: np.ndarray | None = None) -> None:
        """The whole path (and the ground truth's and GPS's trails) once and the last map, the GPS frame's place
        in the map (the SE(2) alignment the ATE used, estimate's frame -> GPS frame), the run's summary, and the
        file's summary section."""
        if self.path.poses:
            t = self.path.t[-1]
            for trail in (self.path, self.truth_path, self.gps_path):
                trail.whole(self._put)
            self.landmarks(t, particles)
            if gps_alignment is not None and self.gps_frame == "gps":
                from slamcore.metrics import invert_se2

                # known only now (the ATE's alignment of the whole run): sent at the last step's time, the
                # log's latest, never back-dated; a viewer preloads /tf, so it places the fixes from the start
                self._put(ch.TF, t, fx.frame_transform(t, "map", "gps", invert_se2(gps_alignment)))
        if self.file is not None:  # metadata is the file's alone
            self.file.add_metadata(ch.METADATA_SUMMARY, {"summary": json.dumps(summary)})
        self.finish()

    def grid(self, t: float, cells: np.ndarray, origin: tuple[float, float], resolution: float,
             field: str) -> None:
        """An occupancy grid on /map (foxglove.Grid, one uint8 `field`; `slamcore.record.foxglove.grid`)."""
        self._put(ch.MAP, t, fx.grid(t, cells, origin, resolution, field))

    def finish(self) -> None:
        """Close every destination: the file's summary section written, the live server stopped."""
        self.stream.close()
