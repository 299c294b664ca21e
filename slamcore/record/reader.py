"""Reading slamcore MCAP logs back: the recorded inputs (for replay and `source.kind: mcap`), and `info`.

Every failure is one line naming the file and what is wrong (ConfigError, exit 2): a missing file, a file that
is not MCAP, one that is truncated or corrupted (with how many messages are readable before the damage), or an
MCAP that no slamcore run or import wrote.
"""

from __future__ import annotations

import json
import shlex
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import NonSeekingReader, SeekingReader

from slamcore.errors import ConfigError
from slamcore.inputs import open_input
from slamcore.record import channels as ch
from slamcore.record.integrity import ChunkSizeError, check_digest, check_summary_crc
from slamcore.record.modality import modalities
from slamcore.sources import Step, raw

MAGIC = b"\x89MCAP0\r\n"


def _readable_prefix(path: Path) -> tuple[int, str]:
    """How many messages a streaming reader gets before the file's damage, and what stopped it."""
    count = 0
    try:
        with open(path, "rb") as f:
            for _ in NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False):
                count += 1
    except Exception as exc:  # any decoding failure ends the readable prefix
        return count, f"{type(exc).__name__}: {exc}".strip()
    return count, "no summary at the end of the file"


def open_log(path: str | Path) -> tuple[Any, SeekingReader, Any]:
    """Open an MCAP file for seeking reads; returns (file, reader, summary)."""
    p = Path(path)
    f = open_input(p, "an MCAP log")  # a regular file: not a FIFO or a device (slamcore.inputs)
    if f.read(len(MAGIC)) != MAGIC:
        f.close()
        bag = "; it is a ROS 2 bag's metadata: give the bag's folder, " + str(p.parent) \
            if p.name == "metadata.yaml" else ""
        raise ConfigError(f"{p}: not an MCAP file (it does not start with the MCAP magic bytes){bag}")
    f.seek(0)
    reader = SeekingReader(f, validate_crcs=True)
    try:
        summary = reader.get_summary()
    except Exception as exc:  # McapError, struct.error, UnicodeDecodeError...: the summary's bytes are damaged
        summary, problem = None, str(exc) or type(exc).__name__
    else:
        problem = "no summary section"
    if summary is None:
        f.close()
        n, why = _readable_prefix(p)
        raise ConfigError(f"{p}: truncated or corrupted MCAP ({problem}); {n} messages are readable up to the "
                          f"last complete chunk ({why}); `slamcore recover {p} -o FIXED.mcap` rewrites them as a "
                          "whole log")
    try:  # the counts, time span and chunk index every reader uses come from the summary: its CRC first
        check_summary_crc(f, p)
    except BaseException:
        f.close()
        raise
    return f, reader, summary


