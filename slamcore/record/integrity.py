"""What protects a slamcore log, and how a damaged one is checked and recovered.

A log carries three kinds of checks:

- each chunk's CRC (the MCAP writer's) covers the messages, and a data-section CRC covers every byte of the file
  before the summary, metadata included; both are read in full by `verify`;
- a digest record (`slamcore.digest`: the SHA-256 of the `slamcore.run` and `slamcore.source` records, the
  recorded config, source metadata and initial pose that a replay trusts) is checked whenever a log is opened for
  replay or `info`, which read only those records: a changed byte there is one line and exit 2, not a different
  trajectory with exit 0.

`recover` rewrites the readable prefix of a truncated or damaged log (every complete chunk and the records before
the damage) as a whole MCAP that replays; it is `slamcore recover`.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import struct
import zlib
from pathlib import Path
from typing import Any

from mcap.stream_reader import StreamReader

from slamcore.errors import ConfigError
from slamcore.inputs import open_input
from slamcore.record import channels as ch

COVERED = (ch.METADATA_RUN, ch.METADATA_SOURCE)

#: The most a chunk may inflate to (issue 27, rule 7). slamcore writes chunks of at most output.sinks.mcap.chunk_kib
#: (64 MiB) plus the message that filled one; a chunk that declares more is refused before it is inflated, and one
#: that inflates beyond what it declares is stopped there: a few MB of forged log cannot take GBs and minutes.
MAX_CHUNK_BYTES = 256 * 2**20


class ChunkSizeError(ConfigError):
    """A chunk that declares, or inflates to, more than MAX_CHUNK_BYTES or than it declares."""


def _inflate(chunk: Any, limit: int) -> bytes:
    """A chunk's records, inflated to at most `limit` + 1 bytes (one more than allowed shows it is too long)."""
    if chunk.compression == "lz4":
        import lz4.frame

        return lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=limit + 1)
    if chunk.compression == "zstd":
        import zstandard

        with zstandard.ZstdDecompressor().stream_reader(chunk.data) as r:
            parts, size = [], 0
            while size <= limit:
                part = r.read(limit + 1 - size)
                if not part:
                    break
                parts.append(part)
                size += len(part)
            return b"".join(parts)
    if chunk.compression == "":
        return chunk.data
    from mcap.exceptions import UnsupportedCompressionError

    raise UnsupportedCompressionError(chunk.compression)


def bounded_chunk_data(chunk: Any, validate_crc: bool = False) -> tuple[Any, int]:
    """mcap's `get_chunk_data_stream`, bounded: every MCAP read of slamcore (replay, `info`, `export`, `verify`,
    `recover`, the readable prefix of a damaged log) inflates chunks through this. A chunk whose declared size
    is beyond MAX_CHUNK_BYTES is refused before it is inflated, and one that inflates beyond its declared size is
    refused once that size is passed (ChunkSizeError: a ConfigError, one line and exit 2 through any door)."""
    import zlib

    from mcap.data_stream import ReadDataStream
    from mcap.stream_reader import CRCValidationError

    declared = int(chunk.uncompressed_size)
    if declared > MAX_CHUNK_BYTES:
        raise ChunkSizeError(f"a chunk declares {declared} bytes uncompressed, beyond slamcore's limit of "
                            f"{MAX_CHUNK_BYTES // 2**20} MiB a chunk (slamcore writes at most 64 MiB); the log is "
                            "forged or damaged: not inflated")
    data = _inflate(chunk, declared)
    if len(data) > declared:
        raise ChunkSizeError(f"a chunk inflates beyond the {declared} bytes it declares; the log is forged or "
                            "damaged: stopped there")
    if validate_crc and chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        raise CRCValidationError(expected=chunk.uncompressed_crc, actual=zlib.crc32(data), record=chunk)
    return ReadDataStream(io.BytesIO(data)), len(data)


def _install_bound() -> None:
    """Route the mcap library's chunk inflation through `bounded_chunk_data` (its readers look the function up in
    `mcap.stream_reader` at each chunk)."""
    import mcap.stream_reader

    mcap.stream_reader.get_chunk_data_stream = bounded_chunk_data


_install_bound()


def digest(meta: dict[str, dict[str, str]]) -> str:
    """The SHA-256 (hex) of the records a replay trusts, in a canonical JSON form."""
    body = {name: dict(sorted(meta.get(name, {}).items())) for name in COVERED}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def check_digest(meta: dict[str, dict[str, str]], path: Path | str) -> bool:
    """Whether the log has a digest (older logs have none); ConfigError when it does not match."""
    stored = meta.get(ch.METADATA_DIGEST, {}).get("sha256")
    if stored is None:
        return False
    if stored != digest(meta):
        raise ConfigError(f"{path}: the recorded config or source metadata was changed after the run wrote it "
                          "(its digest does not match), so a replay would not reproduce the run; use the original "
                          "log")
    return True


def _records(path: Path, emit_chunks: bool = False) -> tuple[StreamReader, Any]:
    f = open_input(path, "an MCAP log")  # a regular file: not a FIFO or a device (slamcore.inputs)
    return StreamReader(f, validate_crcs=True, emit_chunks=emit_chunks), f


