"""Trivial baselines against constructions whose answer is known."""

import numpy as np
import pytest

from rfworld.learning.floors import (
    canonical_mean_pose,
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
