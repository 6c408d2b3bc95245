"""Trivial baselines ("floors") that a learned model must beat on the same split, from labels alone.

- Pose: the mean root-relative training pose (``metrics.mean_pose_error_mm``); the same mean pose
  expressed in each body's own heading frame and turned to a given heading (the true one: what a
  model that knew only which way each person faces would score; or the direction the person last
  walked in: what the track alone tells); or turned to the true heading's axis without its sign
  (the mean of the pose facing either way: what a model that tells the body's axis but not its
  front from its back can do at best, as a radar that sees a body alike from both sides).
- Action detection: a detector that sees no input and knows only the training split's class
  frequencies and mean segment lengths.
- Re-ID: the expected scores of random embeddings.

Headings are yaw angles [rad] in the radar frame (x right, y boresight, z up) of the direction the
body faces: the horizontal normal of the hip and shoulder lines, pointing forward (``up x right``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfworld.learning.metrics import (
    ROOT_JOINTS,
    Segment,
    detection_map,
    guess_error_mm,
    reid_scores,
    root_relative,
)

RIGHT_LEFT_PAIRS = ((2, 5), (8, 11))
"""(right, left) keypoint pairs whose lines give the heading: shoulders and hips."""

WALKING_SPEED_MPS = 0.5
"""[m/s] a root moving at least this fast (smoothed over ``TRACK_WINDOW_S``) shows its heading."""

TRACK_WINDOW_S = 1.0
"""[s] half-width of the window over which the root's velocity is measured."""


def heading_rad(keypoints_m: np.ndarray) -> np.ndarray:
    """Facing yaw [N] [rad] of keypoints [N, 14, 3] [m]: the forward horizontal normal of the mean
    right-to-left line of shoulders and hips (forward = up x right).

    Raises:
      ValueError: a bad shape.
    """
    k = np.asarray(keypoints_m, np.float64)
    if k.ndim != 3 or k.shape[1:] != (14, 3):
        raise ValueError(f"need keypoints [N, 14, 3] (got {k.shape})")
    right = sum(k[:, r] - k[:, l] for r, l in RIGHT_LEFT_PAIRS)  # [N, 3] pointing to the right
    # up x right = (-right_y, right_x, 0) for up = +z.
    return np.arctan2(right[:, 0], -right[:, 1])


def _rotate_z(points_m: np.ndarray, yaw_rad: np.ndarray) -> np.ndarray:
    """points [N, K, 3] turned by yaw [N] [rad] about +z."""
    c, s = np.cos(yaw_rad)[:, None], np.sin(yaw_rad)[:, None]
    x, y = points_m[..., 0], points_m[..., 1]
    return np.stack([c * x - s * y, s * x + c * y, points_m[..., 2]], -1)


def canonical_mean_pose(train_m: np.ndarray) -> np.ndarray:
    """[14, 3] [m] mean root-relative pose in the body's heading frame (facing +x).

    Raises:
      ValueError: a bad shape or no keypoints.
    """
    train_m = np.asarray(train_m, np.float64)
    if not len(train_m):
        raise ValueError("the heading baseline needs training keypoints")
    rel = root_relative(train_m)
    return _rotate_z(rel, -heading_rad(train_m)).mean(0)


def heading_pose_error_mm(
    train_m: np.ndarray, test_m: np.ndarray, test_heading_rad: np.ndarray
) -> float:
    """Root-relative error [mm] on ``test_m`` [M, 14, 3] [m] of the training split's canonical
    mean pose turned to ``test_heading_rad`` [M] [rad] (NaN entries: the plain mean pose, i.e.
    no heading known for that frame).

    Raises:
      ValueError: a bad shape or an empty set.
    """
    test_m = np.asarray(test_m, np.float64)
    h = np.asarray(test_heading_rad, np.float64)
    if h.shape != test_m.shape[:1] or not len(test_m):
        raise ValueError(f"need one heading per test pose (got {h.shape} for {test_m.shape})")
    guess = _rotate_z(np.broadcast_to(canonical_mean_pose(train_m), test_m.shape), np.nan_to_num(h))
    plain = root_relative(np.asarray(train_m, np.float64)).mean(0)
    guess = np.where(np.isnan(h)[:, None, None], plain, guess)
    return guess_error_mm(test_m, guess)


