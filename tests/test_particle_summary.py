"""The particle summary (`slamcore.pose_estimate.ParticleSummary`): the estimate, the health check and the best
particle from a few hundred bytes a step reduced where the particles are, instead of every pose and log weight.
Against the host's own answer (`dominant_cluster`, numpy's argmax, the particles' largest distance) on clouds
drawn here, including the ones it must refuse (two clusters, headings across a half turn, a NaN weight), and on
the OpenCL backend's float32 reduction of a real run's particles."""

import numpy as np
import pytest
from test_conformance_lockstep import available

from slamcore.config import load_config
from slamcore.pose_estimate import ParticleSummary, dominant_cluster, weighted_mean_pose
from slamcore.session import Session

LINK = 2.0


def cloud(rng, n: int, centre=(30.0, -12.0, 3.1), spread=(0.3, 0.2, 0.05)) -> tuple[np.ndarray, np.ndarray]:
    pose = rng.normal(centre, spread, (n, 3))
    pose[:, 2] = np.arctan2(np.sin(pose[:, 2]), np.cos(pose[:, 2]))  # across +-pi: the heading wraps
    return pose, rng.normal(-50.0, 3.0, n)


@pytest.mark.parametrize("seed", range(5))
def test_one_cloud_gives_the_dominant_clusters_estimate(seed):
    rng = np.random.default_rng(seed)
    pose, lw = cloud(rng, 500)
    want = dominant_cluster(pose, lw, LINK)
    s = ParticleSummary.of(pose, lw)
    got = s.estimate(LINK)
    assert want.share == pytest.approx(1.0) and got is not None
    np.testing.assert_allclose(got.pose, want.pose, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.cov, want.cov, rtol=1e-9, atol=1e-15)
    assert s.best == int(np.argmax(lw)) and s.bad == 0
    exact = float(np.max(np.hypot(*(pose[:, :2] - got.pose[:2]).T)))
    box = float(np.hypot(*(s.high[:2] - s.low[:2])))
    assert exact <= s.spread(got.pose) <= exact + box  # a bound, never below the particles' own


@pytest.mark.parametrize("seed", range(3))
def test_the_summarys_mean_is_the_weighted_mean_pose(seed):
    """The mean `filter.estimate: mean` takes from the summary is `weighted_mean_pose`'s, headings across +-pi
    included, for two clusters too (the mean does not ask for one); a NaN weight leaves it to the host."""
    rng = np.random.default_rng(seed)
    pose, lw = cloud(rng, 300)
    pose[:100, 0] += 15.0
    np.testing.assert_allclose(ParticleSummary.of(pose, lw).mean_pose(), weighted_mean_pose(pose, lw), rtol=0,
                               atol=1e-12)
    lw[5] = np.nan
    assert ParticleSummary.of(pose, lw).mean_pose() is None


def test_clouds_it_cannot_stand_for_are_left_to_the_host():
    rng = np.random.default_rng(7)
    pose, lw = cloud(rng, 400)
    two = pose.copy()
    two[:200, 0] += 12.0  # two hypotheses 12 m apart
    assert ParticleSummary.of(two, lw).estimate(LINK) is None and dominant_cluster(two, lw, LINK).share < 1
    turned = pose.copy()
    turned[:, 2] = np.linspace(-1.0, 1.0, len(pose))  # headings across more than a half turn... of a quarter
    assert ParticleSummary.of(turned, lw).estimate(LINK) is None
    nan = lw.copy()
    nan[17] = np.nan
    s = ParticleSummary.of(pose, nan)
    assert s.bad == 1 and s.estimate(LINK) is None


DEVICES = {"opencl": ("opencl", []), "opengl-compute": ("opengl", ["backends.options.opengl.mode=compute"])}


