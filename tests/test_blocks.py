"""Each reference block against hand-derived values, closed forms and statistics."""

import dataclasses

import numpy as np
import pytest

from slamcore import FilterSpec, ParticleSet, StepInputs
from slamcore.errors import RunError
from slamcore.models import Ackermann, DiffDrive, RangeBearing, Unicycle
from slamcore.models.motion import compose, pose_jacobians
from slamcore.reference import associate, estimate, initialize, predict, proposal, resample
from slamcore.state import FREE, IGNORED, NEW


def make(M=1, L=4, motion=None, meas=None, **kw) -> tuple[FilterSpec, ParticleSet]:
    spec = FilterSpec(particles=M, capacity=L, motion=motion or DiffDrive(), measurement=meas or RangeBearing(),
                      **kw)
    return spec, ParticleSet(M, L)


def inputs(step=0, controls=None, z=None, ids=None):
    return StepInputs(step, 0.0, np.zeros((0, 3)) if controls is None else np.asarray(controls, float),
                      np.zeros((0, 2)) if z is None else np.asarray(z, float), ids)


# ---------------------------------------------------------------- FB1
@pytest.mark.parametrize("motion,controls", [
    (DiffDrive(noise_abs=(0.002, 0.002), noise_rel=(0.02, 0.02)), [[0.10, 0.14, 0.1]]),
    (DiffDrive(noise_abs=(0.002, 0.002), noise_rel=(0.02, 0.02)), [[0.10, 0.14, 0.1], [0.12, 0.08, 0.1]]),
    (Unicycle(noise_abs=(0.05, 0.05), noise_rel=(0.0, 0.0)), [[1.0, 0.5, 0.1]]),
    (Ackermann(noise_abs=(0.02, 0.001), noise_rel=(0.01, 0.0)), [[3.0, 0.1, 0.02], [3.1, 0.12, 0.02],
                                                                 [2.9, 0.08, 0.02], [3.0, -0.05, 0.02],
                                                                 [3.2, 0.0, 0.02], [3.0, 0.15, 0.02]]),
])
def test_fb1_sample_moments_match_the_motion_model(motion, controls):
    M = 100_000
    spec, st = make(M, 1, motion=motion, seed=5)
    st.set_initial_pose(np.array([1.0, 2.0, 0.3]))
    predict.run(spec, st, inputs(3, controls))
    # Independent truth: eq. 2 through the linearised model, derived here step by step.
    mean, R = np.array([1.0, 2.0, 0.3]), np.zeros((3, 3))
    for u in np.asarray(controls, float):
        ds, dth = motion.displacement(u)
        G, W = pose_jacobians(mean, ds, dth)
        V = W @ motion.displacement_jacobian(u)
        R = G @ R @ G.T + V @ np.diag(motion.control_std(u) ** 2) @ V.T
        mean = compose(mean, ds, dth)
    assert np.allclose(st["pose_pred"], mean)
    assert np.allclose(st["pose_cov"], R)
    sample = st["pose"]
    se = np.sqrt(np.diag(R) / M)
    assert np.all(np.abs(sample.mean(0) - mean) < 5 * se + 1e-12)
    C = np.cov(sample.T)
    # relative error of a sample variance: sqrt(2/M) = 0.45%; allow 3% for the linearisation
    assert np.allclose(C, R, rtol=0.03, atol=0.03 * np.sqrt(np.outer(np.diag(R), np.diag(R))).max())


def test_fb1_without_controls_keeps_the_pose():
    spec, st = make(3, 1)
    st.set_initial_pose(np.array([1.0, 2.0, 0.3]))
    predict.run(spec, st, inputs())
    assert np.allclose(st["pose"], [1.0, 2.0, 0.3]) and np.all(st["pose_cov"] == 0)


# ---------------------------------------------------------------- one landmark, closed form
A, B, QR, QB = 0.04, 0.5, 0.01, 0.0004  # prior variances of the landmark along x and y; Q = diag(QR, QB)


