"""`slamcore conformance`: check a backend block by block against the reference."""

from __future__ import annotations

import sys
from argparse import ArgumentParser, Namespace

from slamcore.commands.arguments import positive_float, positive_int
from slamcore.commands.base import Command, print_json
from slamcore.errors import EXIT_OK, EXIT_RUNTIME, ConfigError


class Conformance(Command):
    """`slamcore conformance`: check a backend block by block against the reference."""

    name = "conformance"
    help = "check a backend block by block against the reference"

    def add_arguments(self, parser: ArgumentParser) -> None:
        parser.add_argument("backend", help="backend name (`slamcore plugins` lists them)")
        parser.add_argument("--seed", type=int, default=0, help="seed of the random cases (0)")
        parser.add_argument("--rtol", type=positive_float, default=1e-4, help="largest relative error that passes")
        parser.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                            help="a backend option, as backends.options.NAME.KEY in a config (repeatable; value read "
                            "as YAML)")
        parser.add_argument("--mode", help="the backend's mode, as --option mode=MODE (opengl: compute, fragment)")
        parser.add_argument("--particles", type=positive_int, default=64, help="particles of the random cases (64)")
        parser.add_argument("--json", action="store_true", help="print the results as JSON")

    def run(self, args: Namespace) -> int:
        from slamcore.boundary import availability
        from slamcore.config import apply_override
        from slamcore.conformance import make_cases, run_suite
        from slamcore.plugins import get_registry

        reg = get_registry()
        cls = reg.backend(args.backend)
        avail = availability(cls)
        if not avail.ok:
            raise ConfigError(f"backend '{args.backend}' cannot run here: {avail.reason}")
        options: dict = {}
        for assignment in args.option + ([f"mode={args.mode}"] if args.mode else []):
            apply_override(options, assignment)
        cases = make_cases(args.seed, particles=args.particles)
        probe = cls(options)  # bad options stop here, with the backend's own one line
        probe.bind(cases[0].spec, cases[0].before.copy())
        probe.close()
        results = run_suite(cls, reg, rtol=args.rtol, options=options, cases=cases)
        failed = [r.block for r in results if not r.passed]
        if args.json:
            from dataclasses import asdict

            print_json({"backend": args.backend, "options": options, "rtol": args.rtol,
                        "passed": not failed, "blocks": [asdict(r) for r in results]})
        else:
            self.table(args.backend, options, args.rtol, results)
        if failed:  # the table (or the JSON) says where; the one error line says that it failed (exit 1)
            print(f"slamcore: error: backend '{args.backend}' differs from the reference in {', '.join(failed)} (the "
                  f"{'JSON' if args.json else 'table above'}); fix those blocks, or run them on another backend",
                  file=sys.stderr)
        return EXIT_RUNTIME if failed else EXIT_OK

    @staticmethod
    def table(backend: str, options: dict, rtol: float, results: list) -> None:
        """The suite's results a block a line, with its first failures and refusals."""
        shown = "".join(f", {k}={v!r}" for k, v in options.items())
        print(f"conformance of '{backend}'{shown} against the reference (numpy), relative tolerance {rtol:g}")
        print(f"{'block':<12}{'result':<8}{'max rel err':>14}  cases  refused")
        for r in results:
            verdict = "pass" if r.passed else ("refused" if r.refused and not r.cases else "FAIL")
            print(f"{r.block:<12}{verdict:<8}{r.max_rel_err:>14.3g}  {r.cases:>5}  {len(r.refused):>7}")
            for f in r.failures[:5]:
                print(f"    {f}")
            if r.refused:
                more = f" (and {len(r.refused) - 1} more)" if len(r.refused) > 1 else ""
                print(f"    refused {r.refused[0]}{more}")
