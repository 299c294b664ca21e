"""MCAP recording and playback: every run logs to MCAP with Foxglove's schemas, and every log replays."""
