"""Write variants of a config as config files, so that one `slamcore sweep` runs them all in one pool of jobs.

    python benchmarks/variants.py configs/victoria_park.yaml runs/variants \
        --variant vp-best-first filter.association.order=best_first \
        --variant vp-calib 'motion.scale=[0.9962,1.0586]' motion.steering_offset=0.0046
    slamcore sweep runs/variants/*.yaml --seeds 11-20 --jobs 15 --out runs/sweep

Each `--variant NAME KEY=VALUE...` writes OUTDIR/NAME.yaml: the base config with those keys set (dotted keys, values
read as YAML, as `slamcore run --set` reads them). The sweep's groups are then the variants' names. A variant with
no keys is the base config itself, under its own name.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import yaml


def with_keys(config: dict, pairs: list[str]) -> dict:
    """The config with each `dotted.key=value` set (value as YAML), nested mappings created as needed."""
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep:
            raise SystemExit(f"variants: {pair!r} is not KEY=VALUE")
        *parents, leaf = key.split(".")
        node = config
        for name in parents:
            node = node.setdefault(name, {})
        node[leaf] = yaml.safe_load(value)
    return config


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("base", type=Path)
    ap.add_argument("outdir", type=Path)
    ap.add_argument("--variant", nargs="+", action="append", metavar=("NAME", "KEY=VALUE"), required=True)
    args = ap.parse_args(argv)
    args.outdir.mkdir(parents=True, exist_ok=True)
    for name, *pairs in args.variant:
        config = with_keys(yaml.safe_load(args.base.read_text()), pairs)
        (args.outdir / f"{name}.yaml").write_text(f"# {args.base} with {' '.join(pairs) or 'nothing changed'}\n"
                                                  + yaml.safe_dump(config, sort_keys=False))
        print(args.outdir / f"{name}.yaml")


if __name__ == "__main__":
    main()