def metadata(reader: SeekingReader, path: Path | str = "MCAP") -> dict[str, dict[str, str]]:
    """The log's metadata records by name; ConfigError when their bytes are damaged."""
    try:
        return {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    except Exception as exc:  # the record parser raises many types for damaged bytes
        raise ConfigError(f"{path}: corrupted MCAP metadata ({type(exc).__name__}: {str(exc)[:120]}); "
                          f"`slamcore info --verify {path}` says where, `slamcore recover` keeps what is readable") \
            from None


def log_messages(reader: SeekingReader, path: Path | str, topics: list[str]) -> Iterator[tuple[Any, Any]]:
    """(channel, message) of `topics` in log-time order: the one way commands read a log's messages (`export`,
    `plot`), so a damaged chunk (a flipped byte, a bad CRC, a cut record) is one line (ConfigError, exit 2) that
    says how many messages came before it and what to run, never the MCAP library's traceback."""
    count = 0
    try:
        for _, channel, message in reader.iter_messages(topics=topics, log_time_order=True):
            count += 1
            yield channel, message
    except ConfigError:
        raise
    except Exception as exc:  # CRCValidationError, decompressors, the record parser: many types for damaged bytes
        detail = " ".join(f"{type(exc).__name__}: {exc}".split())[:160]
        raise ConfigError(f"{path}: damaged MCAP after {count} messages of {', '.join(topics)} ({detail}); "
                          f"`slamcore info --verify {path}` says where, `slamcore recover {path} -o FIXED.mcap` "
                          "keeps what is readable") from None


@dataclass
class RecordedLog:
    """What a slamcore MCAP holds for replay."""

    path: Path
    config_yaml: str | None
    initial_pose: np.ndarray
    landmarks: np.ndarray | None
    summary: dict[str, Any] | None
    source: dict[str, Any]
    step_count: int | None = None  # one /odometry message a step, counted by the MCAP summary's statistics

    def config(self) -> dict:
        """The recorded config as a mapping (empty when none is recorded), read by the strict loader."""
        from slamcore.config import load_text

        return load_text(self.config_yaml, f"{self.path}: recorded config")

    def replay_config(self) -> dict:
        """The recorded config as a replay here takes it (issue 27, rule 7): what the recording machine forced
        beyond its own cores (`backends.options.cpu_mp.force_workers`) is not carried over, so the recorded
        worker count is capped by this machine's usable cores (the backend says so in one warning line);
        `--set backends.options.cpu_mp.force_workers=true` asks for it again. Nor is the live view
        (`output.sinks.live`, `--live`): a replay serves one only when its own command asks."""
        data = self.config()
        cpu_mp = ((data.get("backends") or {}).get("options") or {}).get("cpu_mp")
        if isinstance(cpu_mp, dict):
            cpu_mp.pop("force_workers", None)
        sinks = (data.get("output") or {}).get("sinks")
        if isinstance(sinks, dict):
            sinks.pop("live", None)
        return data

    def steps(self) -> Iterator[Step]:
        """The recorded steps, in order, with their exact inputs and their raw data, decoded by the registered
        modalities (`slamcore.record.Modality`: the camera's images, the laser's scans, a plugin's own)."""
        steps = _StepAssembler(self.path)
        f, reader, _ = open_log(self.path)
        try:
            for _, channel, message in reader.iter_messages(topics=steps.topics(), log_time_order=True):
                step = steps.add(channel.topic, message)
                if step is not None:
                    yield step
            steps.check_complete()
        except ChunkSizeError as exc:  # raised where the chunk is inflated, which does not know the file
            raise ConfigError(f"{self.path}: {exc}") from None
        except ConfigError:
            raise
        except Exception as exc:  # decompressors and the record parser raise many types for damaged bytes
            raise ConfigError(f"{self.path}: corrupted MCAP while reading messages "
                              f"({type(exc).__name__}: {exc})") from None
        finally:
            f.close()


class _StepAssembler:
    """Steps from a log's messages in log-time order: a step is whole once its /odometry and /observations have
    come, with the data of the modalities gathered since the previous step and that of the modalities of one
    message a step (`Modality.step_field`) at its log time, which may come before or after them."""

    def __init__(self, path: Path):
        self.path = path
        self.by_topic = {cls.topic: cls() for cls in modalities()}
        self.by_key = {m.key: m for m in self.by_topic.values()}
        self.per_step = [m for m in self.by_topic.values() if m.step_field]
        self.pending: dict[int, dict] = {}  # step -> its /odometry and /observations so far
        self.waiting: dict[int, tuple[dict, set[str]]] = {}  # log time -> a step, the keys of data not come yet
        self.early: dict[int, dict[str, Any]] = {}  # log time -> one-a-step data that came before its step
        self.gathered: dict[str, list] = {}  # key -> the decoded messages since the previous step
        self.next_step = 0  # steps come in order, each once

    def topics(self) -> list[str]:
        return [ch.ODOMETRY, ch.OBSERVATIONS, *self.by_topic]

    def add(self, topic: str, message: Any) -> Step | None:
        """Take one message; the step it completes, if any."""
        modality = self.by_topic.get(topic)
        if modality is not None:
            return self._data(modality, message)
        try:
            obj = json.loads(message.data)
            k = int(obj["step"])
        except (ValueError, KeyError, TypeError) as exc:
            raise ConfigError(f"{self.path}: bad {topic} message at log time {message.log_time} ns ({exc})") \
                from None
        if k < self.next_step or topic in self.pending.get(k, {}):
            raise ConfigError(f"{self.path}: step {k} is recorded twice on {topic} (at log time "
                              f"{message.log_time} ns); the log was edited or written by another tool")
        part = self.pending.setdefault(k, {})
        part[topic] = obj
        if len(part) < 2:
            return None
        self.next_step = k + 1
        del self.pending[k]
        part["raw"] = {key: self.by_key[key].gather(items) for key, items in self.gathered.items()}
        self.gathered = {}
        came = self.early.pop(message.log_time, {})
        missing = set()
        for m in self.per_step:
            if part[ch.OBSERVATIONS].get(m.step_field):
                if m.key in came:
                    part["raw"][m.key] = came[m.key]
                else:
                    missing.add(m.key)
        if missing:
            self.waiting[message.log_time] = part, missing
            return None
        return _step(part)

    def _data(self, modality: Any, message: Any) -> Step | None:
        data = modality.decode(message.data)
        if not modality.step_field:
            self.gathered.setdefault(modality.key, []).append(data)
            return None
        held = self.waiting.get(message.log_time)
        if held is None:
            self.early.setdefault(message.log_time, {})[modality.key] = data
            return None
        part, missing = held
        part["raw"][modality.key] = data
        missing.discard(modality.key)
        if missing:
            return None
        del self.waiting[message.log_time]
        return _step(part)

    def check_complete(self) -> None:
        """At the log's end: a step still waiting for its data is one line."""
        if self.waiting:
            first, missing = min(self.waiting.values(), key=lambda held: held[0][ch.ODOMETRY]["step"])
            m = next(m for m in self.per_step if m.key in missing)
            raise ConfigError(f"{self.path}: {len(self.waiting)} steps (the first: step {first[ch.ODOMETRY]['step']}) "
                              f"say they have {m.description} that the log does not hold on {m.topic}; the log is "
                              "incomplete (re-import or re-run it)")


def _step(part: dict) -> Step:
    odo, obs = part[ch.ODOMETRY], part[ch.OBSERVATIONS]
    z = np.asarray(obs["z"], float).reshape(-1, 2)
    ids = None if obs.get("ids") is None else np.asarray(obs["ids"], np.int64)
    truth = None if obs.get("truth") is None else np.asarray(obs["truth"], float)
    desc = None if obs.get("desc") is None else np.asarray(obs["desc"], float)
    return Step(t=float(odo["t"]), controls=np.asarray(odo["controls"], float).reshape(-1, 3), z=z, ids=ids,
                truth=truth, desc=desc, raw=raw(**part["raw"]))


def read_log(path: str | Path) -> RecordedLog:
    """Open a slamcore MCAP (a run's run.mcap or a `slamcore import`) for replay."""
    p = Path(path)
    f, reader, summary = open_log(p)
    try:
        topics = {c.topic for c in summary.channels.values()}
        missing = [t for t in (ch.ODOMETRY, ch.OBSERVATIONS) if t not in topics]
        if missing:
            raise ConfigError(f"{p}: not a slamcore log (no {' or '.join(missing)} channel); "
                              "record one with `slamcore run` or `slamcore import`")
        meta = metadata(reader, p)
        check_digest(meta, p)
        counts = summary.statistics.channel_message_counts if summary.statistics else {}
        odometry = [i for i, c in summary.channels.items() if c.topic == ch.ODOMETRY]
        step_count = counts.get(odometry[0]) if odometry and counts else None
    finally:
        f.close()
    try:
        src = {k: json.loads(v) for k, v in meta.get(ch.METADATA_SOURCE, {}).items()}
        pose = np.asarray(src.get("initial_pose", [0.0, 0.0, 0.0]), float)
        landmarks = src.get("landmarks")
        landmarks = None if landmarks is None else np.asarray(landmarks, float).reshape(-1, 2)
        summ = meta.get(ch.METADATA_SUMMARY, {}).get("summary")
        summ = None if summ is None else json.loads(summ)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"the initial pose must be 3 finite numbers, got {src.get('initial_pose')!r}")
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{p}: bad recorded source metadata ({str(exc).splitlines()[0]}); use the original log") \
            from None
    return RecordedLog(p, meta.get(ch.METADATA_RUN, {}).get("config"), pose, landmarks, summ, src, step_count)


