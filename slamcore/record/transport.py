"""Where a run's log stream goes: one stream of (topic, schema, encoding, time, bytes), encoded once by the
recorder (`slamcore.record.writer.RunRecorder`) and handed to each destination: the MCAP file (`McapFile`) and
the live view's server (`slamcore.live.LiveServer`). Metadata and attachments are the file's alone."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from mcap.writer import CompressionType, Writer

from slamcore.outdir import open_new

COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


@dataclass(frozen=True)
class Channel:
    """One topic of the stream: its schema (name, encoding `protobuf` or `jsonschema`, bytes) and the encoding
    of its messages (`protobuf` or `json`). `latched`: its messages stay (a viewer that subscribes late is sent
    them again: `LiveServer`)."""

    topic: str
    schema_name: str
    schema_encoding: str
    schema: bytes
    message_encoding: str
    latched: bool = False


class Destination:
    """A place the stream goes. `eager`: it is told every channel before the first message (a live viewer
    subscribes to a topic it has been told of), where a file declares each with its first message."""

    eager = False

    def add_channel(self, channel: Channel) -> None:
        """Declare a channel (once, before its first message)."""

    def add_message(self, topic: str, log_time: int, data: bytes, sequence: int) -> None:
        """One message of a declared channel; `log_time` in ns, `sequence` per channel from 0."""

    def flush(self) -> None:
        """After each step."""

    def close(self) -> None:
        """At the end (also after a failure)."""


class McapFile(Destination):
    """The run's MCAP file, written through a new file (never through a link); started here, finished by
    `close`. Schemas are written once each, channels with their first message."""

    def __init__(self, path: str | Path, version: str, compression: str, chunk_kib: int):
        self.file = open_new(path)
        self.writer = Writer(self.file, chunk_size=chunk_kib * 1024, compression=COMPRESSION[compression],
                             enable_data_crcs=True)
        self.writer.start(profile="", library=f"slamcore {version}")
        self.schema_ids: dict[tuple[str, str, bytes], int] = {}
        self.channel_ids: dict[str, int] = {}

    def add_channel(self, channel: Channel) -> None:
        key = (channel.schema_name, channel.schema_encoding, channel.schema)
        if key not in self.schema_ids:
            self.schema_ids[key] = self.writer.register_schema(*key)
        self.channel_ids[channel.topic] = self.writer.register_channel(channel.topic, channel.message_encoding,
                                                                       self.schema_ids[key])

    def add_message(self, topic: str, log_time: int, data: bytes, sequence: int) -> None:
        self.writer.add_message(self.channel_ids[topic], log_time=log_time, data=data, publish_time=log_time,
                                sequence=sequence)

    def add_metadata(self, name: str, record: dict[str, str]) -> None:
        self.writer.add_metadata(name, record)

    def add_attachment(self, name: str, media_type: str, data: bytes) -> None:
        self.writer.add_attachment(0, 0, name, media_type, data)

    def flush(self) -> None:
        self.file.flush()

    def close(self) -> None:
        """Write the summary section and close the file."""
        try:
            self.writer.finish()
        finally:
            self.file.close()


class LogStream:
    """The recorder's one stream: each channel declared to every destination once (an eager one at the start,
    the others with the channel's first message), each message handed to all of them, its sequence counted
    per channel from 0."""

    def __init__(self, destinations: list[Destination], topics: Iterable[str], make: Callable[[str], Channel]):
        self.destinations = destinations
        self.make = make  # topic -> its Channel (made once, when a destination first needs it)
        self.channels: dict[str, Channel] = {}
        self.declared: set[str] = set()
        self.sequence: dict[str, int] = {}
        for d in destinations:
            if d.eager:
                for topic in topics:
                    d.add_channel(self.channel(topic))

    def channel(self, topic: str) -> Channel:
        if topic not in self.channels:
            self.channels[topic] = self.make(topic)
        return self.channels[topic]

    def declare(self, topic: str) -> None:
        if topic not in self.declared:
            self.declared.add(topic)
            for d in self.destinations:
                if not d.eager:
                    d.add_channel(self.channel(topic))

    def put(self, topic: str, log_time: int, data: bytes) -> None:
        self.declare(topic)
        seq = self.sequence[topic] = self.sequence.get(topic, -1) + 1
        for d in self.destinations:
            d.add_message(topic, log_time, data, seq)

    def flush(self) -> None:
        for d in self.destinations:
            d.flush()

    def close(self) -> None:
        """Every destination closed, each one even when another fails; the first failure raised."""
        failure = None
        for d in self.destinations:
            try:
                d.close()
            except Exception as exc:
                failure = failure or exc
        if failure is not None:
            raise failure