def axis_known_pose_error_mm(
    train_m: np.ndarray, test_m: np.ndarray, test_heading_rad: np.ndarray
) -> float:
    """Root-relative error [mm] on ``test_m`` [M, 14, 3] [m] of the canonical mean pose turned to
    the axis of ``test_heading_rad`` [M] [rad] with its sign unknown: the mean of the pose turned
    to the heading and to the heading + pi (for two equally likely answers, any point between
    them has the least mean distance; this one is also the least squared).

    Raises:
      ValueError: a bad shape or an empty set.
    """
    test_m = np.asarray(test_m, np.float64)
    h = np.asarray(test_heading_rad, np.float64)
    if h.shape != test_m.shape[:1] or not len(test_m) or not np.isfinite(h).all():
        raise ValueError(
            f"need one finite heading per test pose (got {h.shape} for {test_m.shape})"
        )
    mean = np.broadcast_to(canonical_mean_pose(train_m), test_m.shape)
    guess = 0.5 * (_rotate_z(mean, h) + _rotate_z(mean, h + np.pi))
    return guess_error_mm(test_m, guess)


@dataclass(frozen=True)
class HeadingAgreement:
    """How the heading of predicted poses agrees with the true one (``heading_rad`` of each).

    Attributes:
      median_error_deg: median absolute heading difference [deg] (0-180).
      within_30deg_share: share of poses within 30 deg [0..1].
      reversed_share: share more than 150 deg off [0..1]: front and back taken for each other.
      count: poses compared.
    """

    median_error_deg: float
    within_30deg_share: float
    reversed_share: float
    count: int


def heading_agreement(pred_m: np.ndarray, true_m: np.ndarray) -> HeadingAgreement:
    """The heading agreement of predictions [N, 14, 3] [m] with truth [N, 14, 3] [m].

    Raises:
      ValueError: a bad shape or no pose.
    """
    pred_m, true_m = np.asarray(pred_m), np.asarray(true_m)
    if pred_m.shape != true_m.shape or not len(pred_m):
        raise ValueError(
            f"need pred and true [N, 14, 3] alike (got {pred_m.shape}, {true_m.shape})"
        )
    off = np.degrees(np.abs(np.angle(np.exp(1j * (heading_rad(pred_m) - heading_rad(true_m))))))
    return HeadingAgreement(
        median_error_deg=float(np.median(off)),
        within_30deg_share=float((off < 30.0).mean()),
        reversed_share=float((off > 150.0).mean()),
        count=len(off),
    )


def action_heading_pose_error_mm(
    train_m: np.ndarray,
    train_action: np.ndarray,
    test_m: np.ndarray,
    test_action: np.ndarray,
    test_heading_rad: np.ndarray,
) -> float:
    """Root-relative error [mm] of each action's canonical mean training pose turned to the true
    heading: what a model that knew what each person does and which way they face would score.
    Actions are class indices per pose ([N] and [M]; -1, or a class without training poses, takes
    the mean over every training pose).

    Raises:
      ValueError: a bad shape or an empty set.
    """
    train_m, test_m = np.asarray(train_m, np.float64), np.asarray(test_m, np.float64)
    a_train, a_test = np.asarray(train_action), np.asarray(test_action)
    h = np.asarray(test_heading_rad, np.float64)
    if a_train.shape != train_m.shape[:1] or not (a_test.shape == h.shape == test_m.shape[:1]):
        raise ValueError(
            f"need one action per pose and one heading per test pose (got {a_train.shape} for "
            f"{train_m.shape}, {a_test.shape} and {h.shape} for {test_m.shape})"
        )
    if not len(test_m) or not np.isfinite(h).all():
        raise ValueError("need test poses, each with a finite heading")
    canon = _rotate_z(root_relative(train_m), -heading_rad(train_m))  # [N, 14, 3]
    guess = np.broadcast_to(canon.mean(0), test_m.shape).copy()
    for c in np.unique(a_test):
        mine = a_train == c
        if c >= 0 and mine.any():
            guess[a_test == c] = canon[mine].mean(0)
    guess = _rotate_z(guess, h)
    return guess_error_mm(test_m, guess)


