"""Skeleton silhouettes against analytic areas and projections."""

import numpy as np
import pytest

from rfworld.datasets.silhouette import HEAD_RADIUS_M, _capsule, _polygon, skeleton_masks


def _standing(depth_m: float) -> np.ndarray:
    """A standing person [14, 3] [m] at ``depth_m`` in front of the camera (radar frame, the
    camera 1 m above the floor): (x, height above the floor) per keypoint in corpus order."""
    pts = [
        (0.0, 1.65), (0.0, 1.45),  # head, neck
        (-0.2, 1.4), (-0.25, 1.1), (-0.28, 0.85),  # right shoulder, elbow, wrist
        (0.2, 1.4), (0.25, 1.1), (0.28, 0.85),  # left
        (-0.1, 0.9), (-0.1, 0.5), (-0.1, 0.08),  # right hip, knee, ankle
        (0.1, 0.9), (0.1, 0.5), (0.1, 0.08),  # left
    ]  # fmt: skip
    return np.array([[x, depth_m, z - 1.0] for x, z in pts])


def test_capsule_and_polygon_areas_match_geometry():
    m = np.zeros((200, 200), bool)
    _capsule(m, np.array([50.0, 40.0]), np.array([50.0, 140.0]), 10.0)
    assert m.sum() == pytest.approx(2 * 10 * 100 + np.pi * 10**2, rel=0.02)
    q = np.zeros((200, 200), bool)
    _polygon(q, np.array([[20.0, 20.0], [120.0, 20.0], [120.0, 70.0], [20.0, 70.0]]))
    assert q.sum() == 100 * 50
    rev = np.zeros((200, 200), bool)
    _polygon(rev, np.array([[20.0, 70.0], [120.0, 70.0], [120.0, 20.0], [20.0, 20.0]]))
    assert (rev == q).all()


def test_skeleton_masks_cover_the_projected_keypoints_and_scale_with_depth():
    w, h, f = 640, 480, 480.0
    kp = np.stack([_standing(3.0), _standing(6.0)])
    masks = skeleton_masks(kp, np.array([True, True]), w, h, f)
    assert masks.shape == (2, h, w) and masks.dtype == np.uint8
    for p in range(2):
        u = w / 2 + f * kp[p, :, 0] / kp[p, :, 1]
        v = h / 2 - f * kp[p, :, 2] / kp[p, :, 1]
        assert masks[p][v.astype(int), u.astype(int)].all()
    # Twice as far: a quarter of the area (within pixel rounding).
    assert masks[1].sum() / masks[0].sum() == pytest.approx(0.25, rel=0.08)
    # The head disc alone has area pi (f r / d)^2 at least.
    assert masks[0].sum() > np.pi * (f * HEAD_RADIUS_M / 3.0) ** 2
    none = skeleton_masks(kp, np.array([True, False]), w, h, f)
    assert none[1].sum() == 0 and (none[0] == masks[0]).all()


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="keypoints"):
        skeleton_masks(np.zeros((2, 13, 3)), np.ones(2, bool), 64, 48, 50.0)
