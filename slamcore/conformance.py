"""Block-by-block conformance of a backend against the reference (`numpy`) backend.

Every case builds a particle set and a step's inputs, runs one block on the reference and on the candidate from
the same state, and compares the fields the block writes and its outputs. Float fields are compared by the
largest error relative to the field's largest magnitude (headings by their wrapped difference); integer fields
must agree exactly. Use it from pytest as `assert_conforms("mybackend")`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from slamcore.backend import Backend, FilterSpec, lacks_line, resolve
from slamcore.blocks import BLOCK_NAMES, BLOCKS, StepInputs
from slamcore.errors import RunError
from slamcore.models import Camera, ConformanceCase, DiffDrive, RangeBearing
from slamcore.models.motion import wrap_angle
from slamcore.plugins import Registry, get_registry, origin
from slamcore.state import FIELDS, FREE, ParticleSet

REFERENCE = "numpy"


@dataclass
class Case:
    """One conformance input: a spec, the state before the block, the step's inputs."""

    name: str
    spec: FilterSpec
    before: ParticleSet  # state before FB1 and association
    after_assoc: ParticleSet  # state after the reference's FB1 and association (input of FB2..FB5)
    inputs: StepInputs


@dataclass
class BlockResult:
    block: str
    passed: bool
    max_rel_err: float
    cases: int
    failures: list[str]
    refused: list[str] = field(default_factory=list)  # "case: reason" for cases the backend refuses (no code)


def _random_state(rng: np.random.Generator, M: int, L: int, fill: float, pose0: np.ndarray,
                  model: RangeBearing | Camera) -> tuple[ParticleSet, np.ndarray]:
    """Particles scattered around pose0, the first `fill` of their slots mapping L true 2-D landmarks (returned)."""
    st = ParticleSet(M, L, model.dim, anchor_dim=model.anchor_dim)
    pose = pose0 + rng.normal(0, [0.2, 0.2, 0.05], (M, 3))
    pose[:, 2] = wrap_angle(pose[:, 2])
    st.set_initial_pose(pose)
    n = int(round(fill * L))
    true_lm = pose0[:2] + rng.uniform(-8, 8, (L, 2))
    if n and model.dim == 2:
        st["lm_mean"][:, :n] = true_lm[:n] + rng.normal(0, 0.1, (M, n, 2))
        A = rng.normal(0, 0.15, (M, n, 2, 2))
        st["lm_cov"][:, :n] = A @ np.swapaxes(A, -1, -2) + 0.01 * np.eye(2)
    if n:
        st["lm_id"][:, :n] = np.arange(n)
        st["lm_exist"][:, :n] = rng.integers(0, 4, (M, n))
    st["lm_count"] = (st["lm_id"] != FREE).sum(1)
    lw = rng.normal(0, 3, M)
    st["log_weight"] = lw - np.logaddexp.reduce(lw)
    return st, true_lm


def _camera_landmarks(rng: np.random.Generator, st: ParticleSet, L: int, fill: float, cam: Camera,
                      pose0: np.ndarray) -> np.ndarray:
    """Replace the state's landmarks by inverse-depth ones: L true points 3-10 m ahead of pose0's camera (returned),
    the first `fill` of them mapped from anchors about 1 m behind, with noisy (theta, phi, rho)."""
    c, s = np.cos(pose0[2]), np.sin(pose0[2])
    depth, side, up = rng.uniform(3, 10, L), rng.uniform(-0.5, 0.5, L), rng.uniform(-0.25, 0.3, L)
    ahead, left = np.array([c, s]), np.array([-s, c])
    cam0 = cam.position(pose0)
    true = np.column_stack([cam0[:2] + depth[:, None] * ahead + (side * depth)[:, None] * left,
                            cam0[2] + up * depth])
    n = int(round(fill * L))
    if n:
        M = st.M
        anchor = cam.position(pose0 - np.array([c, s, 0.0])) + rng.normal(0, 0.05, (M, n, 3))
        v = true[:n] - anchor
        r = np.linalg.norm(v, axis=-1)
        mean = np.stack([np.arctan2(v[..., 1], v[..., 0]), np.arcsin(v[..., 2] / r), 1.0 / r], axis=-1)
        st["lm_mean"][:, :n] = mean + rng.normal(0, [0.01, 0.01, 0.02], (M, n, 3))
        A = rng.normal(0, 1.0, (M, n, 3, 3)) * np.array([0.01, 0.01, 0.05])[:, None]
        st["lm_cov"][:, :n] = A @ np.swapaxes(A, -1, -2) + np.diag([1e-5, 1e-5, 1e-4])
        st["lm_anchor"][:, :n] = anchor
    return true


