"""Approximate person silhouettes in a pinhole image, from the 14 corpus keypoints alone.

The corpus keeps no body meshes, so an exporter that must provide segmentation masks draws each
person as a body of simple solids seen by the camera: a capsule (a segment thickened by a radius)
around every limb bone, a filled quadrilateral between the shoulders and the hips, and a disc at
the head. Radii [m] are typical adult values (``LIMB_RADIUS_M``); a radius in pixels is
focal length x radius / depth at the bone's mid-point. This is an approximation of a silhouette,
not a rendering (no clothing, hands or feet; people do not occlude each other).

Keypoint indices follow ``rfworld.datasets.schema.KEYPOINT_NAMES``: 0 head, 1 neck, 2-4 right
shoulder, elbow, wrist, 5-7 left, 8-10 right hip, knee, ankle, 11-13 left.
"""

from __future__ import annotations

import numpy as np

HEAD_RADIUS_M = 0.11
"""Radius [m] of the head disc."""

LIMB_RADIUS_M: dict[tuple[int, int], float] = {
    (0, 1): 0.06,  # head-neck
    (1, 2): 0.06,  # neck-shoulders
    (1, 5): 0.06,
    (2, 3): 0.05,  # upper arms
    (5, 6): 0.05,
    (3, 4): 0.04,  # forearms
    (6, 7): 0.04,
    (8, 9): 0.08,  # thighs
    (11, 12): 0.08,
    (9, 10): 0.06,  # shanks
    (12, 13): 0.06,
    (2, 8): 0.06,  # torso sides
    (5, 11): 0.06,
    (8, 11): 0.06,  # hips
}
"""Capsule radius [m] per bone (keypoint index pairs)."""

TORSO = (2, 5, 11, 8)
"""The torso quadrilateral: right shoulder, left shoulder, left hip, right hip."""


def _capsule(mask: np.ndarray, a: np.ndarray, b: np.ndarray, radius_px: float) -> None:
    """Sets the pixels of ``mask`` [H, W] whose centre lies within ``radius_px`` of segment a-b
    (pixel coordinates (u, v) [px], pixel (i, j) centred at (j + 0.5, i + 0.5))."""
    h, w = mask.shape
    lo = np.floor(np.minimum(a, b) - radius_px).astype(int)
    hi = np.ceil(np.maximum(a, b) + radius_px).astype(int)
    u0, v0 = max(lo[0], 0), max(lo[1], 0)
    u1, v1 = min(hi[0], w), min(hi[1], h)
    if u0 >= u1 or v0 >= v1:
        return
    u, v = np.meshgrid(np.arange(u0, u1) + 0.5, np.arange(v0, v1) + 0.5)
    d = b - a
    length2 = float(d @ d)
    t = 0.0 if length2 == 0 else np.clip(((u - a[0]) * d[0] + (v - a[1]) * d[1]) / length2, 0, 1)
    dist2 = (u - a[0] - t * d[0]) ** 2 + (v - a[1] - t * d[1]) ** 2
    mask[v0:v1, u0:u1] |= dist2 <= radius_px**2


def _polygon(mask: np.ndarray, corners: np.ndarray) -> None:
    """Sets the pixels of ``mask`` whose centre lies inside the convex polygon ``corners`` [n, 2]
    (either winding)."""
    h, w = mask.shape
    lo = np.floor(corners.min(0)).astype(int)
    hi = np.ceil(corners.max(0)).astype(int)
    u0, v0, u1, v1 = max(lo[0], 0), max(lo[1], 0), min(hi[0], w), min(hi[1], h)
    if u0 >= u1 or v0 >= v1:
        return
    u, v = np.meshgrid(np.arange(u0, u1) + 0.5, np.arange(v0, v1) + 0.5)
    sides = []
    for k in range(len(corners)):
        p, q = corners[k], corners[(k + 1) % len(corners)]
        sides.append((q[0] - p[0]) * (v - p[1]) - (q[1] - p[1]) * (u - p[0]))
    sides = np.stack(sides)
    mask[v0:v1, u0:u1] |= (sides >= 0).all(0) | (sides <= 0).all(0)


def skeleton_masks(
    keypoints_m: np.ndarray,
    present: np.ndarray,
    width: int,
    height: int,
    focal_px: float,
) -> np.ndarray:
    """[P, height, width] uint8 silhouettes (1 inside) of P people in a pinhole image.

    Args:
      keypoints_m: [P, 14, 3] keypoints [m] in the radar frame (x right, y boresight, z up).
      present: [P] bool; an absent person's mask is empty.
      width, height: image size [px]; focal_px: focal length [px]. The camera sits at the origin
        looking along +y, image u along +x and v along -z, the principal point at the centre.

    Raises:
      ValueError: keypoints not [P, 14, 3] or ``present`` not [P].
    """
    kp = np.asarray(keypoints_m, np.float64)
    present = np.asarray(present, bool)
    if kp.ndim != 3 or kp.shape[1:] != (14, 3) or present.shape != kp.shape[:1]:
        raise ValueError(
            f"need keypoints [P, 14, 3] and present [P] (got {kp.shape}, {present.shape})"
        )
    out = np.zeros((len(kp), height, width), bool)
    for p in np.flatnonzero(present):
        depth = kp[p, :, 1]
        if (depth <= 0.05).any():
            continue  # a person at or behind the camera plane has no silhouette
        uv = np.stack(
            [
                width / 2 + focal_px * kp[p, :, 0] / depth,
                height / 2 - focal_px * kp[p, :, 2] / depth,
            ],
            axis=-1,
        )
        _polygon(out[p], uv[list(TORSO)])
        for (i, j), r in LIMB_RADIUS_M.items():
            _capsule(out[p], uv[i], uv[j], focal_px * r / ((depth[i] + depth[j]) / 2))
        _capsule(out[p], uv[0], uv[0], focal_px * HEAD_RADIUS_M / depth[0])
    return out.astype(np.uint8)
