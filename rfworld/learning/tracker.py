"""The trajectory ROI without labels (TGUL section 5.1): background removal, motion, tracking, boxes.

1. Each heatmap pixel's amplitude (sqrt of power) has its median over a long window
   (``background_s``) removed, which takes out static reflections. Amplitude rather than log power:
   in the log, noise-floor pixels fluctuate by several dB and swamp the differences.
2. Motion: the absolute difference of consecutive background-removed frames, averaged over
   ``motion_s``; the detection map is motion plus the magnitude of the background-removed frame,
   blurred over ``blur_m``.
3. Detection: in the horizontal view (depth x azimuth), up to ``max_people`` peaks of the detection
   map that stand ``threshold`` robust deviations (median absolute deviation) above its median, at
   least ``separation_m`` apart. The elevation comes from the vertical view's motion in the depth band of
   the detection.
4. Tracking: detections join the nearest track within ``gate_m``; a track without a detection keeps
   its last position (a person who stops stays where they stopped); new tracks start from
   unmatched detections. At the end the track slots are ordered by their summed detection
   strength, so slot 0 is the most visible mover (the one pretraining uses).
5. Boxes: ``box_width_m`` x ``box_width_m`` (azimuth x depth) on the horizontal heatmap and
   ``box_width_m`` x ``box_height_m`` (depth x elevation) on the vertical one, centred on the track.

All positions are in the radar frame [m]: a track at (x, y, z) appears at horizontal depth
sqrt(y^2 + z^2) and azimuth x, and at vertical depth sqrt(x^2 + y^2) and elevation z.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path

import h5py
import numpy as np
from tqdm import tqdm

from rfworld.datasets.atomic import atomic_write, atomic_write_json
from rfworld.datasets.schema import GridSpec, manifest_grids, read_manifest, read_split
from rfworld.datasets.sequence import open_sequence, read_power
from rfworld.errors import InputError


@dataclass(frozen=True)
class TrackerConfig:
    """Parameters of the unsupervised ROI (units in the names)."""

    background_s: float = 10.0
    motion_s: float = 0.2
    blur_m: float = 0.2
    threshold: float = 6.0
    separation_m: float = 0.9
    gate_m: float = 0.8
    max_people: int = 3
    box_width_m: float = 1.0
    box_height_m: float = 1.5
    chest_height_m: float = 0.0

    def validated(self) -> TrackerConfig:
        for name, value in asdict(self).items():
            if name != "chest_height_m" and not value > 0:
                raise InputError(f"tracker {name} must be > 0 (got {value})")
        return self

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Tracks:
    """Tracker output for one sequence (T frames, P track slots).

    Attributes:
      centers_m: [T, P, 3] float32 track positions [m], radar frame.
      active: [T, P] bool, the track exists at that frame.
      boxes_horizontal: [T, P, 4] float32 (x0, y0, x1, y1) horizontal-grid pixels.
      boxes_vertical: [T, P, 4] float32 vertical-grid pixels.
    """

    centers_m: np.ndarray
    active: np.ndarray
    boxes_horizontal: np.ndarray
    boxes_vertical: np.ndarray


def remove_background(power_w: np.ndarray, window: int) -> np.ndarray:
    """[T, H, W] amplitude [sqrt(W)] with each pixel's median over blocks of ``window`` frames
    removed."""
    x = np.sqrt(power_w.astype(np.float64))
    out = np.empty_like(x)
    t = len(x)
    for start in range(0, t, window):
        stop = min(t, start + window)
        if stop - start < window // 2 and start > 0:
            lo = max(0, stop - window)  # a short last block uses the full window before it
        else:
            lo = start
        out[start:stop] = x[start:stop] - np.median(x[lo:stop], axis=0)
    return out


def _box_filter(x: np.ndarray, size: int, axis: int) -> np.ndarray:
    if size <= 1:
        return x
    kernel = np.ones(size) / size
    pad = [(0, 0)] * x.ndim
    pad[axis] = (size // 2, size - 1 - size // 2)
    xp = np.pad(x, pad, mode="edge")
    return np.apply_along_axis(lambda v: np.convolve(v, kernel, mode="valid"), axis, xp)


def motion_map(background_removed: np.ndarray, frames: int, blur_px: tuple[int, int]) -> np.ndarray:
    """[T, H, W] detection map: the absolute frame difference averaged over ``frames`` (frame 0
    copies frame 1) plus the background-removed magnitude, blurred over ``blur_px``."""
    d = np.abs(np.diff(background_removed, axis=0, prepend=background_removed[:1]))
    d[0] = d[1] if len(d) > 1 else 0.0
    d = _box_filter(d, frames, 0) + np.abs(background_removed)
    d = _box_filter(d, blur_px[0], 1)
    return _box_filter(d, blur_px[1], 2)


def _centres(grid: GridSpec) -> tuple[np.ndarray, np.ndarray]:
    (r0, r1), (c0, c1) = grid.extent_m
    nr, nc = grid.shape
    return r0 + (np.arange(nr) + 0.5) * (r1 - r0) / nr, c0 + (np.arange(nc) + 0.5) * (c1 - c0) / nc


def _peaks(m: np.ndarray, rows_m, cols_m, floor: float, count: int, separation_m: float):
    """Up to ``count`` (depth, cross) [m] maxima of m above ``floor``, ``separation_m`` apart."""
    found = []
    work = m.copy()
    rr, cc = np.meshgrid(rows_m, cols_m, indexing="ij")
    for _ in range(count):
        k = int(np.argmax(work))
        i, j = np.unravel_index(k, work.shape)
        if work[i, j] <= floor:
            break
        found.append((rows_m[i], cols_m[j], float(work[i, j])))
        work[np.hypot(rr - rows_m[i], cc - cols_m[j]) < separation_m] = -np.inf
    return found


def _box(center_row_m, center_col_m, rows_span_m, cols_span_m, grid: GridSpec) -> np.ndarray:
    r, c = grid.to_pixel(
        np.array([center_row_m - rows_span_m / 2, center_row_m + rows_span_m / 2]),
        np.array([center_col_m - cols_span_m / 2, center_col_m + cols_span_m / 2]),
    )
    nr, nc = grid.shape
    return np.array(
        [np.clip(c[0], 0, nc), np.clip(r[0], 0, nr), np.clip(c[1], 0, nc), np.clip(r[1], 0, nr)],
        np.float32,
    )


def track_sequence(
    horizontal_w: np.ndarray,
    vertical_w: np.ndarray,
    grids: dict[str, GridSpec],
    fps: float,
    config: TrackerConfig | None = None,
) -> Tracks:
    """Tracks the movers of one sequence from its heatmaps alone.

    Args:
      horizontal_w: [T, depth, azimuth] power [W]; vertical_w: [T, depth, elevation].
      grids: the corpus grids by view; fps: frame rate [1/s]; config: parameters.
    """
    cfg = (config or TrackerConfig()).validated()
    gh, gv = grids["horizontal"], grids["vertical"]
    window = max(2, int(round(cfg.background_s * fps)))
    steps = [gh.pixel_size_m(), gv.pixel_size_m()]
    blur = [tuple(max(1, int(round(cfg.blur_m / s))) for s in step) for step in steps]
    mh = motion_map(
        remove_background(horizontal_w, window), max(1, round(cfg.motion_s * fps)), blur[0]
    )
    mv = motion_map(
        remove_background(vertical_w, window), max(1, round(cfg.motion_s * fps)), blur[1]
    )
    rows_h, cols_h = _centres(gh)
    rows_v, cols_v = _centres(gv)
    t_count, p = len(mh), cfg.max_people
    centers = np.zeros((t_count, p, 3), np.float32)
    active = np.zeros((t_count, p), bool)
    boxes_h = np.zeros((t_count, p, 4), np.float32)
    boxes_v = np.zeros((t_count, p, 4), np.float32)
    tracks: list[np.ndarray | None] = [None] * p
    strength = np.zeros(p)
    for t in range(t_count):
        m = mh[t]
        med = float(np.median(m))
        mad = float(np.median(np.abs(m - med))) + 1e-12
        dets = []
        strengths = []
        for depth_h, x, score in _peaks(
            m, rows_h, cols_h, med + cfg.threshold * mad, p, cfg.separation_m
        ):
            strengths.append(score)
            band = np.abs(rows_v - np.hypot(depth_h, x)) < cfg.box_width_m / 2
            col_w = mv[t][band].sum(axis=0) if band.any() else np.zeros(len(cols_v))
            z = (
                float((col_w * cols_v).sum() / col_w.sum())
                if col_w.sum() > 0
                else cfg.chest_height_m
            )
            y = float(np.sqrt(max(depth_h**2 - z**2, 1e-4)))
            dets.append(np.array([x, y, z]))
        used = set()
        for k, tr in enumerate(tracks):
            if tr is None or not dets:
                continue
            dist = [
                np.linalg.norm(d[:2] - tr[:2]) if i not in used else np.inf
                for i, d in enumerate(dets)
            ]
            i = int(np.argmin(dist))
            if dist[i] < cfg.gate_m:
                tracks[k] = 0.5 * tr + 0.5 * dets[i]
                strength[k] += strengths[i]
                used.add(i)
        for i, d in enumerate(dets):
            if i in used:
                continue
            free = [k for k, tr in enumerate(tracks) if tr is None]
            if free:
                tracks[free[0]] = d
                strength[free[0]] += strengths[i]
        for k, tr in enumerate(tracks):
            if tr is None:
                continue
            x, y, z = (float(v) for v in tr)
            centers[t, k] = tr
            active[t, k] = True
            boxes_h[t, k] = _box(np.hypot(y, z), x, cfg.box_width_m, cfg.box_width_m, gh)
            boxes_v[t, k] = _box(np.hypot(x, y), z, cfg.box_width_m, cfg.box_height_m, gv)
    order = np.argsort(-strength, kind="stable")
    return Tracks(centers[:, order], active[:, order], boxes_h[:, order], boxes_v[:, order])


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of boxes [..., 4] (x0, y0, x1, y1), broadcasting."""
    ix = np.clip(np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]), 0, None)
    iy = np.clip(np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1]), 0, None)
    inter = ix * iy
    area = lambda q: (q[..., 2] - q[..., 0]) * (q[..., 3] - q[..., 1])  # noqa: E731
    return inter / np.maximum(area(a) + area(b) - inter, 1e-12)


