"""Registers the reference backend; loaded through the `slamcore` entry-point group like any plugin."""

from slamcore.hookspecs import hookimpl
from slamcore.reference.backend import NumpyBackend


@hookimpl
def register_backends(register):
    register(NumpyBackend)
