"""Trivial baselines against constructions whose answer is known."""

import numpy as np
import pytest

from rfworld.learning.floors import (
    action_heading_pose_error_mm,
    axis_known_pose_error_mm,
    canonical_mean_pose,
    heading_agreement,
    heading_pose_error_mm,
    heading_rad,
    prior_action_map,
    reid_chance,
    track_heading_rad,
)
from rfworld.learning.metrics import Segment, mean_pose_error_mm, reid_scores


def _body(rng, n):
    """[n, 14, 3] random root-relative bodies facing +x (right side toward -y), hips at the root."""
    k = rng.normal(0, 0.2, (n, 14, 3))
    for r, l in ((2, 5), (8, 11)):  # right joints at -y, left at +y, mirrored
        k[:, r] = k[:, l] * np.array([1, -1, 1])
        k[:, r, 1] = -np.abs(k[:, r, 1]) - 0.1
        k[:, l, 1] = -k[:, r, 1]
    k[:, 8, 0] = k[:, 11, 0] = 0.0
    k[:, 8, 2] = k[:, 11, 2] = 0.0
    return k


def _turn(k, yaw):
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    return np.stack([c * k[..., 0] - s * k[..., 1], s * k[..., 0] + c * k[..., 1], k[..., 2]], -1)


def test_heading_of_a_body_facing_each_axis():
    rng = np.random.default_rng(0)
    k = _body(rng, 4)
    yaw = np.array([0.0, np.pi / 2, np.pi, -np.pi / 2])
    got = heading_rad(_turn(k, yaw))
    assert np.allclose(np.angle(np.exp(1j * (got - yaw))), 0.0, atol=1e-9)


def test_known_heading_recovers_a_rigid_body_exactly_and_the_plain_mean_does_not():
    rng = np.random.default_rng(1)
    one = _body(rng, 1)
    yaw = rng.uniform(-np.pi, np.pi, 200)
    bodies = _turn(np.repeat(one, 200, 0), yaw) + rng.normal(0, 1, (200, 1, 3))  # anywhere
    assert np.allclose(canonical_mean_pose(bodies[:100]), canonical_mean_pose(bodies[:1]))
    assert heading_pose_error_mm(bodies[:100], bodies[100:], yaw[100:]) < 1e-6
    assert mean_pose_error_mm(bodies[:100], bodies[100:]) > 50.0
    # No heading known (NaN) is the plain mean pose.
    none = np.full(100, np.nan)
    assert heading_pose_error_mm(bodies[:100], bodies[100:], none) == pytest.approx(
        mean_pose_error_mm(bodies[:100], bodies[100:])
    )
    with pytest.raises(ValueError):
        heading_pose_error_mm(bodies[:100], bodies[100:], yaw[:3])


def test_axis_floor_of_a_rigid_body_is_its_horizontal_reach_from_the_root():
    # Facing either way along a known axis, the best guess of a rigid body has every joint on the
    # root's vertical line (a half turn negates x and y about it): the error is each joint's
    # horizontal distance from that line.
    rng = np.random.default_rng(2)
    one = _body(rng, 1)
    yaw = rng.uniform(-np.pi, np.pi, 200)
    bodies = _turn(np.repeat(one, 200, 0), yaw) + rng.normal(0, 1, (200, 1, 3))
    rel = one[0] - one[0, [8, 11]].mean(0)
    want = np.hypot(rel[:, 0], rel[:, 1]).mean() * 1000.0
    got = axis_known_pose_error_mm(bodies[:100], bodies[100:], yaw[100:])
    assert got == pytest.approx(want, rel=1e-9)
    assert heading_pose_error_mm(bodies[:100], bodies[100:], yaw[100:]) < got
    with pytest.raises(ValueError):
        axis_known_pose_error_mm(bodies[:100], bodies[100:], np.full(100, np.nan))


