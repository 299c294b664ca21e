"""MCAP recording and playback: every run logs to MCAP with Foxglove's schemas, and every log replays.

`Modality` is the base class of a kind of raw sensor data a plugin logs and replays (hook `register_modalities`)."""

from slamcore.record.modality import Modality

__all__ = ["Modality"]
