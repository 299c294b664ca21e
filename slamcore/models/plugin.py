"""The built-in models' plugin: registers diff_drive, unicycle, ackermann, range_bearing and camera through the
`register_models` hook, as a third party's package registers its own."""

from __future__ import annotations

from collections.abc import Callable

from slamcore.hookspecs import hookimpl
from slamcore.models.camera import Camera
from slamcore.models.motion import Ackermann, DiffDrive, Unicycle
from slamcore.models.range_bearing import RangeBearing


@hookimpl
def register_models(register: Callable[[type], None]) -> None:
    for cls in (DiffDrive, Unicycle, Ackermann, RangeBearing, Camera):
        register(cls)
