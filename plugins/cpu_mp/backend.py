"""The `cpu_mp` backend: the particle set split into contiguous shards, one per worker process, each running the
reference's vectorized float64 kernels (slamcore.reference) on its shard of fields that live in shared memory, so
no particle state is pickled per step: a block sends the step's inputs and gets back a few numbers.

FB5 follows the paper's section 3.6.1: each worker reduces its shard's log weights to (max, sum exp, sum exp^2),
the parent combines them into the normaliser and N_eff, draws the ancestors with the reference's generator and
scheme, and the workers gather their rows from anywhere in the set into the second copy of each field (the copies
then swap). Random numbers are the reference's, by global particle index (`ParticleSet.first`), so a run matches
numpy's to float64 rounding for any number of workers.

Options (`backends.options.cpu_mp`): see `CpuMpOptions`.
"""

from __future__ import annotations

import contextlib
import os
import sys
import weakref
from typing import Any

import numpy as np
from pydantic import Field
from slamcore_cpu_mp import shared, worker

from slamcore import (
    BLOCK_NAMES,
    FIELDS,
    PERSISTENT,
    SCHEMA,
    Availability,
    Backend,
    BackendOptions,
    FilterSpec,
    ParticleSet,
    RunError,
    StepInputs,
    hookimpl,
    rng,
    warn_once,
    weighted_mean_pose,
)
from slamcore.reference import ancestors
from slamcore.reference.associate import refusal
from slamcore.signals import RunningClock, worker_context

SUMMED = {"FB3": "removed", "FB4": "map_drops"}  # block outputs that add up over the shards
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class CpuMpOptions(BackendOptions):
    workers: int | None = Field(None, ge=1, strict=True, description="worker processes (default: the cores this "
                                "process may use; never more than the particles, nor than the usable cores unless "
                                "force_workers)")
    force_workers: bool = Field(False, description="start `workers` processes even beyond the usable cores")
    stall_s: float = Field(30.0, gt=0, le=1e6, description="a worker that has not answered a block for this long, "
                           "and for STALL_FACTOR times the longest the same block has taken this run, has stalled: "
                           "the run stops with one line, as for a worker that died [s]")


STALL_FACTOR = 50  # a block this many times slower than its slowest so far has stalled (a stopped or hung worker)


def usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


class Pool:
    """Worker processes, started once and kept for the process's later runs (a spawned interpreter takes a
    second to start); each run sends them its spec and shards with its first message."""

    def __init__(self, n: int):
        ctx = worker_context()  # spawn, its resource tracker safe from a SIGHUP to the group (slamcore.signals)
        self.procs, self.conns = [], []
        main = sys.modules.get("__main__")
        path = getattr(main, "__file__", None)
        hide = path is not None and not os.path.isfile(path)  # `python - < script`: spawn would rerun "<stdin>"
        saved = {k: os.environ.get(k) for k in THREAD_VARS}
        os.environ.update({k: "1" for k in THREAD_VARS})  # one thread a worker: the workers are the parallelism
        if hide:
            del main.__file__
        try:
            for i in range(n):
                parent, child = ctx.Pipe()
                p = ctx.Process(target=worker.main, args=(child,), name=f"slamcore-cpu_mp-{i}", daemon=True)
                p.start()
                child.close()
                self.procs.append(p)
                self.conns.append(parent)
        finally:
            if hide:
                main.__file__ = path
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        self.owner: int | None = None  # id of the backend whose layout the workers hold
        self._finalizer = weakref.finalize(self, _stop, self.procs, self.conns)

    def alive(self) -> bool:
        return all(p.is_alive() for p in self.procs)

    def stop(self) -> None:
        self._finalizer()


def _stop(procs: list, conns: list) -> None:
    for c in conns:
        with contextlib.suppress(OSError, ValueError):
            c.send(("stop",))
    for p in procs:
        p.join(timeout=2)
        if p.is_alive():
            p.kill()  # SIGKILL: a stopped (SIGSTOP) or hung worker ignores SIGTERM until it runs again
            p.join(timeout=2)
    for c in conns:
        c.close()


_POOLS: dict[int, Pool] = {}


def pool(n: int) -> Pool:
    """The process's pool of n worker processes, started on first use (again if one of them has died)."""
    p = _POOLS.get(n)
    if p is None or not p.alive():
        if p is not None:
            p.stop()
        p = _POOLS[n] = Pool(n)
    return p


def _unlink(blocks: list) -> None:
    for shm in blocks:
        shm.close()
        with contextlib.suppress(FileNotFoundError):
            shm.unlink()


