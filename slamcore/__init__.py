"""slamcore: FastSLAM 2.0 whose compute backends are plugins.

The public API that backends, sources and sensors build on.
"""

from slamcore import rng
from slamcore.backend import (
    Availability,
    Backend,
    BackendOptions,
    Deferred,
    FilterSpec,
    checked_map_drops,
    first_ids,
    from_particle_fastest,
    map_full_error,
    model_constants,
    observation_arrays,
    reading_terms,
    resolve,
    to_particle_fastest,
)
from slamcore.blocks import BLOCK_NAMES, BLOCKS, PIPELINE, Block, StepInputs
from slamcore.errors import ConfigError, RunError, SlamcoreError
from slamcore.hookspecs import hookimpl
from slamcore.scheduler import weighted_mean_pose
from slamcore.state import FIELDS, FREE, IGNORED, NEW, PERSISTENT, SCHEMA, ParticleSet

__version__ = "0.1.0"

__all__ = [
    "BLOCKS", "BLOCK_NAMES", "FIELDS", "FREE", "IGNORED", "NEW", "PERSISTENT", "PIPELINE", "SCHEMA",
    "Availability", "Backend", "BackendOptions", "Block", "ConfigError", "Deferred", "FilterSpec", "ParticleSet",
    "RunError", "SlamcoreError", "StepInputs", "checked_map_drops", "first_ids", "from_particle_fastest", "hookimpl",
    "map_full_error", "model_constants",
    "observation_arrays", "reading_terms", "resolve", "rng", "to_particle_fastest", "weighted_mean_pose",
]
