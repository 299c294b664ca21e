"""slamcore: FastSLAM 2.0 whose compute backends are plugins.

The public API that backends, sources and sensors build on.
"""

# first: Ctrl-C while the command imports the rest is one line and exit 130 (slamcore.signals.guard_imports)
from slamcore import signals as _signals  # noqa: F401

# isort: split
from slamcore import rng
from slamcore.backend import (
    KEPT_ROWS,
    Availability,
    Backend,
    BackendOptions,
    Deferred,
    FilterSpec,
    KeptStep,
    checked_map_drops,
    map_full_error,
    resolve,
)
from slamcore.blocks import BLOCK_NAMES, BLOCKS, PIPELINE, Block, StepInputs
from slamcore.errors import ConfigError, RunError, SlamcoreError, warn_once
from slamcore.hookspecs import hookimpl
from slamcore.pose_estimate import ParticleSummary, weighted_mean_pose
from slamcore.state import FIELDS, FREE, GATED, ID_STRIDE, IGNORED, NEW, PERSISTENT, SCHEMA, ParticleSet
from slamcore.version import __version__

__all__ = [
    "__version__",
    "BLOCKS", "BLOCK_NAMES", "FIELDS", "FREE", "GATED", "ID_STRIDE", "IGNORED", "NEW", "PERSISTENT", "PIPELINE",
    "SCHEMA", "Availability", "Backend", "BackendOptions", "Block", "ConfigError", "Deferred", "FilterSpec",
    "KEPT_ROWS", "KeptStep", "ParticleSet", "ParticleSummary", "RunError", "SlamcoreError", "StepInputs",
    "checked_map_drops", "hookimpl", "map_full_error", "resolve", "rng", "warn_once", "weighted_mean_pose",
]