class CpuMpBackend(Backend):
    """Every block on shards of the particles in worker processes, float64, fields in shared memory."""

    name = "cpu_mp"
    speedup_baseline = True  # the paper's quad-core baseline
    blocks = frozenset(BLOCK_NAMES)
    description = "the reference's kernels on particle shards in worker processes over shared memory"
    Options = CpuMpOptions

    @classmethod
    def availability(cls) -> Availability:
        return Availability(True, f"{usable_cores()} usable cores")

    def refuses(self, block: str, spec: FilterSpec) -> str | None:
        return refusal(block, spec)

    def bind(self, spec: FilterSpec, state: ParticleSet) -> None:
        super().bind(spec, state)
        self.close()
        n = self.options.workers or usable_cores()
        if not self.options.force_workers and n > usable_cores():  # more processes than cores only slow it down
            warn_once(f"backends.options.cpu_mp.workers: {n} asked, {usable_cores()} usable cores here: running "
                      f"{usable_cores()} (force_workers: true to start {n})")
            n = usable_cores()
        self.M = spec.particles
        n = min(n, self.M)
        self.bounds = np.linspace(0, self.M, n + 1).astype(int)
        self.dims = dict(state.dims)
        self.blocks_shm: list = []
        self.arr: dict[str, np.ndarray] = {}
        self.specs: dict[str, shared.Spec] = {}
        for f in SCHEMA:
            if f.lifetime == "persistent" or f.name == "ancestor":
                self._allocate(f.name, f.resolve(self.dims))
            if f.lifetime == "persistent" and f.name != "log_weight":
                self._allocate("~" + f.name, f.resolve(self.dims))  # FB5 gathers into it, then they swap
        self.k_cap = 0
        self._assoc(0)
        self.slowest: dict[str, float] = {}  # the longest each kind of call has taken this run [s]
        self.pool = pool(n - 1)  # shard 0 runs in this process
        self.pool.owner = None
        self.local = worker.Shard()
        self._finalizer = weakref.finalize(self, _unlink, self.blocks_shm)

    def _allocate(self, name: str, shape: tuple[int, ...]) -> None:
        f = FIELDS[name.lstrip("~")]
        shm, a, s = shared.create(shape, f.numpy_dtype())
        self.blocks_shm.append(shm)
        self.arr[name], self.specs[name] = a, s
        self.layout_sent = False

    def _assoc(self, K: int) -> None:
        """The step field assoc (M, K): the first M K entries of a flat block, which grows by doubling (the
        workers see the same entries from K, which comes with every block's inputs)."""
        if self.k_cap < K or self.k_cap == 0:
            self.k_cap = max(K, 2 * self.k_cap, 8)
            shm, a, s = shared.create((self.M * self.k_cap,), FIELDS["assoc"].numpy_dtype())
            self.blocks_shm.append(shm)
            self.assoc_block = a
            self.specs["assoc"] = s
            self.layout_sent = False
        self.dims["K"] = K
        self.arr["assoc"] = self.assoc_block[: self.M * K].reshape(self.M, K)

    # --- talking to the workers -------------------------------------------------------------------------------
    def _call(self, msg: tuple, what: str) -> list[Any]:
        """Run `msg` on every shard and return the results in shard order: shard 0 in this process, the others
        in the workers (sent the layout first when it changed). Every reply is read before an error is raised,
        so the pool stays in step; a worker that died stops the run with its reason."""
        pool = self.pool
        setup = pool.owner != id(self)
        layout = setup or not self.layout_sent
        pool.owner, self.layout_sent = id(self), True
        for i, c in enumerate(pool.conns):
            try:
                if setup:
                    c.send(("setup", self.spec, int(self.bounds[i + 1]), int(self.bounds[i + 2])))
                if layout:
                    c.send(("layout", self.specs, {k: v for k, v in self.dims.items() if k != "K"}))
                c.send(msg)
            except (OSError, ValueError):
                self._died(i, what)
        if layout:  # shard 0 reads the parent's own mapping of the same blocks
            self.local.arrays = {**{n: a for n, a in self.arr.items() if n != "assoc"}, "assoc": self.assoc_block}
            self.local.spec, self.local.lo, self.local.hi = self.spec, int(self.bounds[0]), int(self.bounds[1])
            self.local.dims = {k: v for k, v in self.dims.items() if k != "K"}
        errors, results = [], []
        clock = RunningClock()
        try:
            results.append(self.local.handle(msg))
        except Exception as exc:
            errors.append(exc)
        clock.lap()
        limit = max(self.options.stall_s, STALL_FACTOR * self.slowest.get(what, 0.0))
        try:
            for i, c in enumerate(pool.conns):
                for _ in range(1 + setup + layout):
                    ready = clock.wait([c, pool.procs[i].sentinel], limit)
                    if not ready:
                        self._stalled(i, what, limit)
                    if c not in ready:
                        self._died(i, what)
                    try:
                        status, value = c.recv()
                    except (EOFError, OSError):
                        self._died(i, what)
                    if status == "error":
                        errors.append(value)
                results.append(value)
        except BaseException:  # a second Ctrl-C or a failure mid-reply: the pool is out of step, start a new one
            pool.stop()
            raise
        self.slowest[what] = max(self.slowest.get(what, 0.0), clock.elapsed)
        if errors:
            raise errors[0]
        return results

    def _stalled(self, i: int, what: str, limit: float) -> None:
        p = self.pool.procs[i]
        slowest = self.slowest.get(what)
        so_far = f"; its slowest so far took {slowest:.3g} s" if slowest else ""
        raise RunError(f"cpu_mp: worker {i + 1} (pid {p.pid}) has not answered {what} for {limit:.3g} s{so_far}: "
                       "it has stalled (stopped, swapping, or stuck), and the run stops here, with what was logged "
                       "kept. backends.options.cpu_mp.stall_s sets how long to wait")

    def _died(self, i: int, what: str) -> None:
        p = self.pool.procs[i]
        p.join(timeout=1)
        self.pool.stop()  # the next run starts a new pool
        raise RunError(f"cpu_mp: worker {i + 1} (pid {p.pid}) died during {what} (exit code {p.exitcode}); the "
                       "run stops here, with what was logged kept. Run again, or with fewer "
                       "backends.options.cpu_mp.workers if the machine ran out of memory")

    # --- fields -------------------------------------------------------------------------------------------------
    def begin_step(self, inputs: StepInputs) -> None:
        self._assoc(inputs.K)
        self.arr["assoc"].fill(-2)

    def upload(self, name: str, array: np.ndarray) -> None:
        np.copyto(self.arr[name], array)

    def download(self, name: str) -> np.ndarray:
        return self.arr[name].copy()

    def download_particle(self, name: str, m: int) -> np.ndarray:
        return self.arr[name][m].copy()

    def mean_pose(self) -> np.ndarray:
        """The weighted mean pose, from the shared arrays (nothing is copied)."""
        return weighted_mean_pose(self.arr["pose"], self.arr["log_weight"])

    # --- blocks -----------------------------------------------------------------------------------------------
    def compute(self, block: str, inputs: StepInputs) -> dict[str, Any]:
        if block == "FB5":
            return self._resample(inputs)
        outs = self._call(("run", block, inputs), block)
        out = dict(outs[0])
        if block in SUMMED:
            out[SUMMED[block]] = int(sum(o[SUMMED[block]] for o in outs))
        return out

    def _resample(self, inp: StepInputs) -> dict[str, Any]:
        M, spec = self.M, self.spec
        parts = np.array(self._call(("partials",), "FB5"))  # (workers, 3): max, sum exp, sum exp^2
        top = parts[:, 0].max()
        scale = np.exp(parts[:, 0] - top)
        s, q = float(parts[:, 1] @ scale), float(parts[:, 2] @ (scale * scale))
        lw = self.arr["log_weight"]
        lw -= top + np.log(s)
        neff = s * s / q
        if neff >= spec.resampling_threshold * M:
            self.arr["ancestor"][:] = np.arange(M)
            return {"neff": neff, "resampled": False}
        if spec.resampling == "systematic":
            u = rng.uniforms(spec.seed, inp.step, "FB5", np.zeros(1, np.uint32))[:, 0]
        else:
            u = rng.uniforms(spec.seed, inp.step, "FB5", np.arange(M, dtype=np.uint32))[:, 0]
        self.arr["ancestor"][:] = ancestors(spec.resampling, np.exp(lw), u)
        names = [n for n in PERSISTENT if n != "log_weight"]
        self._call(("gather", names), "FB5")
        for n in names:
            self.arr[n], self.arr["~" + n] = self.arr["~" + n], self.arr[n]
            self.specs[n], self.specs["~" + n] = self.specs["~" + n], self.specs[n]
        self.layout_sent = False
        lw[:] = -np.log(M)
        return {"neff": neff, "resampled": True}

    def close(self) -> None:
        """Release the shared memory; the fields stay readable (copied to private memory) for what the run does
        after its last step (its plot and map outputs)."""
        finalizer = getattr(self, "_finalizer", None)
        if finalizer is not None:
            self.arr = {n: np.array(a) for n, a in self.arr.items() if not n.startswith("~")}
            self.local.arrays = {}
            finalizer()
            self._finalizer = None


@hookimpl
def register_backends(register):
    register(CpuMpBackend)