@pytest.mark.parametrize("key", list(DEVICES))
def test_the_device_reduction_is_the_hosts_summary_of_its_particles(key):
    """4096 particles (where the device reduces it) on configs/sim.yaml: at every step the device's summary of
    its float32 particles is the host's float64 summary of the same particles, and its estimate the dominant
    cluster's, to float32 sums (Kahan-compensated)."""
    name, more = DEVICES[key]
    available(name)
    cfg = load_config("configs/sim.yaml", ["steps=40", "filter.particles=4096", f"backends.default={name}",
                                           "backends.sync=step", "output.sinks.plot=false", *more])
    session = Session(cfg)
    try:
        for k, step in session.steps():
            record = session.step(k, step)
            got = session.scheduler.summary()
            f = session.scheduler.fetch("pose", "log_weight")
            want = ParticleSummary.of(f["pose"], f["log_weight"])
            assert got is not None and got.best == want.best == int(np.argmax(f["log_weight"])) and got.bad == 0
            np.testing.assert_allclose(got.sums / got.sums[0], want.sums / want.sums[0], rtol=1e-4, atol=1e-6)
            cluster = dominant_cluster(f["pose"], f["log_weight"], cfg.filter.estimate_link_m)
            assert cluster.share == pytest.approx(1.0)
            np.testing.assert_allclose(record.pose, cluster.pose, rtol=0, atol=1e-6)
            np.testing.assert_allclose(record.pose_cov, cluster.cov, rtol=1e-3, atol=1e-9)
    finally:
        session.close()


def test_a_device_mean_estimate_is_the_weighted_mean_of_its_particles():
    """Under `filter.estimate: mean` at 4096 particles on OpenCL the step's estimate comes from the summary the
    health check reads (one reduction a step): the weighted mean of the device's particles to float32 sums."""
    available("opencl")
    cfg = load_config("configs/sim.yaml", ["steps=20", "filter.particles=4096", "backends.default=opencl",
                                           "backends.sync=step", "filter.estimate=mean", "output.sinks.plot=false"])
    session = Session(cfg)
    try:
        for k, step in session.steps():
            record = session.step(k, step)
            f = session.scheduler.fetch("pose", "log_weight")
            np.testing.assert_allclose(record.pose, weighted_mean_pose(f["pose"], f["log_weight"]), rtol=0,
                                       atol=1e-5)
        assert "mean_pose" not in session.scheduler.stats  # no second reduction: the summary's was used
    finally:
        session.close()


def test_a_device_step_reads_back_no_particles_pose_or_weight():
    """With the summary, the estimate, the health check and the best particle of a step without a sensor read back
    the summary and the health check's one particle: under 2 bytes a particle a step, where pose and log_weight
    alone were 16."""
    available("opencl")
    from slamcore.run import run

    M, steps = 4096, 30
    cfg = load_config("configs/sim.yaml", [f"steps={steps}", f"filter.particles={M}", "backends.default=opencl",
                                           "backends.sync=step", "output.sinks.plot=false"])
    result = run(cfg, progress=False)
    C = result.particles.spec.capacity
    during = result.stats["readback"].transfer_bytes[:-2]  # the end keeps pose, log_weight and the best map
    one = 4 * 9 + C * (4 * 4 + 2 * 4 + 8)  # the health check's particle: pose_cov, lm_cov, lm_mean, lm_id
    assert max(during) <= one and sum(during) / steps < 2 * M, (max(during), sum(during) / steps)


def failure_line(method: str, returns, *more: str) -> str:
    """The line a 3-step OpenCL session (config overrides `more`) stops with when its backend's `method` returns
    `returns`."""
    available("opencl")
    from slamcore import BLOCK_NAMES
    from slamcore.errors import SlamcoreError
    from slamcore.plugins import get_registry

    odd = type("Odd", (get_registry().backend("opencl"),), {method: lambda self, *a: returns})
    cfg = load_config("configs/sim.yaml", ["steps=3", "filter.particles=16", "output.sinks.plot=false", *more])
    session = Session(cfg, assignment=dict.fromkeys(BLOCK_NAMES, odd({})))
    try:
        with pytest.raises(SlamcoreError) as err:
            for k, step in session.steps():
                session.step(k, step)
    finally:
        session.close()
    return str(err.value)


def test_a_backends_summary_of_another_type_is_its_one_line_failure():
    """A third party's `particle_summary` that returns something else is that plugin's failure, one line naming
    it and the call, not a traceback in the estimate."""
    line = failure_line("particle_summary", {"mean": [0, 0, 0]})
    assert "particle_summary" in line and "returned dict, not ParticleSummary" in line and "\n" not in line, line