@dataclass(frozen=True)
class TrackScore:
    """Tracker against ground truth over person-frames where the person is present.

    Attributes:
      mean_iou_horizontal, mean_iou_vertical: IoU with the matched track's box (0 when none).
      center_error_m: mean distance [m] from the person's pelvis to the matched track.
      tracked_fraction: share of person-frames with a track within ``hit_m`` of the pelvis.
      person_frames: how many person-frames were scored.
    """

    mean_iou_horizontal: float
    mean_iou_vertical: float
    center_error_m: float
    tracked_fraction: float
    person_frames: int


def score_tracks(tracks_list, truths, hit_m: float = 0.5) -> TrackScore:
    """Scores trackers' output against truth. ``truths`` holds dicts with ``pelvis_m`` [T, P, 3],
    ``present`` [T, P], ``boxes_horizontal`` / ``boxes_vertical`` [T, P, 4]; each present person is
    matched to the nearest active track of that frame."""
    ious_h, ious_v, errors, hits = [], [], [], []
    for tr, gt in zip(tracks_list, truths, strict=True):
        for t in range(len(gt["present"])):
            act = np.flatnonzero(tr.active[t])
            for person in np.flatnonzero(gt["present"][t]):
                if len(act) == 0:
                    ious_h.append(0.0)
                    ious_v.append(0.0)
                    hits.append(False)
                    continue
                d = np.linalg.norm(tr.centers_m[t, act] - gt["pelvis_m"][t, person], axis=-1)
                k = act[int(np.argmin(d))]
                ious_h.append(
                    float(box_iou(tr.boxes_horizontal[t, k], gt["boxes_horizontal"][t, person]))
                )
                ious_v.append(
                    float(box_iou(tr.boxes_vertical[t, k], gt["boxes_vertical"][t, person]))
                )
                errors.append(float(d.min()))
                hits.append(bool(d.min() < hit_m))
    n = len(hits)
    return TrackScore(
        float(np.mean(ious_h)) if n else 0.0,
        float(np.mean(ious_v)) if n else 0.0,
        float(np.mean(errors)) if errors else float("nan"),
        float(np.mean(hits)) if n else 0.0,
        n,
    )


