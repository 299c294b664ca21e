"""Mixing backends per block: results are unchanged and exactly the fields a block reads are moved."""

import numpy as np

from slamcore import Availability, Backend, ParticleSet
from slamcore.blocks import BLOCKS
from slamcore.config import load_config
from slamcore.plugins import Registry, get_registry
from slamcore.reference.backend import KERNELS
from slamcore.run import run
from slamcore.state import FIELDS


class DeviceNumpy(Backend):
    """The reference kernels on a private copy of the state, as a GPU backend keeps device copies."""

    name = "device"
    blocks = frozenset(KERNELS)

    @classmethod
    def availability(cls):
        return Availability(True, "test")

    def bind(self, spec, state):
        super().bind(spec, state)
        self.dev = state.copy()

    def begin_step(self, inputs):
        self.dev.begin_step(inputs.K)

    def upload(self, name, array):
        self.dev[name] = array

    def download(self, name):
        return self.dev[name]

    def compute(self, block, inputs):
        return KERNELS[block](self.spec, self.dev, inputs)


class Unavailable(DeviceNumpy):
    name = "nogpu"

    @classmethod
    def availability(cls):
        return Availability(False, "no OpenCL platform found (install an ICD)")


def registry_with_test_backends() -> Registry:
    base = get_registry()
    reg = Registry(base.pm)
    reg.sources = dict(base.sources)
    reg.backends = {**base.backends, "device": DeviceNumpy, "nogpu": Unavailable}
    return reg


OVERRIDES = ["source.steps=60", "filter.particles=20", "output.sinks.plot=false"]


def test_each_block_on_another_backend_changes_nothing():
    reg = registry_with_test_backends()
    ref = run(load_config("configs/sim.yaml", OVERRIDES), progress=False, registry=reg)
    for block in BLOCKS:
        for assignment in ([f"backends.{block}=device"], ["backends.default=device", f"backends.{block}=numpy"]):
            res = run(load_config("configs/sim.yaml", OVERRIDES + assignment), progress=False, registry=reg)
            assert np.array_equal(res.estimate, ref.estimate), assignment


def test_exactly_the_fields_a_block_reads_are_moved():
    reg = registry_with_test_backends()
    res = run(load_config("configs/sim.yaml", OVERRIDES + ["backends.FB3=device"]), progress=False, registry=reg)
    stats = res.stats
    M = res.summary.particles
    st = ParticleSet(M, load_config("configs/sim.yaml").filter.map_capacity)
    nbytes = {name: st.nbytes(name) for name in FIELDS if FIELDS[name].lifetime == "persistent"}
    # FB5 wrote every field on the host, so before FB3 all it reads goes up (assoc depends on the step's K)
    up = sum(nbytes[f] for f in BLOCKS["FB3"].reads if f != "assoc")
    for k, moved in enumerate(stats["FB3"].transfer_bytes):
        K = (moved - up) // (4 * st.M)
        assert moved == up + 4 * st.M * K, k
    # FB4 on the host needs back the five landmark fields FB3 wrote; FB5 then needs back log_weight
    down = sum(nbytes[f] for f in ("lm_mean", "lm_cov", "lm_id", "lm_exist", "lm_count"))
    assert set(stats["FB4"].transfer_bytes) == {down}
    assert set(stats["FB5"].transfer_bytes) == {nbytes["log_weight"]}
    assert set(stats["FB1"].transfer_bytes) == {0} and set(stats["FB2"].transfer_bytes) == {0}
    assert res.summary.transfer_bytes == sum(sum(s.transfer_bytes) for s in stats.values())


def test_an_unavailable_backend_is_refused_with_its_reason():
    import pytest

    from slamcore.errors import ConfigError

    reg = registry_with_test_backends()
    with pytest.raises(ConfigError, match="backends.FB2: backend 'nogpu' cannot run here: no OpenCL platform"):
        run(load_config("configs/sim.yaml", OVERRIDES + ["backends.FB2=nogpu"]), progress=False, registry=reg)


def test_observations_without_ids_under_known_association_stop_before_any_backend_runs():
    import pytest

    from slamcore.backend import FilterSpec
    from slamcore.blocks import StepInputs
    from slamcore.errors import RunError
    from slamcore.models import DiffDrive, RangeBearing
    from slamcore.scheduler import Scheduler

    spec = FilterSpec(particles=8, capacity=4, motion=DiffDrive(), measurement=RangeBearing())
    b = get_registry().backend("numpy")()
    sched = Scheduler(spec, {blk: b for blk in BLOCKS}, ParticleSet(8, 4))
    inp = StepInputs(0, 0.1, np.zeros((0, 3)), np.array([[2.0, 0.1]]), None)
    with pytest.raises(RunError, match="observations carry no landmark ids; set filter.association.method: ml"):
        sched.step(inp)
