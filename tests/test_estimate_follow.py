"""The continuous estimate (`filter.estimate_follow`, slamcore.pose_estimate.BoundedFollow): across a change of
hypothesis it moves at most its bound a step beyond the odometry, the change is an event on /slam/events, and a
run whose bound is never hit is the raw estimate to the last digit."""

import json

import numpy as np
import pytest
from test_foxglove import messages

from slamcore.metrics import max_jump
from slamcore.pose_estimate import BoundedFollow, dominant_cluster

NO_PLOT = ("--set", "output.sinks.plot=false")


def switching_modes(k: int, switch: int) -> tuple[np.ndarray, np.ndarray]:
    """Ten particles, the vehicle standing: five at (0, 0, 0), five at (0, 12, 0.2); the first five hold 0.7 of
    the weight before step `switch`, 0.3 from it on."""
    pose = np.array([[0.0, 0.0, 0.0]] * 5 + [[0.0, 12.0, 0.2]] * 5)
    a = 0.7 if k < switch else 0.3
    return pose, np.log(np.array([a / 5] * 5 + [(1 - a) / 5] * 5))


def test_a_change_of_hypothesis_is_crossed_a_bounded_step_at_a_time():
    follow = BoundedFollow(1.0, np.radians(5.0))
    answers, raws, events = [], [], []
    for k in range(30):
        raw = dominant_cluster(*switching_modes(k, switch=10), link=2.0).pose
        pose, event = follow.follow(raw, np.array([0.0]), np.array([0.0]))
        answers.append(pose), raws.append(raw), events.append(event)
    answers, raws = np.array(answers), np.array(raws)
    dr = np.zeros((30, 3))
    assert max_jump(raws, dr) == pytest.approx(12.0)  # the raw estimate teleports 12 m at step 10
    assert max_jump(answers, dr) <= 1.0 + 1e-12
    # by hand: from step 10 the answer gains 1 m of y a step (y = 1, ..., 11) and 5 deg of heading a step up to
    # 0.2 rad (11.46 deg: 5, 10, then there), x = 0 throughout; at step 21 it is within both bounds
    for i in range(1, 12):
        np.testing.assert_allclose(answers[9 + i], [0.0, float(i), min(np.radians(5.0) * i, 0.2)],
                                   atol=1e-12)
    np.testing.assert_array_equal(answers[:10], raws[:10])
    np.testing.assert_array_equal(answers[21:], raws[21:])  # caught up: the raw estimate, bit for bit
    assert [k for k, e in enumerate(events) if e] == [10]  # one event, at the change
    assert events[10]["jump_m"] == pytest.approx(12.0) and events[10]["jump_deg"] == pytest.approx(np.degrees(0.2))


def test_a_bound_that_is_never_hit_leaves_the_estimate_as_it_is(rng):
    follow = BoundedFollow(1.0, np.radians(10.0))
    pose = np.zeros(3)
    for _ in range(50):
        pose = pose + np.array([0.3, 0.1, 0.02]) + rng.normal(0, 0.05, 3)
        out, event = follow.follow(pose, np.array([0.3]), np.array([0.02]))
        np.testing.assert_array_equal(out, pose)
        assert event is None


def _run(cli, out, *sets: str) -> tuple[dict, str]:
    r = cli("run", "configs/sim.yaml", "--set", "steps=120", *NO_PLOT, *sets, "--out", str(out))
    assert r.returncode == 0, r.stderr
    return json.loads((out / "summary.json").read_text()), (out / "trajectory.tum").read_text()


def test_a_run_is_unchanged_where_the_bound_is_never_hit_and_logs_its_changes_where_it_is(cli, tmp_path):
    plain, traj = _run(cli, tmp_path / "plain")
    followed, traj_followed = _run(cli, tmp_path / "follow", "--set", "filter.estimate_follow=true")
    assert traj_followed == traj and followed["max_jump_m"] == plain["max_jump_m"]
    events = [m for t, m in messages(tmp_path / "follow" / "run.mcap")[1] if t == "/slam/events"]
    assert not events  # the demo's estimate moves a few cm beyond its odometry a step: under 1 m
    # a bound of 5 mm is hit: the answer stays within it, the raw estimate is logged beside it, the changes too
    tight, _ = _run(cli, tmp_path / "tight", "--set", "filter.estimate_follow=true",
                    "--set", "filter.estimate_follow_m=0.005")
    assert tight["max_jump_m"] <= 0.005 + 1e-9 < plain["max_jump_m"]
    msgs = messages(tmp_path / "tight" / "run.mcap")[1]
    events = [json.loads(m.data) for t, m in msgs if t == "/slam/events"]
    assert events and all(e["kind"] == "hypothesis_change" and e["jump_m"] > 0.005 for e in events)
    assert sum(t == "/slam/pose_raw" for t, _ in msgs) == 120
    # summary.json scores the raw estimate as the answer is: exactly the figures of the run without following
    assert tight["hypothesis_changes"] == len(events) and plain["raw_ate_rmse_m"] is None
    for key in ("ate_rmse_m", "ate_se2_aligned_rmse_m", "max_jump_m"):
        assert tight[f"raw_{key}"] == plain[key], key
