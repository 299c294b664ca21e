"""filter.association's order and joint options, and the pose covariance in the gate, against hand-derived values."""

import dataclasses

import numpy as np
import pytest

from slamcore import FilterSpec, ParticleSet, StepInputs
from slamcore.models import DiffDrive, RangeBearing
from slamcore.reference import associate, joint
from slamcore.state import GATED, NEW

QB = np.radians(0.5) ** 2  # bearing variance of the sensor
LM_VAR = 1e-4  # landmark variance along each axis


def two_trees(pose_cov=None, **kw) -> tuple[FilterSpec, ParticleSet]:
    """One particle at the origin facing +x with pose covariance `pose_cov`; trees at range 10, bearings 0 (slot 0)
    and 0.1 rad (slot 1)."""
    meas = RangeBearing(sigma_range=0.1, sigma_bearing_deg=0.5)
    spec = FilterSpec(particles=1, capacity=4, motion=DiffDrive(), measurement=meas, association="ml", **kw)
    st = ParticleSet(1, 4)
    st.set_initial_pose(np.zeros(3))
    st["pose_cov"][0] = np.zeros((3, 3)) if pose_cov is None else pose_cov
    for j, b in enumerate((0.0, 0.1)):
        st["lm_mean"][0, j] = [10 * np.cos(b), 10 * np.sin(b)]
        st["lm_cov"][0, j] = np.eye(2) * LM_VAR
        st["lm_id"][0, j] = j
    return spec, st


def assign(spec, st, bearings) -> list[int]:
    z = np.array([[10.0, b] for b in bearings])
    st.begin_step(len(bearings))
    associate.run(spec, st, StepInputs(0, 0.0, np.zeros((0, 3)), z, None))
    return st["assoc"][0].tolist()


@pytest.mark.parametrize("order,want", [("sequential", [0, 1]), ("best_first", [1, 0])])
def test_best_first_gives_the_closest_pair_first(order, want):
    """Bearings 0.04 and -0.01 at range 10; with R = 0 and equal covariances the likelihood falls with the bearing
    error alone. In observation order the first takes tree 0 (0.04 < 0.06 away) and leaves the second tree 1,
    0.11 away (errors 0.04 + 0.11). Best first, the closest pair (second, tree 0: 0.01) goes first and the first
    observation takes tree 1 (0.06): errors 0.01 + 0.06, the assignment that fits."""
    spec, st = two_trees(new_landmark_p=1e-300, association_order=order)
    assert assign(spec, st, [0.04, -0.01]) == want


def test_best_first_leaves_new_what_is_below_p0():
    spec, st = two_trees(new_landmark_p=1e-3, association_order="best_first")
    assert assign(spec, st, [0.002, 0.5]) == [0, NEW]


def bearing_variance(pose_cov: np.ndarray) -> float:
    """The innovation variance of a bearing on tree 0 (range 10 along +x): H_s's bearing row is (0, -1/10, -1),
    H_m's (0, 1/10), so L_bb = P_yy / 100 + P_tt + LM_VAR / 100 + QB (the range row decouples here)."""
    return pose_cov[1, 1] / 100 + pose_cov[2, 2] + LM_VAR / 100 + QB


def test_the_gate_includes_the_pose_covariance():
    """Known ids with a chi-square gate: a sighting 0.05 rad off tree 0 is an outlier for a certain pose and a match
    for one whose heading is uncertain, at the Mahalanobis distance 0.05^2 / L_bb derived by hand."""
    for pose_cov in (np.zeros((3, 3)), np.diag([0.0, 0.04, 0.0025])):
        maha = 0.05 ** 2 / bearing_variance(pose_cov)
        for gate, want in ((maha * 1.001, 0), (maha * 0.999, GATED - 0)):
            spec, st = two_trees(pose_cov, gate_chi2=gate)
            spec = dataclasses.replace(spec, association="known")
            z = np.array([[10.0, 0.05]])
            st.begin_step(1)
            associate.run(spec, st, StepInputs(0, 0.0, np.zeros((0, 3)), z, np.array([0])))
            assert st["assoc"][0, 0] == want, (pose_cov, gate)
    assert 0.05 ** 2 / bearing_variance(np.zeros((3, 3))) > 9 > 0.05 ** 2 / bearing_variance(np.diag([0, .04, .0025]))