def _observe(rng, true_lm: np.ndarray, meas: RangeBearing | Camera, pose0, ids: np.ndarray) -> np.ndarray:
    if isinstance(meas, Camera):
        z, _ = meas.project_points(pose0, true_lm[ids])
        return z + rng.normal(0, meas.sigma_px, z.shape)
    z = meas.predict(pose0[None, :], true_lm[ids])
    z = z + rng.normal(0, [meas.sigma_range, np.deg2rad(meas.sigma_bearing_deg)], z.shape)
    z[:, 1] = wrap_angle(z[:, 1])
    return z


#: The suite's cases of no model of their own (the suite's motion, diff_drive, and its range-bearing sensor).
SUITE_CASES = [
    ConformanceCase("no_observations", ids=None),
    ConformanceCase("all_new", ids=(8, 9, 10, 11, 12), fill=0.25),
    ConformanceCase("full_map", ids=(0, 3, 5), fill=1.0, settings={"new_ids": [100, 101]}),
    ConformanceCase("one_particle", ids=(0, 1, 2, 10), particles=1),
    ConformanceCase("underflow", ids=(0, 2, 4), settings={"log_weight_scale": 3000.0}),
    ConformanceCase("max_likelihood", ids=(0, 2, 5, 11, 13), settings={"association": "ml"}),
    ConformanceCase("residual", ids=(0, 1), settings={"scheme": "residual"}),
    ConformanceCase("stratified", ids=(0, 1), settings={"scheme": "stratified"}),
    ConformanceCase("multinomial", ids=(0, 1), settings={"scheme": "multinomial"}),
    ConformanceCase("no_resampling", ids=(0, 1), settings={"threshold": 0.0}),
    ConformanceCase("gated", ids=(0, 2, 4, 6), settings={"gate_chi2": 3.0, "outliers": [1, 3]}),
    ConformanceCase("per_observation", settings={"weights": "per_observation"}),
    ConformanceCase("per_observation_ml_gated", ids=(0, 2, 5, 11, 13),
                    settings={"association": "ml", "weights": "per_observation", "gate_chi2": 9.0}),
    ConformanceCase("many_new", ids=tuple(range(40, 320)), fill=0.125, particles=8, settings={"capacity": 320}),
    ConformanceCase("many_max_likelihood", ids=tuple(range(0, 320, 2)), particles=8,
                    settings={"association": "ml", "capacity": 320}),
]


def suite_cases(registry: Registry | None = None) -> list[ConformanceCase]:
    """The suite, in its order: the built-in motion models' first cases (`conformance_cases()`), the suite's own,
    the built-in measurement models', every third-party model's, then the built-in motion models' further cases.
    The cases draw their inputs from one random stream in this order, so a case added later goes last: the
    others keep their inputs (and the built-ins' do not depend on what else is installed)."""
    registry = registry or get_registry()
    own = [(role, cls) for (role, _), cls in registry.models.items()]
    motion = [cls.conformance_cases() for role, cls in own if role == "motion" and _builtin(cls)]
    then = [c for role, cls in own if role == "measurement" and _builtin(cls) for c in cls.conformance_cases()]
    rest = [c for _, cls in own if not _builtin(cls) for c in cls.conformance_cases()]
    return [*(c[0] for c in motion if c), *SUITE_CASES, *then, *rest, *(x for c in motion for x in c[1:])]


def _builtin(cls: type) -> bool:
    info = origin(cls)
    return info is not None and info.builtin


