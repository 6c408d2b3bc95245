"""The unsupervised trajectory ROI on synthetic heatmaps with known movers (one who stops, two who
cross, one with a multipath ghost), the IoU against hand values, the standard scores, and the
cache written by several processes against one."""

import dataclasses
import shutil

import numpy as np

from rfworld.datasets.schema import GridSpec, read_manifest
from rfworld.learning.tracker import (
    RoomFloor,
    TrackerConfig,
    Tracks,
    box_iou,
    ensure_tracks,
    load_tracks,
    micro_motion_power,
    remove_background,
    score_corpus,
    score_tracks,
    track_sequence,
)
from rfworld.learning.tracking.detect import DetectorConfig
from rfworld.learning.tracking.scores import mot_scores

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


def _maps(paths, strengths, rng, frames):
    """Heatmaps [T, ...] of point-like movers (one path [T, 3] each, with a power) over static
    clutter (a bright wall stripe, random pixels) and receiver noise."""
    static_h = 1e-12 * rng.random(GRIDS["horizontal"].shape)
    static_h[40:42] += 2e-10  # a wall
    static_v = 1e-12 * rng.random(GRIDS["vertical"].shape)
    h, v = [], []
    for t in range(frames):
        hh = static_h + 1e-13 * rng.exponential(size=GRIDS["horizontal"].shape)
        vv = static_v + 1e-13 * rng.exponential(size=GRIDS["vertical"].shape)
        for path, power in zip(paths, strengths, strict=True):
            x, y, z = path[t]
            hh = hh + power * _blob(GRIDS["horizontal"], np.hypot(y, z), x)
            vv = vv + power * _blob(GRIDS["vertical"], np.hypot(x, y), z)
        h.append(hh)
        v.append(vv)
    return np.array(h, np.float32), np.array(v, np.float32)


def _scene(seed=0, walk_s=7.0):
    """100 frames: a mover walks from (-1, 3, 0.3) to (1, 4, 0.3) m in ``walk_s`` and then stands
    still."""
    rng = np.random.default_rng(seed)
    t = np.arange(100) / FPS
    s = np.clip(t / walk_s, 0, 1)[:, None]
    path = np.array([-1.0, 3.0, 0.3]) + s * np.array([2.0, 1.0, 0.0])
    h, v = _maps([path], [1e-10], rng, 100)
    return h, v, path


POINT_TARGETS = TrackerConfig(
    detector=DetectorConfig(surface_to_centre_m=0.0), torso_above_hips_m=0.0, max_people=2
)
"""The synthetic movers are points: no body surface before their centre, no torso above it."""


def test_background_removal_takes_out_static_clutter():
    h, _, _ = _scene()
    clean = remove_background(h, window=100)
    # The wall stripe (static) vanishes to the noise level; the mover stays.
    assert np.abs(clean[:, 40:42]).max() < 0.05 * np.sqrt(2e-10)
    assert clean.max() > 0.5 * np.sqrt(1e-10)


def test_tracker_follows_the_mover_and_keeps_it_when_it_stops():
    h, v, path = _scene()
    tr = track_sequence(h, v, GRIDS, FPS, POINT_TARGETS)
    assert tr.active[8:, 0].all() and not tr.active[:, 1].any()  # one track, no ghost
    err = np.linalg.norm(tr.centers_m[8:, 0, :2] - path[8:, :2], axis=1)
    assert err.mean() < 0.15, err.mean()
    # Standing still for the last 3 s: the track stays on the person, at its height.
    assert np.linalg.norm(tr.centers_m[-1, 0] - path[-1]) < 0.2
    assert len(set(tr.track_ids[8:, 0].tolist())) == 1
    # Boxes centred on the track, sized within the configured bounds (plus 1 px of rounding).
    box_h = tr.boxes_horizontal[50, 0]
    px = GRIDS["horizontal"].pixel_size_m()
    centre = GRIDS["horizontal"].to_pixel(
        np.array([np.hypot(*tr.centers_m[50, 0, 1:])]), np.array([tr.centers_m[50, 0, 0]])
    )
    assert np.allclose([(box_h[1] + box_h[3]) / 2, (box_h[0] + box_h[2]) / 2],
                       [centre[0][0], centre[1][0]], atol=1e-3)  # fmt: skip
    lo, hi = POINT_TARGETS.box_width_m
    assert lo / px[1] - 1e-3 <= box_h[2] - box_h[0] <= hi / px[1] + 1e-3
    assert tr.position_cov_m2[50, 0, 0, 0] > 0