def one_landmark(M=1):
    meas = RangeBearing(sigma_range=np.sqrt(QR), sigma_bearing_deg=np.degrees(np.sqrt(QB)))
    spec, st = make(M, 2, meas=meas)
    st.set_initial_pose(np.zeros(3))  # robot at the origin facing +x, R = 0
    st["lm_mean"][:, 0] = [5.0, 0.0]
    st["lm_cov"][:, 0] = np.diag([A, B])
    st["lm_id"][:, 0] = 7
    st["lm_count"] = 1
    st["log_weight"] = np.zeros(M)
    return spec, st


ZR, ZB = 5.2, 0.03  # one sighting of the landmark at (5, 0)
S_R, S_B = A + QR, B / 25 + QB  # z_hat = (5, 0), H_m = diag(1, 1/5) at this geometry: S decouples per axis


def test_fb3_ekf_update_matches_its_closed_form():
    spec, st = one_landmark()
    st.begin_step(1)
    st["assoc"] = np.array([[0]])
    estimate.run(spec, st, inputs(z=[[ZR, ZB]], ids=np.array([7])))
    k_x, k_y = A / S_R, (B / 5) / S_B
    assert np.allclose(st["lm_mean"][0, 0], [5.0 + k_x * (ZR - 5.0), k_y * ZB])
    assert np.allclose(st["lm_cov"][0, 0], np.diag([A * QR / S_R, B * QB / S_B]))
    assert st["lm_exist"][0, 0] == 1


@pytest.mark.parametrize("weights", ["joint", "per_observation"])
def test_one_match_is_weighed_once_by_its_density(weights):
    """joint: FB2 adds it; per_observation: FB3 does, at the predicted pose. R = 0 here, so either way the
    innovation covariance is the landmark's and Q."""
    spec, st = one_landmark()
    spec = dataclasses.replace(spec, weights=weights)
    st.begin_step(1)
    st["assoc"] = np.array([[0]])
    loglik = -0.5 * ((ZR - 5) ** 2 / S_R + ZB**2 / S_B) - 0.5 * np.log((2 * np.pi) ** 2 * S_R * S_B)
    proposal.run(spec, st, inputs(z=[[ZR, ZB]], ids=np.array([7])))
    assert np.isclose(st["log_weight"][0], loglik if weights == "joint" else 0.0)
    estimate.run(spec, st, inputs(z=[[ZR, ZB]], ids=np.array([7])))
    assert np.isclose(st["log_weight"][0], loglik)