def make_cases(seed: int = 0, particles: int = 64, capacity: int = 16, registry: Registry | None = None
               ) -> list[Case]:
    """The suite's inputs (`suite_cases`): random states and the edge cases (no observations, all new landmarks,
    a full map, one particle, log weights that underflow in float32, maximum-likelihood association, both
    weightings, every registered motion model, 280 new landmarks in one step, 160 observations against 160
    landmarks by maximum likelihood, and the camera's inverse-depth landmarks: mapped, new, by maximum likelihood,
    gated)."""
    rng = np.random.default_rng(seed)
    meas = RangeBearing(offset=(0.3, 0.1, 0.05), max_range=10.0, fov_deg=270)
    suite = DiffDrive.conformance_cases()[0]
    return [_case(rng, seed, i, case, particles, capacity, meas, suite)
            for i, case in enumerate(suite_cases(registry))]


def _case(rng: np.random.Generator, seed: int, i: int, case: ConformanceCase, particles: int, capacity: int,
          meas: RangeBearing, suite: ConformanceCase) -> Case:
    """Case i of the suite: its spec, a random state, the step's inputs, and the state after FB1 and association."""
    extra = case.settings
    m = particles if case.particles is None else case.particles
    motion, controls = (suite.motion, suite.controls) if case.motion is None else (case.motion, case.controls)
    pose0 = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-np.pi, np.pi)])
    model = case.measurement or meas
    L = extra.get("capacity", capacity)
    assoc = extra.get("association", "known")
    spec = FilterSpec(particles=m, capacity=L, motion=motion, measurement=model, seed=seed * 1000 + i,
                      association=assoc, new_landmark_p=extra.get("p_new", 1e-3),
                      resampling=extra.get("scheme", "systematic"),
                      resampling_threshold=extra.get("threshold", 1.0), gate_chi2=extra.get("gate_chi2"),
                      weights=extra.get("weights", "joint"))
    st, true_lm = _random_state(rng, m, L, case.fill, pose0, model)
    if isinstance(model, Camera):
        true_lm = _camera_landmarks(rng, st, L, case.fill, model, pose0)
    if "log_weight_scale" in extra:
        lw = rng.normal(0, extra["log_weight_scale"], m)
        st["log_weight"] = lw - lw.max() - 200.0
    if case.ids is None:
        z, id_arr = np.zeros((0, 2)), np.zeros(0, np.int64)
    else:
        id_arr = np.array(case.ids, np.int64)
        z = _observe(rng, true_lm, model, pose0, id_arr)
        z[list(extra.get("outliers", [])), 0] += 2.0 if model is meas else 60.0  # wrong sightings, outside any gate
        if "new_ids" in extra:
            new = np.array(extra["new_ids"], np.int64)
            znew = meas.predict(pose0[None], pose0[:2] + rng.uniform(-5, 5, (new.size, 2)))
            z, id_arr = np.vstack([z, znew]), np.concatenate([id_arr, new])
    inputs = StepInputs(step=7 + i, t=1.0 + i, controls=np.array(controls, float), z=z,
                        ids=id_arr if assoc == "known" else None)
    before = st.copy()
    before.begin_step(inputs.K)
    after = before.copy()
    ref = _reference(spec, after)
    ref.compute("FB1", inputs)
    ref.compute("association", inputs)
    return Case(case.name, spec, before, after, inputs)


def _reference(spec: FilterSpec, state: ParticleSet, registry: Registry | None = None) -> Backend:
    cls = (registry or get_registry()).backend(REFERENCE)
    b = cls()
    b.bind(spec, state)
    return b


def _field_error(name: str, got: np.ndarray, want: np.ndarray) -> float:
    if got.shape != want.shape:
        return float("inf")
    if FIELDS[name].dtype != "f":
        return 0.0 if np.array_equal(got, want) else float("inf")
    if not np.all(np.isfinite(got)):
        return float("inf")
    diff = np.abs(got.astype(np.float64) - want)
    if name in ("pose", "pose_pred"):
        diff[..., 2] = np.abs(wrap_angle(got[..., 2].astype(np.float64) - want[..., 2]))
    if diff.size == 0:
        return 0.0
    scale = max(float(np.abs(want).max()), 1e-300)
    return float(diff.max() / scale)


def run_block_on(backend: Backend, spec: FilterSpec, state: ParticleSet, block: str, inputs: StepInputs):
    """Run one block on a backend from `state` (uploading what it reads); return its written fields and outputs. A
    `host_resident` backend is moved nothing, as the scheduler moves it nothing: it computes on `state` itself."""
    backend.bind(spec, state)
    backend.begin_step(inputs)
    host = backend.host_resident
    for name in BLOCKS[block].reads:
        if not host:
            backend.upload(name, state[name])
    out = backend.compute(block, inputs) or {}
    backend.finish()
    out = resolve(out)
    fields = {name: np.array(state[name] if host else backend.download(name), copy=True)
              for name in BLOCKS[block].writes}
    backend.close()
    return fields, out


