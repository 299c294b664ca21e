"""A cpu_mp worker: maps the shared fields and runs the reference's kernels on its shard of the particles (the
parent runs shard 0 itself, through the same `Shard`).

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
from slamcore_cpu_mp import shared

from slamcore import ParticleSet
from slamcore.reference import kernel
from slamcore.signals import ignore_stop_signals


class Shard:
    """One shard's side of the messages: the parent runs shard 0 through one of these while the workers run the
    others through theirs, so the parent's share overlaps the workers' messages."""

    def __init__(self, arrays: dict[str, np.ndarray] | None = None):
        self.cache: dict = {}
        self.arrays: dict[str, np.ndarray] = arrays or {}
        self.dims: dict[str, int] = {}
        self.spec, self.lo, self.hi = None, 0, 0

    def handle(self, msg: tuple):
        kind = msg[0]
        if kind == "setup":
            self.spec, self.lo, self.hi = msg[1:]
        elif kind == "layout":
            layout, self.dims = msg[1:]
            live = {s.block for s in layout.values()}
            self.arrays = {}
            for block in [b for b in self.cache if b not in live]:  # blocks of a run that has ended
                self.cache.pop(block).close()
            self.arrays = {name: shared.attach(s, self.cache) for name, s in layout.items()}
        elif kind == "run":
            return self.run(msg[1], msg[2])
        elif kind == "partials":
            lw = self.arrays["log_weight"][self.lo:self.hi]
            top = float(lw.max())
            e = np.exp(lw - top)
            return top, float(e.sum()), float((e * e).sum())
        elif kind == "gather":
            lo, hi = self.lo, self.hi
            anc = self.arrays["ancestor"][lo:hi]
            for name in msg[1]:
                self.arrays["~" + name][lo:hi] = self.arrays[name][anc]
        else:
            raise ValueError(f"unknown message {kind!r}")
        return None

    def run(self, block: str, inputs) -> dict:
        lo, hi, a = self.lo, self.hi, self.arrays
        M, K = self.dims["M"], inputs.K
        views = {n: v[lo:hi] for n, v in a.items() if not n.startswith("~") and n != "assoc"}
        views["assoc"] = a["assoc"][: M * K].reshape(M, K)[lo:hi]  # assoc: a flat block, read with this step's K
        st = ParticleSet.view(views, {**self.dims, "M": hi - lo, "K": K}, first=lo)
        return kernel(self.spec, block)(self.spec, st, inputs)

    def close(self) -> None:
        self.arrays = {}
        for shm in self.cache.values():
            shm.close()


def main(conn) -> None:
    """Serve one parent over `conn` until it says stop (the pool outlives single runs). Ctrl-C and a SIGTERM sent
    to the process group reach the workers too, and SIGHUP when the terminal closes; they ignore all three
    (`slamcore.signals.ignore_stop_signals`), and the parent, which decides how the run ends, stops them (SIGKILL if
    they do not stop). A worker whose parent is gone ends quietly."""
    ignore_stop_signals()
    shard = Shard()
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):  # the parent died
            break
        if msg[0] == "stop":
            break
        try:
            result = shard.handle(msg)
        except Exception as exc:  # sent back and raised in the parent, which names the worker
            conn.send(("error", exc))
            continue
        conn.send(("ok", result))
    shard.close()
