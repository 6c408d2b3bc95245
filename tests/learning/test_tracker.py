"""The unsupervised trajectory ROI on synthetic heatmaps with a known mover, the IoU against hand
values, and the cache written by several processes against one."""

import shutil

import numpy as np

from rfworld.datasets.schema import GridSpec, read_manifest
from rfworld.learning.tracker import (
    TrackerConfig,
    box_iou,
    ensure_tracks,
    load_tracks,
    remove_background,
    score_corpus,
    track_sequence,
)

GRIDS = {
    "horizontal": GridSpec.from_dict(
        {"axes": ["depth", "azimuth"], "extent_m": [[0, 8], [-4, 4]], "shape": [48, 48]}
    ),
    "vertical": GridSpec.from_dict(
        {"axes": ["depth", "elevation"], "extent_m": [[0, 8], [-1.6, 2.0]], "shape": [48, 24]}
    ),
}
FPS = 10.0


def _blob(grid: GridSpec, row_m: float, col_m: float, sigma_m: float = 0.25) -> np.ndarray:
    (r0, r1), (c0, c1) = grid.extent_m
    nr, nc = grid.shape
    rows = r0 + (np.arange(nr) + 0.5) * (r1 - r0) / nr
    cols = c0 + (np.arange(nc) + 0.5) * (c1 - c0) / nc
    d2 = (rows[:, None] - row_m) ** 2 + (cols[None, :] - col_m) ** 2
    return np.exp(-d2 / (2 * sigma_m**2))


def _scene(seed=0, walk_s=7.0):
    """100 frames: a mover walks from (-1, 3, 0.3) to (1, 4, 0.3) m in ``walk_s`` and then stands
    still, over static clutter (a bright wall stripe, random pixels) and receiver noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(100) / FPS
    s = np.clip(t / walk_s, 0, 1)[:, None]
    path = np.array([-1.0, 3.0, 0.3]) + s * np.array([2.0, 1.0, 0.0])
    static_h = 1e-12 * rng.random(GRIDS["horizontal"].shape)
    static_h[40:42] += 2e-10  # a wall
    static_v = 1e-12 * rng.random(GRIDS["vertical"].shape)
    h, v = [], []
    for x, y, z in path:
        noise_h = 1e-13 * rng.exponential(size=GRIDS["horizontal"].shape)
        noise_v = 1e-13 * rng.exponential(size=GRIDS["vertical"].shape)
        h.append(static_h + noise_h + 1e-10 * _blob(GRIDS["horizontal"], np.hypot(y, z), x))
        v.append(static_v + noise_v + 1e-10 * _blob(GRIDS["vertical"], np.hypot(x, y), z))
    return np.array(h, np.float32), np.array(v, np.float32), path


def test_background_removal_takes_out_static_clutter():
    h, _, _ = _scene()
    clean = remove_background(h, window=100)
    # The wall stripe (static) vanishes to the noise level; the mover stays.
    assert np.abs(clean[:, 40:42]).max() < 0.05 * np.sqrt(2e-10)
    assert clean.max() > 0.5 * np.sqrt(1e-10)


def test_tracker_follows_the_mover_and_keeps_it_when_it_stops():
    h, v, path = _scene()
    tr = track_sequence(h, v, GRIDS, FPS, TrackerConfig(max_people=2))
    assert tr.active[5:, 0].all()
    err = np.linalg.norm(tr.centers_m[5:, 0, :2] - path[5:, :2], axis=1)
    assert err.mean() < 0.2, err.mean()
    # Standing still for the last 3 s: the track stays on the person.
    assert np.linalg.norm(tr.centers_m[-1, 0] - path[-1]) < 0.3
    # The 1 m x 1 m horizontal box spans 6 x 6 pixels of 1/6 m; the vertical one 6 x 1.5 / 0.15.
    box_h, box_v = tr.boxes_horizontal[50, 0], tr.boxes_vertical[50, 0]
    np.testing.assert_allclose([box_h[2] - box_h[0], box_h[3] - box_h[1]], [6, 6], atol=1e-4)
    np.testing.assert_allclose([box_v[2] - box_v[0], box_v[3] - box_v[1]], [10, 6], atol=1e-4)


def test_box_iou_hand_values():
    a = np.array([0.0, 0.0, 2.0, 2.0])
    assert box_iou(a, np.array([1.0, 1.0, 3.0, 3.0])) == 1 / 7
    assert box_iou(a, a) == 1.0
    assert box_iou(a, np.array([2.0, 0.0, 4.0, 2.0])) == 0.0  # touching edges


def test_parallel_tracking_writes_what_one_process_writes(tiny_corpus, tmp_path):
    ids = [e["id"] for e in read_manifest(tiny_corpus)["sequences"]]
    copies = [tmp_path / "one", tmp_path / "many"]
    for c in copies:
        shutil.copytree(tiny_corpus, c, ignore=shutil.ignore_patterns("tracker"))
    one = ensure_tracks(copies[0], ids, progress=False, workers=1)
    many = ensure_tracks(copies[1], ids, progress=False, workers=2)
    for sid in ids:
        a, b = load_tracks(one / f"{sid}.npz"), load_tracks(many / f"{sid}.npz")
        for field in ("centers_m", "active", "boxes_horizontal", "boxes_vertical"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    stamp = (one / f"{ids[0]}.npz").stat().st_mtime_ns
    ensure_tracks(copies[0], ids, progress=False)  # cached: nothing is tracked again
    assert (one / f"{ids[0]}.npz").stat().st_mtime_ns == stamp
    score = score_corpus(copies[0], None, progress=False)
    assert score["sequences"] == len(ids)
    assert score["any_track"]["person_frames"] > 0
    assert 0 <= score["any_track"]["tracked_fraction"] <= 1