def run_suite(backend: str | type[Backend], registry: Registry | None = None, seed: int = 0,
              rtol: float = 1e-4, options: dict | None = None, cases: list[Case] | None = None
              ) -> list[BlockResult]:
    """Check every block `backend` implements against the reference on every case (`make_cases(seed)` unless
    given)."""
    registry = registry or get_registry()
    cls = registry.backend(backend) if isinstance(backend, str) else backend
    lacks = lacks_line(type(cls(options or {})))  # the instance's class: a backend may pick one in __new__ (opengl)
    if lacks:  # one line, not a bare NotImplementedError from every case
        raise RunError(lacks)
    ref_cls = registry.backend(REFERENCE)
    results = []
    cases = cases if cases is not None else make_cases(seed)
    for block in BLOCK_NAMES:
        if block not in cls.blocks:
            continue
        worst, failures, refused = 0.0, [], []
        for case in cases:
            reason = cls(options or {}).refuses(block, case.spec)
            if reason:
                refused.append(f"{case.name}: {reason}")
                continue
            start = case.before if block in ("FB1", "association") else case.after_assoc
            want, want_out = run_block_on(ref_cls(), case.spec, start.copy(), block, case.inputs)
            try:
                got, got_out = run_block_on(cls(options or {}), case.spec, start.copy(), block, case.inputs)
            except Exception as exc:  # a crash is a failure of that case, reported with its reason
                said = f": {exc}" if str(exc) else f" (with no message) in its {block} or the calls around it"
                failures.append(f"{case.name}: {type(exc).__name__}{said}")
                worst = float("inf")
                continue
            for name in BLOCKS[block].writes:
                err = _field_error(name, got[name], want[name])
                worst = max(worst, err)
                if err > rtol:
                    failures.append(f"{case.name}: {name} differs (relative error {err:.3g} > {rtol:g})")
            for key, value in want_out.items():
                g = got_out.get(key)
                if isinstance(value, (bool, int)) or g is None:
                    err = 0.0 if g == value else float("inf")
                else:
                    err = abs(g - value) / max(abs(value), 1e-300)
                worst = max(worst, err)
                if err > rtol:
                    failures.append(f"{case.name}: output {key} = {g!r}, reference {value!r}")
        ran = len(cases) - len(refused)  # a block that refused every case has not conformed
        results.append(BlockResult(block, not failures and ran > 0, worst, ran, failures, refused))
    return results


def assert_conforms(backend: str | type[Backend], **kwargs) -> None:
    """pytest helper: raise AssertionError naming every failing block and case."""
    results = run_suite(backend, **kwargs)
    bad = [r for r in results if not r.passed]
    if bad:
        raise AssertionError("; ".join(f"{r.block}: {r.failures[0]}" for r in bad))



#: The step outputs a lockstep run compares exactly (integers and decisions); N_eff is compared by `rtol`.
EXACT_OUTPUTS = ("removed", "map_drops", "resampled")


@dataclass
class LockstepResult:
    """A whole run of a candidate backend, each step checked against the reference from the candidate's state."""

    steps: int
    observations: int  # in all, over the steps
    worst: dict[str, float]  # field -> largest relative error over the run (integers: 0 or inf)
    flipped: float  # share of (step, particle) whose FB5 ancestor differs (near-ties of the cumulative weights)
    failures: list[str]

    @property
    def passed(self) -> bool:
        return not self.failures