TRACKS_DIR = "tracker"
"""Folder of the corpus where tracker boxes are cached, one sub-folder per tracker config."""


def cache_dir(corpus_dir: str | Path, config: TrackerConfig) -> Path:
    """``corpus/tracker/<config hash>/``: where this config's boxes are cached."""
    key = hashlib.sha256(json.dumps(config.to_dict(), sort_keys=True).encode()).hexdigest()[:12]
    return Path(corpus_dir) / TRACKS_DIR / key


def _truth(f: h5py.File, keypoint_names: list[str]) -> dict:
    hips = [keypoint_names.index("r_hip"), keypoint_names.index("l_hip")]
    lab = f["labels"]
    return {
        "pelvis_m": lab["keypoints"][()][:, :, hips].mean(axis=2),
        "present": lab["present"][()],
        "boxes_horizontal": lab["boxes_horizontal"][()],
        "boxes_vertical": lab["boxes_vertical"][()],
    }


def _track_one(root: Path, entry: dict, grids: dict, cfg: TrackerConfig, out: Path) -> str:
    """Tracks one sequence and writes its boxes atomically; returns its id."""
    with open_sequence(root / entry["file"]) as f:
        tr = track_sequence(
            read_power(f["radar/horizontal"]),
            read_power(f["radar/vertical"]),
            grids,
            entry["fps"],
            cfg,
        )

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            np.savez(fh, **asdict(tr))

    atomic_write(out / f"{entry['id']}.npz", write)
    return entry["id"]


