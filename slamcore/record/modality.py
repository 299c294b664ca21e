"""A kind of raw sensor data (a modality): how it is logged to MCAP and read back for replay.

A plugin registers its `Modality` subclasses with the hook `register_modalities`; the recorder, the importer and
the reader loop over the registered ones and name none (the camera's images and the laser's scans come from the
camera and laser plugins this way). A step's raw data of the modality is `Step.raw[cls.key]`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, ClassVar

if TYPE_CHECKING:
    from slamcore.plugins import Registry


class LogChannels:
    """What a modality and a sensor write their own channels through: `put(topic, t, message)` with a message's
    bytes (a Foxglove message's, `slamcore.record.foxglove`; or JSON) on a topic they declared in
    `Modality.channels` or `Sensor.channels`. The recorder makes one per log.

    A static message (a mount on /tf) is sent again every `statics_every_s` of log time, as `due` says, since a
    viewer that seeks keeps only the transforms near the time it lands on."""

    def __init__(self, put: Callable[[str, float, bytes], None], statics_every_s: float = 1.0):
        self._put = put
        self.statics_every_s = statics_every_s
        self._sent: dict[str, float] = {}

    def put(self, topic: str, t: float, data: bytes) -> None:
        self._put(topic, t, data)

    def due(self, key: str, t: float) -> bool:
        """Whether the static message `key` is to be sent at log time t (the first time, and `statics_every_s`
        after it was last); True marks it sent at t."""
        if t - self._sent.get(key, float("-inf")) < self.statics_every_s:
            return False
        self._sent[key] = t
        return True


class Modality:
    """Base class of a modality: its key, its log channels and their schemas, `encode` and `decode`.

    Its data comes in one of two shapes, which say how the reader gathers a step's data back:
    - one message per step at the step's time (the camera's image): `step_field` names the boolean field of
      `/observations` that says whether the step has one, and `decode` of that message is the step's data;
    - any number of messages up to the step's time (the laser's scans, each at its own time): `step_field` is
      empty, and the step's data is `gather` of the `decode`s of the messages since the previous step (by default
      their list; no key in `Step.raw` when there are none). A plugin's modality is best of this shape: a step
      field is a key of every run's /observations.

    The recorder builds one instance per log (`cls(measurement)`, the run's measurement model: what the camera's
    calibration is written from) and calls `encode` each step the step has data of `key`; the reader builds one
    with no measurement and calls `decode`."""

    #: the key of its data in `Step.raw` (the camera's "camera", the laser's "laser")
    key: ClassVar[str] = ""
    #: the channel `decode` reads back: the raw data itself
    topic: ClassVar[str] = ""
    #: every channel `encode` writes (`topic` among them): topic -> schema name, a Foxglove message of
    #: foxglove_schemas_protobuf ("LaserScan", "CompressedImage") or a name in `schemas`
    channels: ClassVar[dict[str, str]] = {}
    #: the JSON schemas (by name) of its channels that are not Foxglove's: written as `json` messages
    schemas: ClassVar[dict[str, dict[str, Any]]] = {}
    #: one message per step: the boolean field of /observations that says a step has it; empty: any number
    step_field: ClassVar[str] = ""
    #: one message in words ("a camera image"): the step field's description and the reader's errors say it
    description: ClassVar[str] = ""

    def __init__(self, measurement: Any = None):
        self.measurement = measurement

    def encode(self, log: LogChannels, t: float, data: Any) -> None:
        """Write the step's data (at step time `t`) on the modality's `channels` through
        `log.put(topic, t, message_bytes)`."""
        raise NotImplementedError

    def decode(self, data: bytes) -> Any:
        """One message of `topic` back as the data it was written from, exactly (replay is byte for byte)."""
        raise NotImplementedError

    def gather(self, items: list[Any]) -> Any:
        """A step's data from the decoded messages since the previous step (a modality without `step_field`):
        by default their list, as the laser's scans are."""
        return items


def modalities(registry: Registry | None = None) -> list[type[Modality]]:
    """The registered modalities, in registration order (the built-in plugins first): the order the recorder
    writes a step's data in."""
    if registry is None:
        from slamcore.plugins import get_registry

        registry = get_registry()
    return list(registry.modalities.values())