def test_micro_motion_is_the_variance_of_a_fluctuating_amplitude():
    # A return whose amplitude swings as a0 + a sin(2 pi t / 8 frames), a window of two periods:
    # the variance a^2 / 2 exactly in the middle; a still pixel has none.
    t = np.arange(64)
    amp = np.full((64, 2, 1), 3.0)
    amp[:, 0, 0] += 0.5 * np.sin(2 * np.pi * t / 8)
    var = micro_motion_power(amp**2, window=16)
    assert np.allclose(var[16:48, 0, 0], 0.5**2 / 2, rtol=1e-9)
    assert np.abs(var[:, 1, 0]).max() < 1e-12


def test_a_person_still_throughout_is_found_by_the_micro_motion():
    # Someone who stands at one place the whole sequence, their return fluctuating by 30 % at
    # 0.5 Hz (breathing, sway): the median holds the return, so without the micro-motion a track
    # is near them only while the swing lifts the return above its median; with it (the default
    # weight) one track stays on them.
    rng = np.random.default_rng(2)
    frames = 100
    path = np.tile([0.5, 3.5, 0.3], (frames, 1))
    swing = (1 + 0.3 * np.sin(2 * np.pi * 0.5 * np.arange(frames) / FPS)) ** 2
    h, v = _maps([path], [1e-10], rng, frames)
    h0, v0 = _maps([path], [0.0], np.random.default_rng(2), frames)
    h = h0 + (h - h0) * swing[:, None, None].astype(np.float32)
    v = v0 + (v - v0) * swing[:, None, None].astype(np.float32)

    def near_share(cfg):
        tr = track_sequence(h, v, GRIDS, FPS, cfg)
        d = np.linalg.norm(tr.centers_m[:, :, :2] - path[:, None, :2], axis=-1)
        return float((np.where(tr.active, d, np.inf).min(1) < 0.3).mean())

    # The variance over one whole period of the swing (2 s) is the same at every frame.
    cfg = dataclasses.replace(POINT_TARGETS, micro_motion_s=2.0)
    without = near_share(dataclasses.replace(cfg, micro_motion_weight=0.0))
    with_it = near_share(cfg)
    assert without < 0.4 and with_it > 0.9, (without, with_it)


def test_two_people_who_cross_keep_their_tracks():
    # Two movers walk across each other's path at different ranges and stay apart by 1 m in
    # range: each keeps one track id throughout.
    rng = np.random.default_rng(4)
    t = np.arange(120) / FPS
    a = np.stack([-1.5 + 0.25 * t, np.full_like(t, 3.0), np.full_like(t, 0.3)], 1)
    b = np.stack([1.5 - 0.25 * t, np.full_like(t, 4.0), np.full_like(t, 0.3)], 1)
    h, v = _maps([a, b], [1e-10, 1e-10], rng, 120)
    tr = track_sequence(h, v, GRIDS, FPS, POINT_TARGETS)
    present = np.ones((120, 2), bool)
    scores = mot_scores(
        [(np.stack([a, b], 1), present, tr.centers_m, tr.active, tr.track_ids)], FPS
    )
    assert scores.idf1 > 0.9 and scores.id_switches == 0, scores
    assert scores.motp_m < 0.15