def test_fb2_weight_is_the_joint_likelihood_of_the_steps_observations():
    """Three sightings share one uncertain pose: the weight is p(z_1, z_2, z_3 | s_hat, R, map), the integral over
    the pose that a Monte Carlo average of the exact nonlinear likelihoods gives, not the product of the three
    marginals (which counts R's heading uncertainty three times: 0.58 lower on these numbers)."""
    meas = RangeBearing(sigma_range=0.1, sigma_bearing_deg=1.0)
    spec, st = make(1, 3, meas=meas, seed=3)
    th = np.radians(1.5)
    R = np.array([[4e-4, 0.0, 0.01 * th], [0.0, 4e-4, 0.0], [0.01 * th, 0.0, th**2]])
    s_hat = np.array([0.5, -0.3, 0.2])
    st["pose_pred"], st["pose_cov"], st["pose"] = s_hat, R, s_hat
    lms, C = np.array([[6.0, 1.0], [4.0, 5.0], [8.0, -3.0]]), np.diag([0.01, 0.01])
    st["lm_mean"][:, :3], st["lm_cov"][:, :3] = lms, C
    rng = np.random.default_rng(0)
    Q = meas.Q
    s_true = s_hat + [0.02, 0.01, np.radians(1.0)]
    z = np.array([meas.predict(s_true, lm) for lm in lms]) + rng.normal(0, 1, (3, 2)) * np.sqrt(np.diag(Q))
    st.begin_step(3)
    st["assoc"] = np.array([[0, 1, 2]], np.int32)
    apart = ParticleSet(1, 3)
    for name in ("pose", "pose_pred", "pose_cov", "lm_mean", "lm_cov", "lm_id", "lm_count", "log_weight"):
        apart[name] = st[name].copy()
    apart.begin_step(3)
    apart["assoc"] = st["assoc"].copy()
    proposal.run(spec, st, inputs(1, z=z))
    per_observation = dataclasses.replace(spec, weights="per_observation")
    proposal.run(per_observation, apart, inputs(1, z=z))
    estimate.run(per_observation, apart, inputs(1, z=z))
    N = 400_000
    s = rng.multivariate_normal(s_hat, R, N)
    log_p = np.zeros(N)
    for k, lm in enumerate(lms):
        d = lm - s[:, :2]
        r = np.hypot(d[:, 0], d[:, 1])
        Hm = np.stack([np.stack([d[:, 0] / r, d[:, 1] / r], -1), np.stack([-d[:, 1] / r**2, d[:, 0] / r**2], -1)],
                      -2)
        S = Hm @ C @ np.swapaxes(Hm, -1, -2) + Q
        nu = np.stack([z[k, 0] - r, np.angle(np.exp(1j * (z[k, 1] - np.arctan2(d[:, 1], d[:, 0]) + s[:, 2])))], -1)
        log_p += -0.5 * np.einsum("ni,nij,nj->n", nu, np.linalg.inv(S), nu) - 0.5 * np.log(np.linalg.det(2 * np.pi * S))
    top = log_p.max()
    p = np.exp(log_p - top)
    truth = top + np.log(p.mean())
    stderr = p.std() / p.mean() / np.sqrt(N)  # of the log-mean, by the delta method
    assert stderr < 0.002
    # what is left is the linearisation of h about the folded mean (1.4e-3 here)
    assert abs(st["log_weight"][0] - truth) < 0.01
    assert truth - apart["log_weight"][0] > 0.5


def test_fb3_covariance_stays_symmetric_positive_definite():
    spec, st = one_landmark(50)
    rng = np.random.default_rng(0)
    st["pose"] = rng.normal(0, 0.3, (50, 3))
    st.begin_step(1)
    st["assoc"] = np.zeros((50, 1), np.int32)
    for k in range(200):
        estimate.run(spec, st, inputs(k, z=[[5.0 + rng.normal(0, 0.1), rng.normal(0, 0.02)]], ids=np.array([7])))
    C = st["lm_cov"][:, 0]
    assert np.array_equal(C, np.swapaxes(C, 1, 2))
    assert np.all(np.linalg.eigvalsh(C) > 0)


# ---------------------------------------------------------------- FB2
def info_form(mu, Sig, obs, meas, lm, lm_cov):
    """fastslam2-math.md's information form, written out with full inverses."""
    for z in obs:
        z_hat, Hs, Hm = meas.jacobians(mu, lm)
        Qj = meas.Q + Hm @ lm_cov @ Hm.T
        Sig = np.linalg.inv(Hs.T @ np.linalg.inv(Qj) @ Hs + np.linalg.inv(Sig))
        nu = z - z_hat
        nu[1] = (nu[1] + np.pi) % (2 * np.pi) - np.pi
        mu = mu + Sig @ Hs.T @ np.linalg.inv(Qj) @ nu
    return mu, Sig


