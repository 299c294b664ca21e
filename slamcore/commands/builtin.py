"""The built-in commands, registered through the `slamcore` entry-point group like a third party's. They are
registered in the order `slamcore --help` lists them."""

from slamcore.commands.bench import Bench
from slamcore.commands.conformance import Conformance
from slamcore.commands.eval import Eval
from slamcore.commands.export import Export
from slamcore.commands.import_ import Import
from slamcore.commands.info import Info
from slamcore.commands.plot import Plot
from slamcore.commands.plugins import Plugins
from slamcore.commands.recover import Recover
from slamcore.commands.replay import Replay
from slamcore.commands.run import Run
from slamcore.commands.smooth import Smooth
from slamcore.commands.sweep import Sweep
from slamcore.hookspecs import hookimpl

ORDER = (Run, Replay, Sweep, Info, Import, Export, Recover, Plot, Plugins, Eval, Conformance, Bench, Smooth)


@hookimpl
def register_commands(register):
    for cls in ORDER:
        register(cls)