def test_a_weaker_image_farther_along_the_ray_starts_no_track():
    # A multipath ghost: 10 dB weaker, 1.2 m farther along the person's ray, moving with them.
    rng = np.random.default_rng(5)
    t = np.arange(100) / FPS
    person = np.stack([-0.8 + 0.2 * t, np.full_like(t, 3.0), np.full_like(t, 0.3)], 1)
    ray = person[:, :2] / np.linalg.norm(person[:, :2], axis=1, keepdims=True)
    ghost = person.copy()
    ghost[:, :2] += 1.2 * ray
    h, v = _maps([person, ghost], [1e-10, 1e-11], rng, 100)
    tr = track_sequence(h, v, GRIDS, FPS, POINT_TARGETS)
    assert tr.active[10:, 0].all() and not tr.active[:, 1].any()
    assert np.linalg.norm(tr.centers_m[10:, 0, :2] - person[10:, :2], axis=1).mean() < 0.15


def test_the_room_floor_in_the_radar_frame_by_hand():
    # A 4 x 5 m room, the radar 1 m along its first wall facing into the room (radar +y = room
    # +y): the radar-frame point (x, y) is the room's (1 + x, y).
    room = RoomFloor((4.0, 5.0), np.eye(3), np.array([1.0, 0.0, 1.2]))
    assert room.inside([-0.9, 0.1], 0.0) and room.inside([2.9, 4.9], 0.0)
    assert not room.inside([-1.1, 2.0], 0.0) and not room.inside([0.0, 5.2], 0.0)
    assert room.inside([-1.1, 2.0], 0.2) and not room.inside([-1.3, 2.0], 0.2)
    # Turned 90 deg about the vertical (radar +y along the room's -x, from the wall x = 4):
    turned = RoomFloor.from_manifest(
        {"size_m": [4.0, 5.0, 2.8], "radar_position_m": [4.0, 2.0, 1.2],
         "radar_rotation_world_from_radar": [[0, -1, 0], [1, 0, 0], [0, 0, 1]]}
    )  # fmt: skip
    assert turned.inside([0.0, 3.9], 0.0) and not turned.inside([0.0, 4.1], 0.0)
    # Radar x is the room's y - 2: from -2 to 3 m across.
    assert turned.inside([-1.9, 1.0], 0.0) and not turned.inside([-2.1, 1.0], 0.0)
    assert turned.inside([2.9, 1.0], 0.0) and not turned.inside([3.1, 1.0], 0.0)


def test_a_mirror_image_beyond_a_wall_is_tracked_only_without_the_room():
    # A person walks along x at y = 3 m; a wall at x = 1.4 m (radar frame) mirrors them to 2.8 - x,
    # 3 dB weaker, at another azimuth (so the along-the-ray rule does not apply). With the room's
    # floor plan the image, outside it, starts no track; without it the image is a second track.
    rng = np.random.default_rng(6)
    t = np.arange(100) / FPS
    person = np.stack([-1.0 + 0.2 * t, np.full_like(t, 3.0), np.full_like(t, 0.3)], 1)
    image = person * np.array([-1.0, 1.0, 1.0]) + np.array([2.8, 0.0, 0.0])
    h, v = _maps([person, image], [1e-10, 5e-11], rng, 100)
    room = RoomFloor((2.9, 6.0), np.eye(3), np.array([1.5, 0.0, 1.2]))
    without = track_sequence(h, v, GRIDS, FPS, POINT_TARGETS)
    with_room = track_sequence(h, v, GRIDS, FPS, POINT_TARGETS, room)
    assert without.active[20:, 1].mean() > 0.8
    assert with_room.active[10:, 0].all() and not with_room.active[:, 1].any()
    err = np.linalg.norm(with_room.centers_m[10:, 0, :2] - person[10:, :2], axis=1)
    assert err.mean() < 0.15
    off = dataclasses.replace(POINT_TARGETS, room_margin_m=None)
    assert track_sequence(h, v, GRIDS, FPS, off, room).active[20:, 1].mean() > 0.8


def test_box_iou_hand_values():
    a = np.array([0.0, 0.0, 2.0, 2.0])
    assert box_iou(a, np.array([1.0, 1.0, 3.0, 3.0])) == 1 / 7
    assert box_iou(a, a) == 1.0
    assert box_iou(a, np.array([2.0, 0.0, 4.0, 2.0])) == 0.0  # touching edges