def test_fb2_proposal_mean_and_covariance_follow_the_equations():
    M = 100_000
    meas = RangeBearing(offset=(0.2, 0.1, 0.0))
    spec, st = make(M, 2, meas=meas, seed=9)
    R = np.array([[0.04, 0.01, 0.0], [0.01, 0.03, 0.005], [0.0, 0.005, 0.01]])
    s_hat = np.array([0.5, -0.3, 0.2])
    st["pose_pred"] = s_hat
    st["pose_cov"] = R
    st["pose"] = s_hat
    lm, lm_cov = np.array([4.0, 2.0]), np.array([[0.05, 0.01], [0.01, 0.04]])
    st["lm_mean"][:, 0], st["lm_cov"][:, 0] = lm, lm_cov
    st["lm_mean"][:, 1], st["lm_cov"][:, 1] = [1.0, 5.0], lm_cov
    z = np.array([meas.predict(np.array([0.6, -0.2, 0.25]), lm), meas.predict(np.array([0.6, -0.2, 0.25]),
                                                                              np.array([1.0, 5.0]))])
    st.begin_step(2)
    st["assoc"] = np.tile([0, 1], (M, 1)).astype(np.int32)
    proposal.run(spec, st, inputs(1, z=z))
    # the same two observations through the information form, one at a time
    mu, Sig = s_hat, R
    for k, j in enumerate([lm, np.array([1.0, 5.0])]):
        mu, Sig = info_form(mu, Sig, [z[k]], meas, j, lm_cov)
    sample = st["pose"]
    assert np.all(np.abs(sample.mean(0) - mu) < 5 * np.sqrt(np.diag(Sig) / M))
    assert np.allclose(np.cov(sample.T), Sig, rtol=0.03, atol=0.03 * np.diag(Sig).max())


def test_fb2_without_matches_keeps_the_fb1_sample():
    spec, st = make(4, 2)
    st["pose"] = np.arange(12.0).reshape(4, 3)
    st.begin_step(1)
    st["assoc"] = np.full((4, 1), NEW, np.int32)
    proposal.run(spec, st, inputs(z=[[3.0, 0.1]]))
    assert np.array_equal(st["pose"], np.arange(12.0).reshape(4, 3))


# ---------------------------------------------------------------- FB4
def test_fb4_initialises_from_the_inverse_measurement():
    spec, st = make(1, 3)
    st.set_initial_pose(np.array([1.0, 2.0, np.pi / 2]))
    st.begin_step(1)
    st["assoc"] = np.array([[NEW]], np.int32)
    initialize.run(spec, st, inputs(4, z=[[3.0, -np.pi / 2]], ids=np.array([11])))
    # facing +y, a landmark 3 m away at -90 deg bearing lies at +x: (4, 2)
    assert np.allclose(st["lm_mean"][0, 0], [4.0, 2.0])
    # G = [[cos 0, -3 sin 0], [sin 0, 3 cos 0]] = diag(1, 3): Sigma = diag(q_r, 9 q_b)
    assert np.allclose(st["lm_cov"][0, 0], np.diag([spec.measurement.Q[0, 0], 9 * spec.measurement.Q[1, 1]]))
    assert st["lm_id"][0, 0] == 11 and st["lm_count"][0] == 1 and st["lm_exist"][0, 0] == 1


def full_map_state(policy):
    spec, st = make(1, 3, map_full=policy)
    st["lm_id"][0] = [5, 6, 7]
    st["lm_exist"][0] = [4, 1, 2]
    st["lm_mean"][0] = [[1, 1], [2, 2], [3, 3]]
    st["lm_count"] = 3
    st.begin_step(1)
    st["assoc"] = np.array([[NEW]], np.int32)
    return spec, st


def test_full_map_drops_the_least_seen_landmark():
    spec, st = full_map_state("drop_least_seen")
    out = initialize.run(spec, st, inputs(z=[[2.0, 0.0]], ids=np.array([9])))
    assert out["map_drops"] == 1
    assert list(st["lm_id"][0]) == [5, 9, 7]  # the slot with existence 1 was replaced
    assert np.allclose(st["lm_mean"][0, 1], [2.0, 0.0])


