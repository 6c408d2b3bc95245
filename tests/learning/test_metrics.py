"""Metrics by hand on tiny cases, and against independent brute-force computations."""

import numpy as np
import pytest

from rfworld.learning.metrics import (
    Segment,
    detection_ap,
    detection_map,
    frames_to_segments,
    interpolated_ap,
    mean_pose_error_mm,
    nearest_same_group_share,
    pose_error,
    pose_error_by_identity,
    reid_scores,
    temporal_iou,
)


def test_interpolated_ap_by_hand():
    # Hits at ranks 1 and 3 of 2 positives: precision 1 at recall 0.5, 2/3 at recall 1.
    assert interpolated_ap([1, 0, 1], 2) == pytest.approx(0.5 * 1 + 0.5 * 2 / 3)
    assert interpolated_ap([0, 1], 1) == pytest.approx(0.5)
    assert interpolated_ap([], 3) == 0.0 and np.isnan(interpolated_ap([1], 0))
    # Missed positives cap the recall: one hit of 4 positives.
    assert interpolated_ap([1], 4) == pytest.approx(0.25)


def _brute_ap(tp, num_gt, grid=20001):
    tp = np.asarray(tp, float)
    hits = np.cumsum(tp)
    precision, recall = hits / np.arange(1, len(tp) + 1), hits / num_gt
    r = np.linspace(0, 1, grid)[1:]
    env = [precision[recall >= x].max() if (recall >= x).any() else 0.0 for x in r]
    return float(np.mean(env))


@pytest.mark.parametrize("seed", range(5))
def test_interpolated_ap_matches_the_integral_of_the_precision_envelope(seed):
    rng = np.random.default_rng(seed)
    tp = (rng.random(30) < 0.4).astype(int)
    num_gt = int(tp.sum()) + int(rng.integers(0, 4))
    if num_gt == 0:
        num_gt = 1
    assert interpolated_ap(tp, num_gt) == pytest.approx(_brute_ap(tp, num_gt), abs=2e-4)


def test_temporal_iou():
    assert temporal_iou(0, 10, 5, 15) == pytest.approx(5 / 15)
    assert temporal_iou(0, 10, 10, 20) == 0.0
    assert temporal_iou(2, 4, 0, 10) == pytest.approx(0.2)


def test_detection_ap_duplicates_ties_and_sequences_without_truth():
    truth = [Segment("a", 0, 0, 10), Segment("a", 0, 20, 30)]
    dets = [
        Segment("a", 0, 0, 10, 0.9),  # TP
        Segment("a", 0, 1, 10, 0.8),  # duplicate of the matched segment: FP
        Segment("b", 0, 0, 10, 0.7),  # a sequence without ground truth: FP
        Segment("a", 0, 20, 29, 0.6),  # TP
    ]
    # Ranked hits [1, 0, 0, 1] of 2: precision 1 at recall 0.5, 0.5 at recall 1.
    assert detection_ap(dets, truth, 0, 0.5) == pytest.approx(0.5 + 0.5 * 0.5)
    # Ties keep the input order (stable): the FP listed first ranks first.
    tied = [Segment("b", 0, 0, 5, 0.5), Segment("a", 0, 0, 10, 0.5)]
    assert detection_ap(tied, truth[:1], 0, 0.5) == pytest.approx(0.5)
    # Each detection takes the unmatched segment of highest IoU.
    overlap = [Segment("a", 0, 0, 25, 0.9), Segment("a", 0, 18, 30, 0.8)]
    assert detection_ap(overlap, truth, 0, 0.1) == pytest.approx(1.0)


def test_detection_map_skips_classes_without_truth_and_zeroes_undetected_ones():
    truth = [Segment("a", 0, 0, 10), Segment("a", 2, 0, 10)]
    dets = [Segment("a", 0, 0, 10, 1.0), Segment("a", 1, 0, 10, 1.0)]
    m, aps = detection_map(dets, truth, 3, 0.5)
    assert aps[0] == 1.0 and np.isnan(aps[1]) and aps[2] == 0.0
    assert m == pytest.approx(0.5)


