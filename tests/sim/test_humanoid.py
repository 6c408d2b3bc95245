import numpy as np
import pytest

from rfworld.datasets.schema import KEYPOINT_NAMES, SKELETON_EDGES
from rfworld.errors import InputError
from rfworld.sim import Humanoid, draw_identity, keypoint_names, shoebox_room, simulate_walk_episode

BONE_TOLERANCE_M = 0.005
FLOOR_TOLERANCE_M = 0.01


def test_keypoints_follow_the_corpus_order():
    assert keypoint_names() == KEYPOINT_NAMES


@pytest.mark.parametrize("stature", [1.5, 1.75, 1.95])
def test_scaled_body_has_the_requested_stature_and_stands_on_the_floor(stature):
    body = Humanoid(stature)
    posed = body.pose(np.zeros(2), 0.3, {})
    z = posed.vertices[:, 2]
    assert z.min() == pytest.approx(0.0, abs=1e-6)
    assert z.max() - z.min() == pytest.approx(stature, abs=0.01)


def test_heading_turns_the_body_left_is_on_the_left():
    body = Humanoid(1.75)
    for heading in (0.0, 1.0, -2.5):
        kp = body.pose(np.zeros(2), heading, {}).keypoints
        left = kp[KEYPOINT_NAMES.index("l_hip")] - kp[KEYPOINT_NAMES.index("r_hip")]
        expected_left = np.array([-np.sin(heading), np.cos(heading)])
        assert left[:2] @ expected_left > 0.9 * np.linalg.norm(left[:2])


def test_bad_stature_is_refused():
    with pytest.raises(InputError, match="stature"):
        Humanoid(3.0)


def test_identities_are_stable_and_distinct():
    assert draw_identity(5, 1) == draw_identity(5, 1)
    people = [draw_identity(i, 1) for i in range(200)]
    bodies = {
        (p.stature_m, p.walk_speed_mps, p.cadence_steps_per_s, p.arm_swing_rad) for p in people
    }
    assert len(bodies) == 200
    assert all(1.5 <= p.stature_m <= 1.95 for p in people)


def test_walk_episode_labels_bones_and_floor():
    room = shoebox_room("r", (5.0, 6.0, 2.7))
    ident = draw_identity(2, 0)
    ep = simulate_walk_episode(room, ident, duration_s=4.0, fps=30, seed=3)
    kp = ep.people[0].keypoints
    assert kp.shape == (120, 14, 3)
    bones = np.stack([np.linalg.norm(kp[:, a] - kp[:, b], axis=-1) for a, b in SKELETON_EDGES], 1)
    np.testing.assert_allclose(bones, bones[:1].repeat(len(bones), 0), atol=BONE_TOLERANCE_M)
    assert ep.people[0].vertices[..., 2].min() >= -FLOOR_TOLERANCE_M
    # Segments tile the episode: stand, then walk.
    acts = ep.actions
    assert acts[0].start_frame == 0 and acts[-1].end_frame == 120
    assert all(a.end_frame == b.start_frame for a, b in zip(acts, acts[1:], strict=False))
    assert [a.action for a in acts[:2]] == ["stand", "walk"]
    walk = acts[1]
    root = kp[:, [8, 11]].mean(1)
    moved = np.linalg.norm(root[walk.end_frame - 1, :2] - root[walk.start_frame, :2])
    assert moved > 1.0
    # The path avoids the table's footprint.
    table = room.furniture[0]
    (x0, y0), (x1, y1) = table.footprint_corners().min(0), table.footprint_corners().max(0)
    inside = (root[:, 0] > x0) & (root[:, 0] < x1) & (root[:, 1] > y0) & (root[:, 1] < y1)
    assert not inside.any()


SKATE_LIMIT_MPS = 0.02
PATH_TOLERANCE_M = 0.35


def test_walking_keeps_the_contact_foot_planted_and_follows_the_path():
    from rfworld.sim.plausibility import contact_foot_skate_mps
    from rfworld.sim.walk import plan_path

    room = shoebox_room("r", (5.0, 6.0, 2.7))
    ident = draw_identity(4, 0)
    ep = simulate_walk_episode(room, ident, duration_s=6.0, fps=30, seed=5)
    person = ep.people[0]
    body = Humanoid(ident.stature_m, shape=ident.shape)
    centers = body.foot_centers_xy(person.vertices)
    low = np.stack([person.vertices[:, m, 2].min(1) for m in body._foot_sides], 1)
    walking = np.zeros(ep.num_frames, bool)
    for a in ep.actions:
        walking[a.start_frame : a.end_frame] |= a.action == "walk"
    skate = contact_foot_skate_mps(centers, low, ep.fps, walking)
    assert np.median(skate) <= SKATE_LIMIT_MPS
    # The body really moves, at a walking pace, and stays near the planned path.
    root = person.keypoints[:, [8, 11]].mean(1)[:, :2]
    speed = np.linalg.norm(np.diff(root, axis=0), axis=1) * ep.fps
    assert 0.6 < np.median(speed[walking[:-1]]) < 2.0
    path = plan_path(room, np.random.default_rng(5))
    dense = np.concatenate(
        [
            a + np.linspace(0, 1, 50)[:, None] * (b - a)
            for a, b in zip(path[:-1], path[1:], strict=True)
        ]
    )
    deviation = np.min(np.linalg.norm(root[walking][:, None] - dense[None], axis=-1), axis=1)
    assert deviation.max() <= PATH_TOLERANCE_M