def lockstep_run(config, backend: str | type[Backend], steps: int, options: dict | None = None,
                 rtol: float = 1e-3, neff_rtol: float = 1e-3, max_flipped: float = 0.01,
                 registry: Registry | None = None) -> LockstepResult:
    """Run `config` (a RunConfig) for `steps` steps with every block on `backend`, which keeps its own state from
    step to step, as in a real run; before each step the reference (every block on numpy) is loaded with the
    candidate's state, so each step's outputs are compared from the same start: every field the step writes (on
    the particles whose FB5 ancestor agrees; floats by `_field_error`, integers exactly), the ancestors (at most
    `max_flipped` of them different over the run, the near-ties of the cumulative weights), FB3's and FB4's
    counts and FB5's decision exactly, N_eff within `neff_rtol`. This is what a single block from a random state does
    not see: observation counts that change from step to step, maps that fill, the resampling threshold, the
    candidate's resident state across steps, the random numbers of every step. `rtol` is looser than the block
    suite's: a joint log weight sums a step's terms in float32 (GLSL's trigonometry included), about 5e-4 on a log
    weight of -4 after ten observations; a different association, draw or decision moves a field by far more."""
    from slamcore.session import Session  # the session builds on the core's parts; conformance is one of them

    registry = registry or get_registry()
    cls = registry.backend(backend) if isinstance(backend, str) else backend
    candidate = cls({**config.backends.options.get(cls.name, {}), **(options or {})})
    reference = registry.backend(REFERENCE)({})
    ref = Session(config, registry, assignment=dict.fromkeys(BLOCK_NAMES, reference))
    got = Session(config, registry, assignment=dict.fromkeys(BLOCK_NAMES, candidate), source=ref.source)
    names = [n for n in FIELDS if n not in ("lm_anchor", "lm_desc") or n in _extra(ref)]
    worst = dict.fromkeys(names, 0.0)
    failures: list[str] = []
    flipped = total = observed = taken = 0
    try:
        for k, step in ref.steps():
            if k == steps:
                break
            if k:
                ref.scheduler.load(got.state)
            inputs = ref.predict(k, step)
            got.predict(k, step)
            record = ref.update(step, inputs)
            mine = got.update(step, inputs, record.observations)
            observed, taken = observed + record.inputs.K, k + 1
            failures += _compare_outputs(k, record.outputs, mine.outputs, neff_rtol)
            a, b = ref.scheduler.fetch(*names), got.scheduler.fetch(*names)
            same = a["ancestor"] == b["ancestor"]
            flipped, total = flipped + int((~same).sum()), total + same.size
            failures += _compare_fields(k, names, a, b, same, worst, rtol)
    finally:
        ref.close()
        got.close()
    if total and flipped / total > max_flipped:
        failures.append(f"{flipped / total:.2%} of the ancestors differ over the run (at most {max_flipped:.0%})")
    return LockstepResult(taken, observed, worst, flipped / max(total, 1), failures)


def assert_lockstep(config, backend: str | type[Backend], steps: int, **kwargs) -> LockstepResult:
    """pytest helper: `lockstep_run`, raising AssertionError with the first failures; returns the result."""
    result = lockstep_run(config, backend, steps, **kwargs)
    if not result.passed:
        raise AssertionError(f"{len(result.failures)} failures, first: " + "; ".join(result.failures[:3]))
    assert result.observations, "no observations in the lockstep span"
    return result


def _extra(session) -> set[str]:
    """The optional landmark fields this run has (camera anchors, descriptors)."""
    spec = session.spec
    return {n for n, d in (("lm_anchor", spec.anchor_dim), ("lm_desc", spec.desc_dim)) if d}


def _compare_outputs(k: int, want: dict, got: dict, rtol: float) -> list[str]:
    out = []
    for key in EXACT_OUTPUTS:
        if key in want and _plain(got.get(key)) != _plain(want[key]):
            out.append(f"step {k}: output {key} = {got.get(key)!r}, reference {want[key]!r}")
    if "neff" in want and abs(float(got["neff"]) - float(want["neff"])) > rtol * max(float(want["neff"]), 1.0):
        out.append(f"step {k}: output neff = {got['neff']!r}, reference {want['neff']!r}")
    return out


def _plain(v):  # backends may hand numpy scalars
    return v.item() if isinstance(v, np.generic) else v


def _compare_fields(k: int, names: list[str], want: dict, got: dict, same: np.ndarray, worst: dict,
                    rtol: float) -> list[str]:
    out = []
    for name in names:
        err = _field_error(name, got[name][same], want[name][same])
        worst[name] = max(worst[name], err)
        if err > rtol:
            out.append(f"step {k}: {name} differs (relative error {err:.3g} > {rtol:g})")
    return out