def _brute_detection_ap(dets, truth, label, thr):
    """Independent: explicit greedy matching over index lists, AP from the envelope integral."""
    order = sorted(range(len(dets)), key=lambda i: (-dets[i].score, i))
    order = [i for i in order if dets[i].label == label]
    gt = [k for k, g in enumerate(truth) if g.label == label]
    taken = set()
    tp = []
    for i in order:
        d = dets[i]
        best, best_iou = None, -1.0
        for k in gt:
            g = truth[k]
            if g.sequence != d.sequence or k in taken:
                continue
            inter = max(0.0, min(d.end, g.end) - max(d.start, g.start))
            iou = inter / ((d.end - d.start) + (g.end - g.start) - inter)
            if iou > best_iou:
                best, best_iou = k, iou
        if best is not None and best_iou >= thr:
            taken.add(best)
            tp.append(1)
        else:
            tp.append(0)
    if not gt:
        return float("nan")
    return _brute_ap(tp, len(gt)) if tp else 0.0


@pytest.mark.parametrize("seed", range(6))
def test_detection_ap_matches_brute_force_on_random_segments(seed):
    rng = np.random.default_rng(seed)

    def seg(score=True):
        s = float(rng.integers(0, 80))
        return Segment(
            str(rng.integers(0, 3)),
            int(rng.integers(0, 2)),
            s,
            s + float(rng.integers(3, 30)),
            float(rng.random()) if score else 1.0,
        )

    truth = [seg(False) for _ in range(12)]
    dets = [seg() for _ in range(25)]
    for thr in (0.1, 0.5):
        for c in (0, 1):
            got, want = detection_ap(dets, truth, c, thr), _brute_detection_ap(dets, truth, c, thr)
            assert (np.isnan(got) and np.isnan(want)) or got == pytest.approx(want, abs=2e-4)


def test_frames_to_segments():
    scores = np.array([[0.9, 0.1], [0.8, 0.2], [0.3, 0.7], [0.2, 0.8], [0.6, 0.4]])
    segs = frames_to_segments("s", scores, background=None)
    assert [(s.label, s.start, s.end) for s in segs] == [(0, 0, 2), (1, 2, 4), (0, 4, 5)]
    assert segs[1].score == pytest.approx(0.75)
    assert [s.label for s in frames_to_segments("s", scores, background=0)] == [1]


def test_reid_by_hand_same_session_dropped_and_pessimistic_ties():
    q = np.array([[1.0, 0.0]])
    g = np.array([[1.0, 0.0], [0.9, 0.1], [0.0, 1.0]])
    ids, sessions = np.array([1, 2, 1]), np.array(["A", "B", "B"])
    r = reid_scores(q, np.array([1]), np.array(["A"]), g, ids, sessions)
    # Gallery item 0 (same identity, same session) is dropped; the match ranks second.
    assert r.cmc[1] == 0.0 and r.cmc[5] == 1.0 and r.mean_ap == pytest.approx(0.5)
    # Equal distances: the non-match ranks first.
    tie = reid_scores(
        q,
        np.array([1]),
        np.array(["A"]),
        np.array([[1.0, 0.0], [1.0, 0.0]]),
        np.array([1, 2]),
        np.array(["B", "B"]),
    )
    assert tie.cmc[1] == 0.0 and tie.mean_ap == pytest.approx(0.5)
    # Euclidean distance tells a uniformly larger vector apart; cosine distance does not.
    big = dict(query_ids=np.array([1]), query_sessions=np.array(["A"]),
               gallery=np.array([[2.0, 0.0], [1.1, 0.0]]), gallery_ids=np.array([2, 1]),
               gallery_sessions=np.array(["B", "B"]))  # fmt: skip
    assert reid_scores(q, **big).cmc[1] == 0.0
    assert reid_scores(q, **big, distance="euclidean").cmc[1] == 1.0
    with pytest.raises(ValueError, match="distance must be one of cosine, euclidean"):
        reid_scores(q, **big, distance="l1")
    # A query without a valid match is skipped.
    none = reid_scores(q, np.array([7]), np.array(["A"]), g, ids, sessions)
    assert none.queries == 0 and none.skipped == 1


@pytest.mark.parametrize("distance", ["cosine", "euclidean"])
@pytest.mark.parametrize("seed", range(4))
def test_reid_matches_brute_force(seed, distance):
    rng = np.random.default_rng(seed)
    q, g = rng.normal(size=(15, 4)).round(1), rng.normal(size=(40, 4)).round(1)
    qi, gi = rng.integers(0, 6, 15), rng.integers(0, 6, 40)
    qs, gs = rng.integers(0, 3, 15), rng.integers(0, 3, 40)
    got = reid_scores(q, qi, qs, g, gi, gs, distance=distance)
    aps, top1, top5 = [], [], []
    for i in range(len(q)):
        items = []
        for j in range(len(g)):
            if gi[j] == qi[i] and gs[j] == qs[i]:
                continue
            cos = q[i] @ g[j] / (np.linalg.norm(q[i]) * np.linalg.norm(g[j]))
            d = 1 - cos if distance == "cosine" else np.linalg.norm(q[i] - g[j])
            items.append((d, gi[j] == qi[i]))
        if not any(m for _, m in items):
            continue
        ranked = [m for _, m in sorted(items, key=lambda x: (x[0], x[1]))]
        hits = [k + 1 for k, m in enumerate(ranked) if m]
        aps.append(np.mean([(n + 1) / pos for n, pos in enumerate(hits)]))
        top1.append(ranked[0])
        top5.append(any(ranked[:5]))
    assert got.mean_ap == pytest.approx(np.mean(aps))
    assert got.cmc[1] == pytest.approx(np.mean(top1)) and got.cmc[5] == pytest.approx(np.mean(top5))


