"""Data sources: anything that yields the time steps of a run.

A source is a plugin (hook `register_sources`); `source.kind` in the config picks it, and its `Options` model
validates the rest of the `source` section.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict

if TYPE_CHECKING:
    from slamcore.config import RunConfig


@dataclass
class Step:
    """One time step: control readings since the previous step, observations, and ground truth if known."""

    t: float
    controls: np.ndarray  # (n, 3)
    z: np.ndarray  # (K, 2)
    ids: np.ndarray | None = None  # (K,)
    truth: np.ndarray | None = None  # (3,)


class SourceOptions(BaseModel):
    """Base of a source's options (the `source` section without `kind`)."""

    model_config = ConfigDict(extra="forbid")


class Source:
    """Base class of sources."""

    kind: ClassVar[str] = ""
    Options: ClassVar[type[SourceOptions]] = SourceOptions

    def __init__(self, options: SourceOptions, config: RunConfig):
        self.options = options
        self.config = config

    def initial_pose(self) -> np.ndarray:
        """The pose the filter starts from (the first ground-truth pose when there is one)."""
        return np.zeros(3)

    def landmarks(self) -> np.ndarray | None:
        """True landmark positions (N, 2), when known."""
        return None

    def landmark_ids(self) -> np.ndarray | None:
        """The ids of `landmarks()` as the observations carry them (default: their index)."""
        lm = self.landmarks()
        return None if lm is None else np.arange(len(lm))

    def steps(self) -> Iterator[Step]:
        raise NotImplementedError