def _score_frame_by_frame(tracks_list, truths, hit_m=0.5):
    """The scores' definition, one person-frame at a time (the brute-force reference)."""
    ious_h, ious_v, errors, hits = [], [], [], []
    for tr, gt in zip(tracks_list, truths, strict=True):
        for t in range(len(gt["present"])):
            act = np.flatnonzero(tr.active[t])
            for person in np.flatnonzero(gt["present"][t]):
                if len(act) == 0:
                    ious_h.append(0.0), ious_v.append(0.0), hits.append(False)
                    continue
                d = np.linalg.norm(tr.centers_m[t, act] - gt["pelvis_m"][t, person], axis=-1)
                k = act[int(np.argmin(d))]
                ious_h.append(float(box_iou(tr.boxes_horizontal[t, k],
                                            gt["boxes_horizontal"][t, person])))  # fmt: skip
                ious_v.append(float(box_iou(tr.boxes_vertical[t, k],
                                            gt["boxes_vertical"][t, person])))  # fmt: skip
                errors.append(float(d.min()))
                hits.append(bool(d.min() < hit_m))
    n = len(hits)
    median = float(np.median(errors + [np.inf] * (n - len(errors))))
    return (np.mean(ious_h), np.mean(ious_v), np.mean(errors), np.mean(hits), n, median)


def _boxes(rng, frames, slots):
    """[frames, slots, 4] random boxes (x0 <= x1, y0 <= y1 from sorted corners)."""
    return np.sort(rng.uniform(0, 20, (frames, slots, 4)), -1).astype(np.float32)


def test_scores_are_those_of_each_person_frame_matched_alone():
    rng = np.random.default_rng(3)
    tracks, truths = [], []
    for frames in (40, 25):
        tracks.append(Tracks(
            rng.normal(0, 1, (frames, 3, 3)).astype(np.float32),
            rng.random((frames, 3)) < 0.5,
            _boxes(rng, frames, 3), _boxes(rng, frames, 3),
            np.zeros((frames, 3), np.int32), np.zeros((frames, 3, 2, 2), np.float32),
        ))  # fmt: skip
        truths.append({
            "pelvis_m": rng.normal(0, 1, (frames, 2, 3)).astype(np.float32),
            "present": rng.random((frames, 2)) < 0.7,
            "boxes_horizontal": _boxes(rng, frames, 2),
            "boxes_vertical": _boxes(rng, frames, 2),
        })  # fmt: skip
    s = score_tracks(tracks, truths)
    got = (s.mean_iou_horizontal, s.mean_iou_vertical, s.center_error_m, s.tracked_fraction,
           s.person_frames, s.median_center_error_m)  # fmt: skip
    assert got == _score_frame_by_frame(tracks, truths)
    assert 0 < s.tracked_fraction < 1 and s.mean_iou_horizontal > 0


def test_parallel_tracking_writes_what_one_process_writes(tiny_corpus, tmp_path):
    ids = [e["id"] for e in read_manifest(tiny_corpus)["sequences"]]
    copies = [tmp_path / "one", tmp_path / "many"]
    for c in copies:
        shutil.copytree(tiny_corpus, c, ignore=shutil.ignore_patterns("tracker"))
    one = ensure_tracks(copies[0], ids, progress=False, workers=1)
    many = ensure_tracks(copies[1], ids, progress=False, workers=2)
    for sid in ids:
        a, b = load_tracks(one / f"{sid}.npz"), load_tracks(many / f"{sid}.npz")
        for field in ("centers_m", "active", "boxes_horizontal", "boxes_vertical", "track_ids"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    stamp = (one / f"{ids[0]}.npz").stat().st_mtime_ns
    ensure_tracks(copies[0], ids, progress=False)  # cached: nothing is tracked again
    assert (one / f"{ids[0]}.npz").stat().st_mtime_ns == stamp
    score = score_corpus(copies[0], None, progress=False)
    assert score["sequences"] == len(ids)
    assert score["any_track"]["person_frames"] > 0
    assert 0 <= score["any_track"]["tracked_fraction"] <= 1
    assert score["any_track"]["idf1"] <= 1 and "mota" in score["any_track"]
    assert set(score["by_people"]) <= {"1", "2", "3"}