def track_heading_rad(
    keypoints_m: np.ndarray, present: np.ndarray, fps: float, causal: bool = True
) -> np.ndarray:
    """[T, P] heading [rad] that a track alone shows: the direction of the root's velocity where
    it moves at ``WALKING_SPEED_MPS`` or more (measured over ``TRACK_WINDOW_S``, only the past when
    ``causal``), held while the person stands still afterwards; NaN before the first such motion.

    Args:
      keypoints_m: [T, P, 14, 3] [m] of one sequence; present: [T, P] bool; fps: frames/s.
    """
    k = np.asarray(keypoints_m, np.float64)
    root = k[:, :, list(ROOT_JOINTS), :2].mean(2)  # [T, P, 2]
    t_count, people = present.shape
    w = max(1, round(TRACK_WINDOW_S * fps))
    out = np.full((t_count, people), np.nan)
    for p in range(people):
        held = np.nan
        for t in range(t_count):
            if not present[t, p]:
                held = np.nan
                continue
            a, b = max(0, t - w), t if causal else min(t_count - 1, t + w)
            while not present[a, p]:
                a += 1
            while not present[b, p]:
                b -= 1
            if b > a:
                v = (root[b, p] - root[a, p]) * fps / (b - a)
                if np.hypot(*v) >= WALKING_SPEED_MPS:
                    held = float(np.arctan2(v[1], v[0]))
            out[t, p] = held
    return out


def prior_action_map(
    train_class_frames: np.ndarray,
    train_class_segments: np.ndarray,
    people_spans: list[tuple[str, int, int]],
    truth: list[Segment],
    thresholds: tuple[float, ...] = (0.1, 0.5),
) -> dict[float, float]:
    """mAP at each temporal IoU of the detector that sees no input and knows only the training
    split's classes: for every class c, each test person span (sequence key, start, end) is tiled
    into windows of c's mean training segment length, each a detection of c scored by c's share of
    the training frames.

    Args:
      train_class_frames: [C] labelled training frames per class.
      train_class_segments: [C] training segments per class (with the frames, their mean length).
      people_spans: the test person-tracks, each (key, first frame, end frame exclusive); the
        key is the one ``truth`` uses (sequence and person).
      truth: the test ground-truth segments.
    """
    frames = np.asarray(train_class_frames, np.float64)
    segments = np.asarray(train_class_segments, np.float64)
    if frames.shape != segments.shape:
        raise ValueError(
            f"need [C] frames and segments per class (got {frames.shape}, {segments.shape})"
        )
    share = frames / max(frames.sum(), 1.0)
    dets = []
    for c in range(len(frames)):
        if segments[c] == 0:
            continue
        length = max(1, round(frames[c] / segments[c]))
        for key, start, end in people_spans:
            for a in range(start, end, length):
                dets.append(Segment(key, c, a, min(a + length, end), float(share[c])))
    return {th: detection_map(dets, truth, len(frames), th)[0] for th in thresholds}


@dataclass(frozen=True)
class ReidChance:
    """Mean re-ID scores of random embeddings over ``draws`` draws."""

    mean_ap: float
    cmc_1: float
    draws: int


def reid_chance(
    query_ids: np.ndarray,
    query_sessions: np.ndarray,
    gallery_ids: np.ndarray,
    gallery_sessions: np.ndarray,
    draws: int = 20,
    seed: int = 0,
) -> ReidChance:
    """Re-ID mAP and CMC-1 of random Gaussian embeddings (the protocol of ``reid_scores``),
    averaged over ``draws`` seeded draws."""
    rng = np.random.default_rng(seed)
    aps, cmc = [], []
    for _ in range(draws):
        s = reid_scores(
            rng.standard_normal((len(query_ids), 16)),
            np.asarray(query_ids),
            np.asarray(query_sessions),
            rng.standard_normal((len(gallery_ids), 16)),
            np.asarray(gallery_ids),
            np.asarray(gallery_sessions),
            ranks=(1,),
        )
        aps.append(s.mean_ap)
        cmc.append(s.cmc[1])
    return ReidChance(float(np.mean(aps)), float(np.mean(cmc)), draws)