def full_joint_loglik(spec, st, z, slots) -> float:
    """log N(nu; 0, J R J^T + blockdiag(H_m Sigma_j H_m^T + Q)) with the stacked 2(K) x 3 pose Jacobian J: the
    textbook joint compatibility density, built as one matrix."""
    pose, R = st["pose_pred"][0], st["pose_cov"][0]
    nus, Js, blocks = [], [], []
    for k, j in enumerate(slots):
        z_hat, Hs, Hm = spec.measurement.jacobians(pose, st["lm_mean"][0, j])
        nu = z[k] - z_hat
        nu[1] = (nu[1] + np.pi) % (2 * np.pi) - np.pi
        nus.append(nu)
        Js.append(Hs)
        blocks.append(Hm @ st["lm_cov"][0, j] @ Hm.T + spec.measurement.Q)
    J, nu = np.vstack(Js), np.concatenate(nus)
    S = J @ R @ J.T
    for k, b in enumerate(blocks):
        S[2 * k:2 * k + 2, 2 * k:2 * k + 2] += b
    return float(-0.5 * nu @ np.linalg.solve(S, nu) - 0.5 * np.linalg.slogdet(2 * np.pi * S)[1])


@pytest.mark.parametrize("order", ["sequential", "best_first"])
def test_joint_compatibility_resolves_two_close_trees(order):
    """The heading is uncertain (0.1 rad) and both sightings are 0.06 rad left of trees 0 and 1: the robot turned.
    On its own the first sighting is nearer tree 1 (0.04 vs 0.06), so either greedy order gives it tree 1 and the
    second tree 0 (0.16 off); the shared heading error makes (0, 1) the jointly likely pair."""
    spec, st = two_trees(np.diag([0.0, 0.0, 0.01]), new_landmark_p=1e-6, association_order=order)
    bearings = [0.06, 0.16]
    z = np.array([[10.0, b] for b in bearings])
    assert assign(spec, st, bearings) == [1, 0]
    wrong, right = full_joint_loglik(spec, st, z, [1, 0]), full_joint_loglik(spec, st, z, [0, 1])
    hyp = np.array([[[1, 0], [0, 1]]], np.int32)
    assert joint.joint_loglik(spec, st, z, hyp, np.array([0]))[0] == pytest.approx([wrong, right], rel=1e-9)
    assert right > wrong + 50
    assert assign(dataclasses.replace(spec, association_joint=True), st, bearings) == [0, 1]


def test_joint_keeps_the_assignment_when_nothing_is_ambiguous():
    """Sightings each near one tree only (the other below p0) keep their greedy slots under joint."""
    spec, st = two_trees(new_landmark_p=1e-3, association_joint=True)
    assert assign(spec, st, [0.001, 0.099, 0.6]) == [0, 1, NEW]


def test_device_backends_refuse_what_their_kernels_do_not_do(cli):
    pytest.importorskip("pyopencl")
    for key in ("order=best_first", "joint=true"):
        r = cli("run", "configs/sim.yaml", "--set", "backends.association=opencl", "--set",
                "filter.association.method=ml", "--set", f"filter.association.{key}", "--set", "source.steps=3")
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert f"filter.association.{key.split('=')[0]}" in r.stderr and "not implemented on opencl" in r.stderr


def test_joint_is_refused_off_the_range_bearing_path():
    """Joint compatibility exists for the 2-D range-bearing model; the reference refuses it for the camera."""
    from slamcore.models import Camera
    from slamcore.reference.backend import NumpyBackend

    spec = FilterSpec(particles=1, capacity=4, motion=DiffDrive(), measurement=Camera(), association="ml",
                      association_joint=True)
    reason = NumpyBackend().refuses("association", spec)
    assert reason is not None and "filter.association.joint" in reason and "Camera" in reason
    assert NumpyBackend().refuses("association", dataclasses.replace(spec, association_order="best_first",
                                                                     association_joint=False)) is None


@pytest.mark.parametrize("key", ["order=best_first", "joint=true", "descriptor_gate=0.2"])
def test_maximum_likelihood_options_are_refused_under_known_ids(cli, key):
    """Under known ids the options would be silently without effect (a tester's run of sim.yaml with best_first
    gave the plain run's answer, exit 0): the config is refused in one line."""
    r = cli("run", "configs/sim.yaml", "--set", f"filter.association.{key}", "--set", "source.steps=3")
    assert r.returncode == 2 and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert f"'{key.split('=')[0]}'" in r.stderr and "method: ml" in r.stderr