def ensure_tracks(
    corpus_dir: str | Path,
    sequence_ids: list[str] | None = None,
    config: TrackerConfig | None = None,
    progress: bool = True,
    workers: int = 0,
) -> Path:
    """Tracks every listed sequence (default: all) whose boxes are not cached yet; returns the
    cache folder, holding ``<sequence id>.npz`` with ``boxes_horizontal``, ``boxes_vertical``
    [T, P, 4], ``centers_m`` [T, P, 3] and ``active`` [T, P] (written atomically).

    ``workers``: processes tracking sequences side by side (0: all cores but one; 1: this process).
    """
    cfg = (config or TrackerConfig()).validated()
    root = Path(corpus_dir)
    manifest = read_manifest(root)
    grids = manifest_grids(manifest)
    out = cache_dir(root, cfg)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "config.json", cfg.to_dict())
    entries = [e for e in manifest["sequences"] if sequence_ids is None or e["id"] in sequence_ids]
    todo = [e for e in entries if not (out / f"{e['id']}.npz").is_file()]
    procs = min(workers or max(1, (os.cpu_count() or 1) - 1), len(todo))
    bar = tqdm(total=len(todo), desc="tracking", unit="seq", disable=not progress or not todo)
    with bar:
        if procs <= 1:
            for e in todo:
                _track_one(root, e, grids, cfg, out)
                bar.update()
        else:
            spawn = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(procs, mp_context=spawn) as pool:
                jobs = [pool.submit(_track_one, root, e, grids, cfg, out) for e in todo]
                for job in as_completed(jobs):
                    job.result()
                    bar.update()
    return out


def load_tracks(path: str | Path) -> Tracks:
    with np.load(path) as z:
        return Tracks(
            **{k: z[k] for k in ("centers_m", "active", "boxes_horizontal", "boxes_vertical")}
        )


def score_corpus(
    corpus_dir: str | Path,
    split: str | None = None,
    config: TrackerConfig | None = None,
    progress: bool = True,
) -> dict:
    """Tracks (or reads cached tracks of) a split, or every sequence, and scores them against the
    ground truth; the result is also written to ``<cache>/score_<split>.json``."""
    cfg = (config or TrackerConfig()).validated()
    root = Path(corpus_dir)
    manifest = read_manifest(root)
    ids = read_split(root, split) if split else [e["id"] for e in manifest["sequences"]]
    folder = ensure_tracks(root, ids, cfg, progress)
    entries = {e["id"]: e for e in manifest["sequences"]}
    tracks, truths = [], []
    for sid in ids:
        tracks.append(load_tracks(folder / f"{sid}.npz"))
        with open_sequence(root / entries[sid]["file"]) as f:
            truths.append(_truth(f, manifest["keypoint_names"]))
    all_slots = score_tracks(tracks, truths)
    first = [
        Tracks(
            t.centers_m[:, :1], t.active[:, :1], t.boxes_horizontal[:, :1], t.boxes_vertical[:, :1]
        )
        for t in tracks
    ]
    primary = score_tracks(first, [dict(g, present=g["present"][:, :1]) for g in truths])
    result = {
        "corpus": str(root),
        "split": split or "all",
        "sequences": len(ids),
        "config": cfg.to_dict(),
        "any_track": asdict(all_slots),
        "first_track_vs_primary_person": asdict(primary),
    }
    atomic_write_json(folder / f"score_{split or 'all'}.json", result)
    return result
