"""A cpu_mp worker: maps the shared fields and runs the reference's kernels on its shard of the particles.

Messages (tuples) from the parent, each answered with ("ok", result) or ("error", exception):
    ("setup", spec, lo, hi)          the run and this worker's shard (when a run starts)
    ("layout", {name: Spec}, dims)   the fields' current blocks (when a run starts, a resample swaps buffers, or
                                     the observations outgrow assoc's block: a flat block of M x capacity)
    ("run", block, inputs)           the reference kernel of `block` on particles lo .. hi - 1
    ("partials",)                    (max, sum exp(lw - max), sum exp(2 (lw - max))) of the shard's log weights
    ("gather", names)                dst[lo:hi] = src[ancestor[lo:hi]] for each name (src: the field, dst: "~" + name)
    ("stop",)
"""

from __future__ import annotations

import numpy as np

from plugins.cpu_mp import shared
from slamcore import ParticleSet
from slamcore.reference import kernel


def main(conn) -> None:
    """Serve one parent over `conn` until it says stop (the pool outlives single runs)."""
    cache: dict = {}
    arrays: dict[str, np.ndarray] = {}
    dims: dict[str, int] = {}
    spec, lo, hi = None, 0, 0
    while True:
        msg = conn.recv()
        kind = msg[0]
        if kind == "stop":
            break
        try:
            if kind == "setup":
                spec, lo, hi = msg[1:]
                result = None
            elif kind == "layout":
                layout, dims = msg[1:]
                live = {s.block for s in layout.values()}
                arrays = {}
                for block in [b for b in cache if b not in live]:  # blocks of a run that has ended
                    cache.pop(block).close()
                arrays = {name: shared.attach(s, cache) for name, s in layout.items()}
                result = None
            elif kind == "run":
                block, inputs = msg[1], msg[2]
                M, K = dims["M"], inputs.K
                views = {n: a[lo:hi] for n, a in arrays.items() if not n.startswith("~") and n != "assoc"}
                views["assoc"] = arrays["assoc"][: M * K].reshape(M, K)[lo:hi]
                st = ParticleSet.view(views, {**dims, "M": hi - lo, "K": K}, first=lo)
                result = kernel(spec, block)(spec, st, inputs)
            elif kind == "partials":
                lw = arrays["log_weight"][lo:hi]
                top = float(lw.max())
                e = np.exp(lw - top)
                result = (top, float(e.sum()), float((e * e).sum()))
            elif kind == "gather":
                anc = arrays["ancestor"][lo:hi]
                for name in msg[1]:
                    arrays["~" + name][lo:hi] = arrays[name][anc]
                result = None
            else:
                raise ValueError(f"unknown message {kind!r}")
        except Exception as exc:  # sent back and raised in the parent, which names the worker
            conn.send(("error", exc))
            continue
        conn.send(("ok", result))
    for shm in cache.values():
        shm.close()