def verify(path: str | Path) -> dict[str, Any]:
    """Read every record, checking each chunk's CRC, the data-section CRC and the digest. Returns the counts;
    ConfigError naming the first damage (with how many messages come before it)."""
    from mcap.records import Chunk, DataEnd, Message, Metadata
    from mcap.stream_reader import breakup_chunk

    p = Path(path)
    reader, f = _records(p, emit_chunks=True)
    messages = chunks = 0
    meta: dict[str, dict[str, str]] = {}
    data_crc = False
    try:
        for record in reader.records:
            if isinstance(record, Chunk):
                chunks += 1
                messages += sum(isinstance(r, Message) for r in breakup_chunk(record, validate_crc=True))
            elif isinstance(record, Message):
                messages += 1
            elif isinstance(record, Metadata):
                meta[record.name] = dict(record.metadata)
            elif isinstance(record, DataEnd):
                data_crc = record.data_section_crc != 0
    except Exception as exc:  # the reader raises many types for damaged bytes
        raise ConfigError(f"{p}: damaged after {messages} messages ({type(exc).__name__}: {exc}); "
                          f"`slamcore recover {p} -o FIXED.mcap` rewrites what is readable") from None
    else:
        summary_crc = check_summary_crc(f, p)
    finally:
        f.close()
    has_digest = check_digest(meta, p)
    return {"path": str(p), "messages": messages, "chunks": chunks, "data_crc": data_crc,
            "summary_crc": summary_crc, "digest": has_digest}


FOOTER = struct.Struct("<BQQQI")  # opcode 0x02, record length 20, summary start, summary offset start, summary CRC


def check_summary_crc(f, p: Path) -> bool:
    """The summary section's CRC (the footer's; the mcap reader does not check it): the counts, time span and
    chunk index that `info` prints come from there, so a changed byte is one line (ConfigError), not a listing
    that is silently wrong. False when the file has none (written without it, or without a summary)."""
    size = os.fstat(f.fileno()).st_size
    footer = size - len(MAGIC) - FOOTER.size
    if footer <= len(MAGIC):
        return False
    f.seek(footer)
    op, length, start, _, crc = FOOTER.unpack(f.read(FOOTER.size))
    if op != 0x02 or length != FOOTER.size - 9 or crc == 0 or start == 0:
        return False
    if not len(MAGIC) <= start <= footer:
        raise ConfigError(f"{p}: damaged footer (its summary start {start} is outside the file); "
                          f"`slamcore recover {p} -o FIXED.mcap` rewrites what is readable")
    f.seek(start)
    left, calc = footer + FOOTER.size - 4 - start, 0  # up to the CRC field itself
    while left > 0:
        block = f.read(min(left, 1 << 20))
        if not block:
            break
        calc, left = zlib.crc32(block, calc), left - len(block)
    if calc != crc:
        raise ConfigError(f"{p}: its summary section is damaged (the footer's CRC does not match), so the counts "
                          f"and index read from it cannot be trusted; `slamcore recover {p} -o FIXED.mcap` "
                          "rewrites the messages as a whole log")
    return True


def recover(path: str | Path, output: str | Path) -> dict[str, Any]:
    """Copy every readable record of `path` (schemas, channels, messages, metadata, attachments up to the first
    damage) into a new, whole MCAP at `output` (`slamcore.outdir.write_output`: never over the log, through a link
    or over a file that is not a slamcore MCAP). Returns what was copied and what stopped the copy."""
    from slamcore.outdir import MCAP, output_file

    p, out = Path(path), Path(output)
    with open_input(p, "an MCAP log") as f:  # a file that is no MCAP at all has nothing to recover: one line
        if f.read(len(MAGIC)) != MAGIC:
            raise ConfigError(f"{p}: not an MCAP file (it does not start with the MCAP magic bytes), so there is "
                              "nothing to recover")
    with output_file(out, MCAP, [p]) as tmp:
        return _copy(p, out, tmp)


MAGIC = b"\x89MCAP0\r\n"


def _copy(p: Path, out: Path, tmp: Path) -> dict[str, Any]:
    from mcap.records import Attachment, Channel, Message, Metadata, Schema
    from mcap.writer import CompressionType, Writer

    from slamcore.outdir import open_new

    reader, f = _records(p)
    schemas: dict[int, int] = {0: 0}
    channels: dict[int, int] = {}
    counts = {"messages": 0, "metadata": 0, "attachments": 0}
    stopped = None
    try:
        with open_new(tmp) as dst:
            writer = Writer(dst, compression=CompressionType.LZ4, enable_data_crcs=True)
            writer.start(profile="", library="slamcore recover")
            try:
                for r in reader.records:
                    if isinstance(r, Schema) and r.id not in schemas:
                        schemas[r.id] = writer.register_schema(r.name, r.encoding, r.data)
                    elif isinstance(r, Channel) and r.id not in channels:
                        channels[r.id] = writer.register_channel(r.topic, r.message_encoding,
                                                                 schemas.get(r.schema_id, 0), dict(r.metadata))
                    elif isinstance(r, Message) and r.channel_id in channels:
                        writer.add_message(channels[r.channel_id], r.log_time, r.data, r.publish_time, r.sequence)
                        counts["messages"] += 1
                    elif isinstance(r, Metadata):
                        writer.add_metadata(r.name, dict(r.metadata))
                        counts["metadata"] += 1
                    elif isinstance(r, Attachment):
                        writer.add_attachment(r.create_time, r.log_time, r.name, r.media_type, r.data)
                        counts["attachments"] += 1
            except Exception as exc:  # the damage: everything before it is kept
                # a record the end of the file cut in two: too few bytes left to unpack, none left to read
                cut = isinstance(exc, struct.error) and f.tell() >= os.fstat(f.fileno()).st_size
                stopped = ("where the file is cut short" if type(exc).__name__ == "EndOfFile" or cut
                           else f"the damage: {type(exc).__name__}: {exc}".strip())
            writer.finish()
    finally:
        f.close()
    return {"path": str(p), "output": str(out), **counts, "stopped": stopped or "the end of the file"}


__all__ = ["check_digest", "check_summary_crc", "digest", "recover", "verify"]
