"""`slamcore plugins`: list plugins, their backends and whether they can run here (and what else each
registers: sources, sensors, extractors, sinks, models, modalities, commands)."""

from __future__ import annotations

from argparse import ArgumentParser, Namespace

from slamcore.commands.base import Command, print_json
from slamcore.errors import EXIT_OK

SLOW_IMPORT_S = 0.5  # `slamcore plugins` names a plugin whose import takes longer


class Plugins(Command):
    """`slamcore plugins`: list plugins, their backends and whether they can run here."""

    name = "plugins"
    help = "list plugins, their backends and whether they can run here"

    def add_arguments(self, parser: ArgumentParser) -> None:
        parser.add_argument("--json", action="store_true", help="print it all as JSON")

    def run(self, args: Namespace) -> int:
        from slamcore.blocks import BLOCK_NAMES
        from slamcore.boundary import availability
        from slamcore.plugins import get_registry

        reg = get_registry()
        if args.json:
            out = []
            for p in reg.plugins:
                avail = {b: availability(reg.backends[b]) for b in p.backends}
                out.append({"plugin": p.name, "module": p.value, "distribution": p.distribution, "loaded": p.loaded,
                            "reason": p.reason, "builtin": p.builtin, "import_s": round(p.import_s, 4), "backends": [
                                {"name": b, "blocks": sorted(reg.backends[b].blocks), "available": avail[b].ok,
                                 "reason": avail[b].reason, "options": list(reg.backends[b].Options.model_fields)}
                                for b in p.backends],
                            "sources": p.sources, "sensors": p.sensors, "extractors": p.extractors, "sinks": p.sinks,
                            "sink_options": {n: list(reg.sinks[n].Options.model_fields) for n in p.sinks},
                            "models": p.models, "modalities": p.modalities, "commands": p.commands})
            print_json(out)
            return EXIT_OK
        for p in reg.plugins:
            origin = "built-in" if p.builtin else (p.distribution or "third-party")
            state = "loaded" if p.loaded else f"not loaded: {p.reason}"
            slow = (f"; slow: its import takes {p.import_s:.2f} s, which every slamcore command pays"
                    if p.import_s >= SLOW_IMPORT_S else "")
            print(f"{p.name} ({p.value}, {origin}): {state}{slow}")
            for b in p.backends:
                cls = reg.backends[b]
                avail = availability(cls)
                order = [blk for blk in BLOCK_NAMES if blk in cls.blocks]
                where = "available" if avail.ok else "unavailable"
                options = f"; options: {', '.join(cls.Options.model_fields)}" if cls.Options.model_fields else ""
                print(f"  backend {b}: blocks {', '.join(order)}; {where}: {avail.reason}{options}")
            for what, names in (("source", p.sources), ("sensor", p.sensors), ("extractor", p.extractors),
                                ("sink", p.sinks), ("model", p.models), ("modality", p.modalities),
                                ("command", p.commands)):
                for s in names:
                    keys = list(reg.sinks[s].Options.model_fields) if what == "sink" else []
                    print(f"  {what} {s}" + (f"; options (output.sinks.{s}): {', '.join(keys)}" if keys else ""))
        if not reg.plugins:
            print("no plugins found: is slamcore installed (pip install -e .)?")
        return EXIT_OK
