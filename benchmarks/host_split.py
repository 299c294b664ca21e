"""Where the host's time a step goes (issue 31 item 1): a session's steps on a device backend, pipelined
(`backends.sync: step`), with a timer around each layer of the step, so that the share of each can be read:
the session's step, its parts (the inputs, FB1, the other blocks and the finish, the estimate, the health check),
the scheduler's per-block calls and, inside them, the backend's own Python and its kernel launches.

    python benchmarks/host_split.py [--backend opencl] [--particles 16,4096] [--steps 300] [--json FILE]

The bench's simulator world (`slamcore.bench`'s base config, no sinks); the first 20 steps are left out (kernel
builds, first uploads). Timers nest (a layer's time includes the layers inside it) and cost about a microsecond
each. Prints a table of microseconds a step and saves the records.
"""

from __future__ import annotations

import argparse
import collections
import time

from slamcore.bench import bench_config, print_table
from slamcore.health import Health
from slamcore.plugins import get_registry
from slamcore.scheduler import Scheduler
from slamcore.session import Session

WARMUP = 20
LAYERS = [(Session, "step"), (Session, "inputs"), (Scheduler, "step"), (Scheduler, "predict"), (Scheduler, "update"),
          (Scheduler, "run_block"), (Session, "estimate"), (Health, "check"), (Scheduler, "fetch_particle")]
BACKEND_LAYERS = ["compute_step", "compute", "finish", "begin_step", "take_device_seconds", "_enqueue"]


def timed_layers(backend_cls: type, acc: dict[str, float]) -> list[tuple[type, str, object]]:
    """Wrap each layer's method with a timer adding to `acc`; returns what to restore."""
    saved = []
    for cls, name in [*((c, n) for c, n in LAYERS if hasattr(c, n)),
                      *((backend_cls, n) for n in BACKEND_LAYERS if hasattr(backend_cls, n))]:
        f = getattr(cls, name)
        key = f"{'backend' if cls is backend_cls else cls.__name__}.{name}"

        def timer(*a, _f=f, _key=key, **k):
            t0 = time.perf_counter()
            try:
                return _f(*a, **k)
            finally:
                acc[_key] += time.perf_counter() - t0

        saved.append((cls, name, f))
        setattr(cls, name, timer)
    return saved


def split(backend: str, particles: int, steps: int) -> dict[str, float]:
    registry = get_registry()
    acc: dict[str, float] = collections.defaultdict(float)
    saved = timed_layers(registry.backend(backend), acc)
    try:
        session = Session(bench_config({}, backend, particles, steps + WARMUP, registry, "step"), registry)
        n = 0
        try:
            for k, raw in session.steps():
                if k == WARMUP:
                    acc.clear()
                    n = 0
                session.step(k, raw)
                n += 1
        finally:
            session.close()
    finally:
        for cls, name, f in saved:
            setattr(cls, name, f)
    return {key: 1e6 * v / max(n, 1) for key, v in acc.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", default="opencl")
    ap.add_argument("--particles", default="16,4096")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--json")
    args = ap.parse_args()
    sizes = [int(m) for m in args.particles.split(",")]
    cols = {m: split(args.backend, m, args.steps) for m in sizes}
    keys = sorted({k for c in cols.values() for k in c}, key=lambda k: -max(c.get(k, 0) for c in cols.values()))
    lines = [f"The host's time a step, {args.backend}, backends.sync: step, {args.steps} steps (us a step)",
             f"{'layer':30}" + "".join(f"{m:>12}" for m in sizes)]
    lines += [f"{k:30}" + "".join(f"{cols[m].get(k, 0):>12.1f}" for m in sizes) for k in keys]
    lines.append("rows nest: a layer's time includes the layers called inside it (Session.step holds them all)")
    print_table(lines, args.json, backend=args.backend, steps=args.steps,
                us_per_step={str(m): c for m, c in cols.items()})


if __name__ == "__main__":
    main()