def test_full_map_error_policy_names_the_capacity():
    spec, st = full_map_state("error")
    with pytest.raises(RunError, match="map_capacity=3"):
        initialize.run(spec, st, inputs(z=[[2.0, 0.0]], ids=np.array([9])))


# ---------------------------------------------------------------- association and existence
def test_known_ids_find_their_slot_and_ignore_duplicates():
    spec, st = make(2, 4)
    st["lm_id"][0] = [3, 8, FREE, FREE]
    st["lm_id"][1] = [8, FREE, 3, FREE]
    st.begin_step(3)
    associate.run(spec, st, inputs(z=[[1, 0], [2, 0], [3, 0]], ids=np.array([8, 4, 8])))
    assert st["assoc"].tolist() == [[1, NEW, IGNORED], [0, NEW, IGNORED]]


def test_maximum_likelihood_matches_near_and_starts_new_far():
    spec, st = make(1, 4, association="ml", new_landmark_p=1e-3)
    st["lm_mean"][0, 0], st["lm_cov"][0, 0], st["lm_id"][0, 0] = [5.0, 0.0], np.eye(2) * 0.01, 0
    st["lm_mean"][0, 1], st["lm_cov"][0, 1], st["lm_id"][0, 1] = [0.0, 5.0], np.eye(2) * 0.01, 1
    st.begin_step(3)
    z = [[5.05, 0.01], [5.0, np.pi / 2 - 0.01], [5.0, -np.pi / 2]]  # near 0, near 1, far from both
    associate.run(spec, st, inputs(z=z))
    assert st["assoc"].tolist() == [[0, 1, NEW]]


def test_landmarks_missed_in_view_are_removed():
    spec, st = one_landmark()
    st["lm_exist"][0, 0] = 1
    for k, expect in enumerate([0, FREE]):
        st.begin_step(0)
        estimate.run(spec, st, inputs(k))  # in view (5 m ahead), not observed
        assert st["lm_id"][0, 0] == (7 if expect == 0 else FREE)
    assert st["lm_count"][0] == 0


def test_landmarks_out_of_view_keep_their_counter():
    spec, st = one_landmark()
    st["lm_mean"][0, 0] = [-5.0, 0.0]  # behind the sensor (fov 180 deg)
    st.begin_step(0)
    estimate.run(spec, st, inputs())
    assert st["lm_exist"][0, 0] == 0 and st["lm_id"][0, 0] == 7


# ---------------------------------------------------------------- FB5
def test_neff_of_known_weights():
    assert resample.effective_sample_size(np.full(8, 1 / 8)) == pytest.approx(8)
    assert resample.effective_sample_size(np.array([1.0, 0, 0, 0])) == pytest.approx(1)
    assert resample.effective_sample_size(np.array([0.5, 0.5, 0, 0])) == pytest.approx(2)
    assert resample.effective_sample_size(np.array([0.4, 0.3, 0.2, 0.1])) == pytest.approx(1 / 0.3)


W = np.array([0.36, 0.22, 0.17, 0.12, 0.06, 0.04, 0.02, 0.01])


@pytest.mark.parametrize("scheme", ["systematic", "stratified", "multinomial", "residual"])
def test_resampling_offspring_counts_are_unbiased(scheme):
    M, runs = W.size, 4000
    counts = np.zeros((runs, M))
    for r in range(runs):
        spec, st = make(M, 1, seed=r, resampling=scheme, resampling_threshold=1.0)
        st["log_weight"] = np.log(W)
        st["pose"][:, 0] = np.arange(M)
        out = resample.run(spec, st, inputs(r))
        assert out["resampled"]
        counts[r] = np.bincount(st["pose"][:, 0].astype(int), minlength=M)
    expected = M * W
    # multinomial counts have variance M w (1 - w); the others less. 5 standard errors of the mean.
    se = np.sqrt(M * W * (1 - W) / runs)
    assert np.all(np.abs(counts.mean(0) - expected) < 5 * se)
    if scheme in ("systematic", "residual"):
        assert np.all(counts >= np.floor(expected) - (scheme == "systematic"))
    if scheme == "systematic":
        assert np.all((counts == np.floor(expected)) | (counts == np.ceil(expected)))