def test_action_floor_recovers_one_rigid_pose_per_action():
    # Two actions, each one rigid pose at random headings: knowing the action and the heading
    # gives each pose exactly; an unknown action (-1) takes the mean over both.
    rng = np.random.default_rng(4)
    poses = _body(rng, 2)
    action = np.arange(200) % 2
    yaw = rng.uniform(-np.pi, np.pi, 200)
    bodies = _turn(poses[action], yaw)
    assert action_heading_pose_error_mm(
        bodies[:100], action[:100], bodies[100:], action[100:], yaw[100:]
    ) == pytest.approx(0.0, abs=1e-6)
    blind = action_heading_pose_error_mm(
        bodies[:100], action[:100], bodies[100:], np.full(100, -1), yaw[100:]
    )
    assert blind == pytest.approx(heading_pose_error_mm(bodies[:100], bodies[100:], yaw[100:]))
    assert blind > 10.0
    with pytest.raises(ValueError):
        action_heading_pose_error_mm(
            bodies[:100], action[:5], bodies[100:], action[100:], yaw[100:]
        )


def test_heading_agreement_counts_turned_and_reversed_predictions():
    rng = np.random.default_rng(3)
    true = _turn(_body(rng, 40), rng.uniform(-np.pi, np.pi, 40))
    near = heading_agreement(_turn(true, np.full(40, np.radians(10.0))), true)
    assert near.median_error_deg == pytest.approx(10.0)
    assert (near.within_30deg_share, near.reversed_share, near.count) == (1.0, 0.0, 40)
    half = np.where(np.arange(40) < 10, np.pi, 0.0)  # a quarter of them front for back
    flipped = heading_agreement(_turn(true, half), true)
    assert flipped.reversed_share == pytest.approx(0.25)
    assert flipped.within_30deg_share == pytest.approx(0.75)
    with pytest.raises(ValueError):
        heading_agreement(true[:3], true)


def test_track_heading_follows_the_walk_and_holds_when_standing():
    fps = 10.0
    t = np.arange(60)
    root = np.zeros((60, 2))
    root[:30, 1] = 1.0 * t[:30] / fps  # walk along +y at 1 m/s, then stand
    root[30:, 1] = root[29, 1]
    k = np.zeros((60, 1, 14, 3))
    k[:, 0, :, :2] = root[:, None]
    present = np.ones((60, 1), bool)
    h = track_heading_rad(k, present, fps)
    assert np.isnan(h[0, 0])  # nothing seen yet
    assert np.allclose(h[5:, 0], np.pi / 2)  # walking, then held while standing
    # A second person who is absent, then appears standing: unknown.
    k2 = np.concatenate([k, np.zeros((60, 1, 14, 3))], 1)
    p2 = np.concatenate([present, t[:, None] >= 40], 1)
    assert np.isnan(track_heading_rad(k2, p2, fps)[:, 1]).all()


def test_prior_action_map_matches_by_hand():
    # Class 0: 90 training frames in 3 segments (length 30); class 1: 10 frames in 1 segment.
    truth = [Segment("a#0", 0, 0, 30), Segment("a#0", 1, 30, 40)]
    got = prior_action_map(np.array([90, 10]), np.array([3, 1]), [("a#0", 0, 40)], truth)
    # Class 0 windows [0, 30) and [30, 40): the first hits (IoU 1), the second is a false
    # positive -> AP 1. Class 1 windows of 10: [30, 40) hits -> ranked among 4 equal scores,
    # ties keep their order: hit at rank 4 -> precision 1/4 -> AP 0.25.
    assert got[0.1] == pytest.approx((1.0 + 0.25) / 2)
    with pytest.raises(ValueError):
        prior_action_map(np.array([1, 2]), np.array([1]), [], truth)


def test_reid_chance_is_the_expected_random_score():
    # 10 identities, one query each and 4 gallery items each from other sessions.
    q_ids = np.arange(10)
    g_ids = np.repeat(np.arange(10), 4)
    chance = reid_chance(q_ids, np.zeros(10), g_ids, np.ones(40), draws=400)
    assert chance.cmc_1 == pytest.approx(4 / 40, abs=0.02)
    # A perfect embedding scores 1 under the same protocol, far above chance.
    emb = np.eye(10)
    perfect = reid_scores(emb, q_ids, np.zeros(10), emb[g_ids], g_ids, np.ones(40))
    assert perfect.cmc[1] == 1.0 and chance.mean_ap < 0.5