def test_pose_error_is_invariant_to_the_order_of_people_and_skips_absent_frames():
    rng = np.random.default_rng(0)
    true = rng.normal(size=(4, 2, 14, 3))
    pred = true + 0.01
    pred[2, 1] += 5.0  # a wild prediction where person 1 is absent
    present = np.array([[True, True], [True, True], [True, False], [True, True]])
    ids = np.array([10, 20])
    a = pose_error_by_identity(pred, ids, true, ids, present)
    b = pose_error_by_identity(pred[:, ::-1], ids[::-1], true, ids, present)
    assert a.mean_mm == pytest.approx(b.mean_mm) == pytest.approx(np.sqrt(3) * 10)
    assert a.count == 7
    with pytest.raises(ValueError, match="no prediction"):
        pose_error_by_identity(pred, np.array([10, 30]), true, ids, present)


def test_mean_pose_baseline_by_hand_and_against_pose_error():
    """Two training poses whose root-relative mean is known; the baseline is translation-invariant
    and equals pose_error's root-relative error of the mean pose placed anywhere."""
    base = np.zeros((14, 3))
    base[:, 2] = np.linspace(-0.9, 0.8, 14)
    base[[8, 11], 2] = 0.0  # hips at the root
    train = np.stack([base, base * 1.2]) + np.array([[[1.0, 2.0, 0.0]], [[-3.0, 0.5, 1.0]]])
    test = (base * 1.1)[None] + np.array([[[0.3, 0.0, 0.0]]])
    # Mean root-relative pose = 1.1 * base, so the baseline is exact on this test pose.
    assert mean_pose_error_mm(train, test) == pytest.approx(0.0, abs=1e-9)
    rng = np.random.default_rng(1)
    train, test = rng.normal(size=(20, 14, 3)), rng.normal(size=(7, 14, 3))
    roots = test[:, [8, 11]].mean(1, keepdims=True)
    mean = (train - train[:, [8, 11]].mean(1, keepdims=True)).mean(0)
    brute = pose_error(mean + roots + 5.0, test, np.ones(7, bool)).root_relative_mm
    assert mean_pose_error_mm(train, test) == pytest.approx(brute)
    with pytest.raises(ValueError, match="both sets"):
        mean_pose_error_mm(train, test[:0])


def test_nearest_same_group_share_by_hand():
    # Two queries; the gallery: identities 1, 2, 3 in rooms A, A, B.
    gallery = np.array([[1.0, 0.0], [0.9, 0.1], [0.0, 1.0]])
    g_ids, g_rooms = np.array([1, 2, 3]), np.array(["A", "A", "B"])
    query = np.array([[1.0, 0.0], [0.0, 1.0]])
    q_ids, q_rooms = np.array([1, 9]), np.array(["B", "B"])
    got = nearest_same_group_share(query, q_ids, q_rooms, gallery, g_ids, g_rooms)
    # Query 1 skips its own identity: nearest other is identity 2 (room A, not B): 0. Query 9:
    # identity 3 in room B: 1. Chance: B holds 1 of the 2 others, then 1 of 3.
    assert (got.share, got.queries) == (0.5, 2)
    assert got.chance == pytest.approx((1 / 2 + 1 / 3) / 2)
    # A collapsed embedding shares its ties: the share is the chance.
    flat = nearest_same_group_share(
        np.ones((2, 2)), q_ids, q_rooms, np.ones((3, 2)), g_ids, g_rooms
    )
    assert flat.share == pytest.approx(flat.chance)
    alone = nearest_same_group_share(query[:1], q_ids[:1], q_rooms[:1], gallery[:1], g_ids[:1],
                                     g_rooms[:1])  # fmt: skip
    assert alone.queries == 0 and np.isnan(alone.share)
