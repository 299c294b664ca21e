"""MCAP recording and playback: every run logs to MCAP with Foxglove's schemas, and every log replays.

`Modality` is the base class of a kind of raw sensor data a plugin logs and replays (hook `register_modalities`),
`LogChannels` what it writes through."""

from slamcore.record.modality import LogChannels, Modality

__all__ = ["LogChannels", "Modality"]