@dataclass(frozen=True)
class StepAssociations:
    """One step of /slam/association_ids: per observation, the landmark id in the best particle's map (-1: none)
    and its status (`matched`, `new`, `gated`, `ignored`; slamcore.record.channels)."""

    step: int
    t: float
    ids: np.ndarray
    status: tuple[str, ...]


def association_ids(path: str | Path) -> list[StepAssociations]:
    """The association ids a run logged, a step each in order; one line (ConfigError) for a log without them (a
    run from before they were logged, or with `output.sinks.mcap.association_ids: false`) or a bad message."""
    p = Path(path)
    f, reader, summary = open_log(p)
    try:
        if ch.ASSOCIATION_IDS not in {c.topic for c in summary.channels.values()}:
            raise ConfigError(f"{p}: no {ch.ASSOCIATION_IDS} channel (a log from before the associations were "
                              "logged, or output.sinks.mcap.association_ids: false); log them from its own inputs: "
                              f"slamcore replay {shlex.quote(str(p))} --set output.sinks.mcap.association_ids=true "
                              "--out NEW")
        out = []
        for _, message in log_messages(reader, p, [ch.ASSOCIATION_IDS]):
            try:
                obj = json.loads(message.data)
                step = StepAssociations(int(obj["step"]), float(obj["t"]), np.asarray(obj["ids"], np.int64),
                                        tuple(str(s) for s in obj["status"]))
            except (ValueError, KeyError, TypeError) as exc:
                raise ConfigError(f"{p}: bad {ch.ASSOCIATION_IDS} message at log time {message.log_time} ns "
                                  f"({exc})") from None
            if len(step.ids) != len(step.status):
                raise ConfigError(f"{p}: a {ch.ASSOCIATION_IDS} message of step {step.step} has {len(step.ids)} "
                                  f"ids and {len(step.status)} statuses; the log was edited or written by another tool")
            out.append(step)
        return out
    finally:
        f.close()


def info(path: str | Path) -> dict[str, Any]:
    """Topics (schema, message count), time span, metadata names and the recorded config of an MCAP file."""
    f, reader, summary = open_log(path)
    try:
        stats = summary.statistics
        counts = stats.channel_message_counts if stats else Counter()
        topics = []
        for cid, c in sorted(summary.channels.items(), key=lambda kv: kv[1].topic):
            schema = summary.schemas.get(c.schema_id)
            topics.append({"topic": c.topic, "schema": schema.name if schema else "", "encoding": c.message_encoding,
                           "messages": int(counts.get(cid, 0))})
        meta = metadata(reader, path)
    finally:
        f.close()
    has_digest = check_digest(meta, path)
    start = stats.message_start_time / 1e9 if stats else None
    end = stats.message_end_time / 1e9 if stats else None
    return {"path": str(path), "topics": topics, "messages": int(stats.message_count) if stats else 0,
            "start_s": start, "end_s": end, "metadata": sorted(meta), "digest": has_digest,
            "config": meta.get(ch.METADATA_RUN, {}).get("config"),
            "summary": meta.get(ch.METADATA_SUMMARY, {}).get("summary")}