def test_no_resampling_above_the_threshold_only_normalises():
    spec, st = make(4, 1, resampling_threshold=0.5)
    st["log_weight"] = np.log([1.0, 1.0, 1.0, 2.0]) - 50
    out = resample.run(spec, st, inputs())
    assert not out["resampled"] and out["neff"] == pytest.approx(25 / 7)
    assert np.allclose(np.exp(st["log_weight"]), [0.2, 0.2, 0.2, 0.4])


def test_resampling_survives_weights_that_underflow():
    spec, st = make(5, 1, resampling_threshold=1.0)
    st["log_weight"] = np.array([-9000.0, -9001.0, -12000.0, -9000.5, -20000.0])
    st["pose"][:, 0] = np.arange(5)
    out = resample.run(spec, st, inputs())
    assert out["resampled"] and np.isfinite(out["neff"])
    assert set(st["pose"][:, 0].astype(int)) <= {0, 1, 3}


def test_descriptor_gate_keeps_a_thin_trunk_from_matching_a_thick_one():
    """Two landmarks 0.4 m apart, diameters 0.8 m and 0.3 m; a 0.3 m trunk seen right on the 0.8 m one's spot
    matches the 0.3 m landmark under the gate (the issue's example), the nearer one without it; FB4 keeps the
    descriptor of a new landmark."""
    spec, st = make(1, 4, meas=RangeBearing(sigma_range=0.3, sigma_bearing_deg=2.0), association="ml",
                    new_landmark_p=1e-6, descriptor_gate=0.2)
    st = ParticleSet(1, 4, desc_dim=1)
    st.set_initial_pose(np.zeros(3))
    st["lm_mean"][0, :2] = [[10.0, 0.0], [10.0, 0.4]]
    st["lm_cov"][0, :2] = np.eye(2) * 0.01
    st["lm_id"][0, :2] = [0, 1]
    st["lm_desc"][0, :2, 0] = [0.8, 0.3]
    z = spec.measurement.predict(np.zeros((1, 3)), np.array([[10.0, 0.0]]))
    for gate, want in ((0.2, 1), (None, 0)):
        g = dataclasses.replace(spec, descriptor_gate=gate)
        st.begin_step(1)
        associate.run(g, st, StepInputs(0, 0.0, np.zeros((0, 3)), z, None, np.array([0.3])))
        assert st["assoc"][0, 0] == want
    st.begin_step(1)
    st["assoc"][0, 0] = NEW
    initialize.run(spec, st, StepInputs(0, 0.0, np.zeros((0, 3)), np.array([[5.0, 0.5]]), None, np.array([0.45])))
    assert st["lm_desc"][0, 2, 0] == 0.45


def test_the_proposal_cholesky_is_safe_on_a_singular_covariance_rounded_to_float32():
    """One control reading: the pose covariance has two noise sources, rank 2. Rounded to float32 (another backend's
    FB1), its null pivot is noise; the factor must still reproduce the matrix and stay bounded by its trace."""
    from slamcore.reference.linalg import chol3, sym3

    rng_ = np.random.default_rng(4)
    for _ in range(200):
        J = rng_.normal(0, 0.1, (3, 2))
        S = (J @ np.diag(rng_.uniform(0.1, 1.0, 2)) @ J.T).astype(np.float32).astype(np.float64)
        l00, l10, l11, l20, l21, l22 = chol3(sym3(S))
        L = np.array([[l00, 0, 0], [l10, l11, 0], [l20, l21, l22]])
        tr = np.trace(S)
        assert np.abs(L).max() <= np.sqrt(tr) * 1.001
        assert np.abs(L @ L.T - S).max() <= 2e-6 * tr
