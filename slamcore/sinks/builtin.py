"""The built-in sinks, registered through the `slamcore` entry-point group like a third party's."""

from slamcore.hookspecs import hookimpl
from slamcore.sinks.files import FilesSink
from slamcore.sinks.grid import GridSink
from slamcore.sinks.mcap import LiveSink, McapSink
from slamcore.sinks.plot import PlotSink
from slamcore.sinks.progress import ProgressSink


@hookimpl
def register_sinks(register):
    for cls in (FilesSink, GridSink, McapSink, LiveSink, PlotSink, ProgressSink):
        register(cls)
