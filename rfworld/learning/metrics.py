"""Metrics: pose error [mm] (absolute in the radar frame, root-relative, per joint, people matched
by identity); temporal action detection mAP (ActivityNet); re-identification mAP and CMC."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ROOT_JOINTS = (8, 11)
"""Root = midpoint of r_hip and l_hip."""


def _root(keypoints_m: np.ndarray) -> np.ndarray:
    """Root [N, 3] (mean of ``ROOT_JOINTS``) of keypoints [N, K, 3]."""
    return keypoints_m[:, list(ROOT_JOINTS)].mean(1)


def root_relative(keypoints_m: np.ndarray) -> np.ndarray:
    """Keypoints [N, K, 3] with their root subtracted."""
    return keypoints_m - _root(keypoints_m)[:, None]


def guess_error_mm(test_m: np.ndarray, guess_m: np.ndarray) -> float:
    """Mean root-relative keypoint distance [mm] of root-relative guesses ``guess_m`` (one pose
    [K, 3] for all, or [M, K, 3], [m]) from the poses ``test_m`` [M, K, 3] [m]."""
    return float(np.linalg.norm(root_relative(test_m) - guess_m, axis=-1).mean() * 1000.0)


def mean_pose_error_mm(train_m: np.ndarray, test_m: np.ndarray) -> float:
    """Root-relative error [mm] of always answering the mean root-relative pose of ``train_m``
    [N, 14, 3] [m] on ``test_m`` [M, 14, 3] [m]: the floor a pose model must beat to have learned
    anything about the body's shape.

    Raises:
      ValueError: a bad shape or an empty set.
    """
    train_m, test_m = np.asarray(train_m, np.float64), np.asarray(test_m, np.float64)
    if train_m.ndim != 3 or train_m.shape[1:] != test_m.shape[1:] or train_m.shape[-1] != 3:
        raise ValueError(f"need [N, K, 3] and [M, K, 3] (got {train_m.shape}, {test_m.shape})")
    if not len(train_m) or not len(test_m):
        raise ValueError("mean pose baseline needs keypoints in both sets")
    return guess_error_mm(test_m, root_relative(train_m).mean(0))


@dataclass(frozen=True)
class PoseError:
    """Mean L2 keypoint errors [mm] over valid (frame, person) pairs and the 14 keypoints, and of
    the root alone (``root_mm``: where the body is, whatever its shape)."""

    mean_mm: float
    root_relative_mm: float
    per_joint_mm: tuple[float, ...]
    count: int
    root_mm: float


def pose_error(pred_m: np.ndarray, true_m: np.ndarray, valid: np.ndarray) -> PoseError:
    """Errors of predictions [N, 14, 3] [m] against truth [N, 14, 3] [m] where ``valid`` [N] holds.

    Raises:
      ValueError: shape mismatch or no valid item.
    """
    pred_m, true_m, valid = np.asarray(pred_m), np.asarray(true_m), np.asarray(valid, bool)
    if pred_m.shape != true_m.shape or pred_m.shape[-1] != 3 or valid.shape != pred_m.shape[:1]:
        raise ValueError(
            f"need pred, true [N, K, 3] and valid [N] (got {pred_m.shape}, "
            f"{true_m.shape}, {valid.shape})"
        )
    if not valid.any():
        raise ValueError("no valid (frame, person) to score")
    p, t = pred_m[valid].astype(np.float64), true_m[valid].astype(np.float64)
    err = np.linalg.norm(p - t, axis=-1) * 1000.0
    err_rel = np.linalg.norm(root_relative(p) - root_relative(t), axis=-1) * 1000.0
    err_root = np.linalg.norm(_root(p) - _root(t), axis=-1) * 1000.0
    return PoseError(
        mean_mm=float(err.mean()),
        root_relative_mm=float(err_rel.mean()),
        per_joint_mm=tuple(float(v) for v in err.mean(0)),
        count=int(valid.sum()),
        root_mm=float(err_root.mean()),
    )


def pose_error_by_identity(
    pred_m: np.ndarray,
    pred_ids: np.ndarray,
    true_m: np.ndarray,
    true_ids: np.ndarray,
    present: np.ndarray,
) -> PoseError:
    """Pose error with people matched by identity, whatever their order.

    Args:
      pred_m: [T, P, 14, 3] predictions [m]; pred_ids: [P] their identities.
      true_m: [T, Q, 14, 3] truth [m]; true_ids: [Q]; present: [T, Q] the person is in the frame.
      Every present true person must have a prediction of the same identity.

    Raises:
      ValueError: a present person without a prediction of its identity.
    """
    column = {int(i): k for k, i in enumerate(np.asarray(pred_ids))}
    missing = [int(i) for i in true_ids if int(i) not in column]
    if missing:
        raise ValueError(f"no prediction for identities {missing}")
    order = [column[int(i)] for i in true_ids]
    p = np.asarray(pred_m)[:, order]
    return pose_error(
        p.reshape(-1, *p.shape[2:]),
        np.asarray(true_m).reshape(-1, *p.shape[2:]),
        np.asarray(present, bool).reshape(-1),
    )


# --- Temporal action detection (ActivityNet definition) -------------------------------------


@dataclass(frozen=True)
class Segment:
    """A temporal segment [start, end) in frames of one sequence; ``score`` for detections."""

    sequence: str
    label: int
    start: float
    end: float
    score: float = 1.0


def temporal_iou(a_start, a_end, b_start, b_end) -> np.ndarray:
    """Intersection over union of intervals [start, end) (broadcasting)."""
    inter = np.clip(np.minimum(a_end, b_end) - np.maximum(a_start, b_start), 0, None)
    union = (a_end - a_start) + (b_end - b_start) - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)


def interpolated_ap(tp: np.ndarray, num_gt: int) -> float:
    """All-point interpolated average precision of a ranked list of hits ``tp`` (1 / 0) against
    ``num_gt`` positives: the area under the precision envelope max_{k' >= k} precision(k')
    over recall steps (VOC 2010+ / ActivityNet)."""
    if num_gt == 0:
        return float("nan")
    tp = np.asarray(tp, np.float64)
    if len(tp) == 0:
        return 0.0
    hits = np.cumsum(tp)
    precision = hits / np.arange(1, len(tp) + 1)
    recall = hits / num_gt
    p = np.concatenate([[0.0], precision, [0.0]])
    r = np.concatenate([[0.0], recall, [recall[-1]]])
    for i in range(len(p) - 2, -1, -1):
        p[i] = max(p[i], p[i + 1])
    steps = np.flatnonzero(r[1:] != r[:-1]) + 1
    return float(np.sum((r[steps] - r[steps - 1]) * p[steps]))


def detection_ap(
    detections: list[Segment], truth: list[Segment], label: int, threshold: float
) -> float:
    """AP of one class at temporal IoU ``threshold``.

    Detections of the class are ranked by score (ties keep their input order: a stable sort);
    each one matches the not yet matched ground-truth segment of highest IoU in its sequence if
    that IoU >= threshold (a true positive), else it is a false positive, including duplicates of
    a matched segment and detections in sequences without ground truth. NaN when the class has no
    ground truth.
    """
    dets = sorted((d for d in detections if d.label == label), key=lambda d: -d.score)
    gts: dict[str, list[Segment]] = {}
    for g in truth:
        if g.label == label:
            gts.setdefault(g.sequence, []).append(g)
    num_gt = sum(len(v) for v in gts.values())
    used = {s: np.zeros(len(v), bool) for s, v in gts.items()}
    tp = np.zeros(len(dets))
    for k, d in enumerate(dets):
        cands = gts.get(d.sequence)
        if not cands:
            continue
        iou = temporal_iou(
            d.start, d.end, np.array([g.start for g in cands]), np.array([g.end for g in cands])
        )
        iou = np.where(used[d.sequence], -1.0, iou)
        j = int(np.argmax(iou))
        if iou[j] >= threshold:
            used[d.sequence][j] = True
            tp[k] = 1.0
    return interpolated_ap(tp, num_gt)


def detection_map(
    detections: list[Segment], truth: list[Segment], num_classes: int, threshold: float
) -> tuple[float, list[float]]:
    """mAP over the classes that have ground truth (a class with no detections scores 0), and
    the per-class APs (NaN for classes without ground truth)."""
    aps = [detection_ap(detections, truth, c, threshold) for c in range(num_classes)]
    valid = [a for a in aps if not np.isnan(a)]
    return (float(np.mean(valid)) if valid else float("nan")), aps


def frames_to_segments(
    sequence: str, scores: np.ndarray, background: int | None = None, min_len: int = 1
) -> list[Segment]:
    """Per-frame class scores [T, C] (probabilities) to scored segments: runs of frames whose
    top class is c become a segment of class c scored by its mean probability of c. Frames of the
    ``background`` class, if any, make no segment."""
    top = np.argmax(scores, axis=1)
    out = []
    start = 0
    for t in range(1, len(top) + 1):
        if t == len(top) or top[t] != top[start]:
            c = int(top[start])
            if c != background and t - start >= min_len:
                out.append(Segment(sequence, c, start, t, float(scores[start:t, c].mean())))
            start = t
    return out


# --- Re-identification -----------------------------------------------------------------------


def cosine_distance(query: np.ndarray, gallery: np.ndarray) -> np.ndarray:
    """[Q, G] 1 - cosine similarity of embeddings query [Q, D] and gallery [G, D] (a zero
    embedding is at distance 1 from everything)."""
    q = query / np.maximum(np.linalg.norm(query, axis=1, keepdims=True), 1e-12)
    g = gallery / np.maximum(np.linalg.norm(gallery, axis=1, keepdims=True), 1e-12)
    return 1.0 - q @ g.T


REID_DISTANCES = ("cosine", "euclidean")


@dataclass(frozen=True)
class ReidScore:
    """Re-ID over the queries that have a valid gallery match (others are skipped and counted)."""

    mean_ap: float
    cmc: dict[int, float]
    queries: int
    skipped: int


def reid_scores(
    query: np.ndarray,
    query_ids: np.ndarray,
    query_sessions: np.ndarray,
    gallery: np.ndarray,
    gallery_ids: np.ndarray,
    gallery_sessions: np.ndarray,
    ranks: tuple[int, ...] = (1, 5),
    distance: str = "cosine",
) -> ReidScore:
    """mAP and CMC-k with cosine distance (``distance="euclidean"``: Euclidean, for measurements
    such as bone lengths, where a uniformly larger vector is another person).

    Per query, gallery items of its identity from its own session are dropped (sessions play the
    role of cameras). Queries with no remaining gallery item of their identity are skipped. The
    gallery is ranked by distance with a stable sort that puts, among equal distances, the
    non-matches first (pessimistic: a collapsed encoder cannot score by gallery order). AP is
    the mean of the precision at each hit (not interpolated); CMC-k the share of queries with a
    hit in the top k.
    """
    if distance not in REID_DISTANCES:
        raise ValueError(f"distance must be one of {', '.join(REID_DISTANCES)} (got {distance!r})")
    if distance == "cosine":
        dist = cosine_distance(query, gallery)
    else:
        dist = np.concatenate(  # exact differences (ties stay ties), 256 queries at a time
            [
                np.linalg.norm(query[i : i + 256, None] - gallery[None], axis=-1)
                for i in range(0, len(query), 256)
            ]
            or [np.zeros((0, len(gallery)))]
        ).reshape(len(query), len(gallery))
    aps, hits_at = [], {k: [] for k in ranks}
    skipped = 0
    for i in range(len(query)):
        keep = ~((gallery_ids == query_ids[i]) & (gallery_sessions == query_sessions[i]))
        match = (gallery_ids == query_ids[i])[keep]
        if not match.any():
            skipped += 1
            continue
        d = dist[i][keep]
        order = np.lexsort((match.astype(int), d))  # by distance, then non-matches first
        m = match[order]
        positions = np.flatnonzero(m) + 1
        aps.append(float(np.mean(np.arange(1, len(positions) + 1) / positions)))
        for k in ranks:
            hits_at[k].append(bool(m[:k].any()))
    return ReidScore(
        mean_ap=float(np.mean(aps)) if aps else float("nan"),
        cmc={k: float(np.mean(v)) if v else float("nan") for k, v in hits_at.items()},
        queries=len(aps),
        skipped=skipped,
    )


@dataclass(frozen=True)
class NearestGroupShare:
    """How often an embedding's nearest other-identity neighbour shares the query's group (its
    room, say), beside what a random gallery item would: far above ``chance``, the embedding
    carries the group, not only the person."""

    share: float
    chance: float
    queries: int


def nearest_same_group_share(
    query: np.ndarray,
    query_ids: np.ndarray,
    query_groups: np.ndarray,
    gallery: np.ndarray,
    gallery_ids: np.ndarray,
    gallery_groups: np.ndarray,
) -> NearestGroupShare:
    """Per query, among the gallery items of other identities (a true match never counts), the
    nearest by cosine distance (ties shared equally): the share of queries whose nearest item is
    of their group, against the mean share of those items in the query's group. Queries with no
    other-identity item are left out."""
    dist = cosine_distance(query, gallery)
    shares, chances = [], []
    for i in range(len(query)):
        other = gallery_ids != query_ids[i]
        if not other.any():
            continue
        d, same = dist[i][other], gallery_groups[other] == query_groups[i]
        shares.append(float(same[d <= d.min() + 1e-9].mean()))
        chances.append(float(same.mean()))
    nan = float("nan")
    return NearestGroupShare(
        share=float(np.mean(shares)) if shares else nan,
        chance=float(np.mean(chances)) if chances else nan,
        queries=len(shares),
    )
