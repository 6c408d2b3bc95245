"""The trajectory ROI without labels (TGUL section 5.1): a radar person tracker.

1. Static returns removed: each pixel's amplitude (sqrt of power) has its median over a long
   window (``background_s``) subtracted; what is left above it, squared and averaged over
   ``smooth_s``, is the residual power of whatever moved in (people walk, gesture, breathe, sway).
   To it is added, weighted, each pixel's micro-motion: the variance of its amplitude over about
   a second (``micro_motion_s``), which a person who stands still keeps (breathing and sway move
   the body's return by a fraction of a wavelength) while the median holds their return.
2. Detection per frame (``rfworld.learning.tracking.detect``): cell-averaging CFAR over the
   horizontal view (depth x azimuth), detections grouped into people, each at its peak refined
   to a fraction of a cell, with its elevation span from the vertical view at its range.
3. Tracking (``rfworld.learning.tracking.multi_target``): a constant-velocity Kalman filter per
   person on the floor plane, the gated Hungarian assignment, birth after M of N frames, death
   after ``max_coast_s`` without support (a person who stops holds the last position),
   multipath ghosts along a track's ray kept from starting tracks, tracks far weaker than the
   strongest not reported.
4. Boxes from each track: centred on the body's middle (the hips: the vertical view's strongest
   return, the torso, lowered by ``torso_above_hips_m``; the floor-plane position already lies
   behind the surface the radar sees), sized per view from what the radar saw of it (its extent
   across and along the range, its elevation span), within bounds; the position's covariance is
   kept beside them.

Track slots are ordered by summed detection power at the end, so slot 0 is the most visible
person (the one pretraining uses). Positions are in the radar frame [m].
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path

import h5py
import numpy as np
from tqdm import tqdm

from rfworld.datasets.atomic import atomic_write, atomic_write_json
from rfworld.datasets.schema import GridSpec, manifest_grids, read_manifest, read_split
from rfworld.datasets.sequence import open_sequence, read_power
from rfworld.errors import InputError
from rfworld.learning.tracking.detect import DetectorConfig
from rfworld.learning.tracking.multi_target import TrackManagerConfig


@dataclass(frozen=True)
class TrackerConfig:
    """Parameters of the unsupervised ROI (units in the names).

    Attributes:
      background_s: window [s] of each pixel's median (the static scene): a minute, so that the
        median of a sequence up to that long is taken over all of it (windows cut a sequence
        into blocks, and the static level jumps between them; a shorter window also holds a
        person who stands still through more of it).
      smooth_s: residual power averaged over this long [s] before detection.
      micro_motion_s: window [s] of each pixel's amplitude variance (``micro_motion_power``).
      micro_motion_weight: that variance's weight [1] in the power detected (0: not used). Small:
        a walking person's own variance, and that of the multipath ghosts that move with them,
        would otherwise outweigh their residual; it counts where nothing else is.
      detector: CFAR and grouping (``DetectorConfig``).
      manager: association and track management (``TrackManagerConfig``).
      accel_psd: the Kalman filter's white-noise acceleration density [m^2/s^3].
      measurement_sigma_m: one detection's position spread [m].
      max_people: track slots [count].
      box_width_m: bounds (min, max) [m] of a box's extent across and along the range.
      box_height_m: bounds (min, max) [m] of the vertical box's height.
      box_margin_m: added to what the radar saw on each side [m].
      torso_above_hips_m: the strongest return of a body (its torso) lies about this much [m]
        above its hips, the body's middle where tracks and boxes are centred (0.30 m: the median
        of the vertical view's peak above the pelvis on today's lowres and rfpose corpora).
      room_margin_m: where the room's floor plan is known (the corpus's rooms: an installer
        enters it, as radar people counters take a boundary box), detections farther than this
        [m] outside its walls are dropped: what a person seen through a reflection off a wall
        looks like, since the wall's image of the room lies beyond it. None: the floor plan is
        not used.
    """

    background_s: float = 60.0
    smooth_s: float = 0.1
    micro_motion_s: float = 1.0
    micro_motion_weight: float = 0.03
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    manager: TrackManagerConfig = field(default_factory=TrackManagerConfig)
    accel_psd: float = 2.0
    measurement_sigma_m: float = 0.15
    max_people: int = 3
    box_width_m: tuple[float, float] = (0.6, 1.2)
    box_height_m: tuple[float, float] = (1.0, 2.0)
    box_margin_m: float = 0.1
    torso_above_hips_m: float = 0.30
    room_margin_m: float | None = 0.0

    def validated(self) -> TrackerConfig:
        for name in ("background_s", "smooth_s", "micro_motion_s", "measurement_sigma_m",
                     "max_people"):  # fmt: skip
            if not getattr(self, name) > 0:
                raise InputError(f"tracker {name} must be > 0 (got {getattr(self, name)})")
        if not self.micro_motion_weight >= 0:
            raise InputError(
                f"tracker micro_motion_weight must be >= 0 (got {self.micro_motion_weight})"
            )
        if self.room_margin_m is not None and not self.room_margin_m >= 0:
            raise InputError(
                f"tracker room_margin_m must be >= 0 or None (got {self.room_margin_m})"
            )
        for name in ("box_width_m", "box_height_m"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise InputError(f"tracker {name} must be 0 < min <= max (got {(lo, hi)})")
        try:
            self.detector.validated()
            self.manager.validated()
        except ValueError as e:
            raise InputError(f"tracker {e}") from None
        return self

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Tracks:
    """Tracker output for one sequence (T frames, P track slots).

    Attributes:
      centers_m: [T, P, 3] float32 track positions [m], radar frame (z: the body's middle).
      active: [T, P] bool, the track exists at that frame.
      boxes_horizontal: [T, P, 4] float32 (x0, y0, x1, y1) horizontal-grid pixels.
      boxes_vertical: [T, P, 4] float32 vertical-grid pixels.
      track_ids: [T, P] int32 the track in each slot (-1: none); a slot can hold several tracks
        one after another.
      position_cov_m2: [T, P, 2, 2] float32 covariance of the floor-plane position [m^2].
    """

    centers_m: np.ndarray
    active: np.ndarray
    boxes_horizontal: np.ndarray
    boxes_vertical: np.ndarray
    track_ids: np.ndarray
    position_cov_m2: np.ndarray


def amplitude(power_w: np.ndarray) -> np.ndarray:
    """[T, H, W] float64 amplitude [sqrt(W)] of power [W], once for both of its uses below."""
    return np.sqrt(power_w.astype(np.float64))


def _time_last(x: np.ndarray) -> np.ndarray:
    """[T, H, W] -> a contiguous [H, W, T] copy: filters and medians over time then run along
    memory (the same values, a third less time than along the first axis)."""
    return np.ascontiguousarray(np.moveaxis(x, 0, -1))


def remove_background(
    power_w: np.ndarray, window: int, amplitude_w: np.ndarray | None = None
) -> np.ndarray:
    """[T, H, W] amplitude [sqrt(W)] with each pixel's median over blocks of ``window`` frames
    removed (``amplitude_w``: the power's amplitude, when already computed)."""
    x = amplitude(power_w) if amplitude_w is None else amplitude_w
    out = np.empty_like(x)
    t = len(x)
    for start in range(0, t, window):
        stop = min(t, start + window)
        if stop - start < window // 2 and start > 0:
            lo = max(0, stop - window)  # a short last block uses the full window before it
        else:
            lo = start
        out[start:stop] = x[start:stop] - np.median(_time_last(x[lo:stop]), axis=-1)
    return out


def residual_power(
    power_w: np.ndarray, window: int, smooth: int, amplitude_w: np.ndarray | None = None
) -> np.ndarray:
    """[T, H, W] power of what appeared [W]: the background-removed amplitude where it is positive,
    squared, averaged over ``smooth`` frames (centred). Negative residuals are left out: where a
    person stands for much of the window, the median holds them, and their absence elsewhere in
    the window would show as a hole at that place."""
    r = np.clip(remove_background(power_w, window, amplitude_w), 0.0, None) ** 2
    if smooth <= 1:
        return r
    pad = ((smooth // 2 + 1, smooth - 1 - smooth // 2), (0, 0), (0, 0))
    c = np.pad(r, pad, mode="edge")
    c[0] = 0.0
    for k in range(1, len(c)):  # the running sum over frames (numpy's cumsum over the first
        np.add(c[k - 1], c[k], out=c[k])  # axis is ten times slower; the same sums)
    return (c[smooth:] - c[:-smooth]) / smooth


def micro_motion_power(
    power_w: np.ndarray, window: int, amplitude_w: np.ndarray | None = None
) -> np.ndarray:
    """[T, H, W] variance [W] of each pixel's amplitude [sqrt(W)] over ``window`` frames
    (centred; the edges repeat the first and last frame): zero where the scene holds still, and
    where a return fluctuates half the square of its swing's amplitude for a sinusoid (a sine of
    amplitude a on any level gives a^2 / 2)."""
    from scipy.ndimage import uniform_filter1d  # scipy: only tracking needs it

    x = _time_last(amplitude(power_w) if amplitude_w is None else amplitude_w)
    mean = uniform_filter1d(x, window, axis=-1, mode="nearest")
    var = np.clip(uniform_filter1d(x * x, window, axis=-1, mode="nearest") - mean**2, 0.0, None)
    return np.moveaxis(var, -1, 0)


@dataclass(frozen=True)
class RoomFloor:
    """A room's floor plan seen from its radar: the rectangle [0, size_x] x [0, size_y] [m] of
    the room's own frame, and the radar's pose in it (radar frame -> room frame: ``rotation``
    [3, 3] times a point, plus ``position_m`` [3])."""

    size_m: tuple[float, float]
    rotation: np.ndarray
    position_m: np.ndarray

    @classmethod
    def from_manifest(cls, room: dict) -> RoomFloor:
        """From a corpus manifest's room (``size_m``, ``radar_position_m``,
        ``radar_rotation_world_from_radar``)."""
        return cls(
            (float(room["size_m"][0]), float(room["size_m"][1])),
            np.asarray(room["radar_rotation_world_from_radar"], np.float64),
            np.asarray(room["radar_position_m"], np.float64),
        )

    def inside(self, xy_m: np.ndarray, margin_m: float) -> bool:
        """Whether the floor-plane point ``xy_m`` (radar frame [m], taken at the radar's height)
        lies within ``margin_m`` [m] of the room's floor plan."""
        w = self.rotation[:2, :2] @ np.asarray(xy_m, np.float64) + self.position_m[:2]
        sx, sy = self.size_m
        return bool(-margin_m <= w[0] <= sx + margin_m and -margin_m <= w[1] <= sy + margin_m)


def _clip(value: float, low: float, high: float) -> float:
    """``value`` within [low, high] (a finite number; faster than numpy on one)."""
    return float(min(max(value, low), high))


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
    room: RoomFloor | None = None,
) -> Tracks:
    """Tracks the people of one sequence from its heatmaps (and the room's floor plan, where
    known; no label).

    Args:
      horizontal_w: [T, depth, azimuth] power [W]; vertical_w: [T, depth, elevation].
      grids: the corpus grids by view; fps: frame rate [1/s]; config: parameters.
      room: the room's floor plan (``TrackerConfig.room_margin_m``); None: not known.
    """
    from rfworld.learning.tracking.cfar import ca_cfar
    from rfworld.learning.tracking.detect import (  # scipy: only tracking needs it
        detect_people,
        group_cells,
    )
    from rfworld.learning.tracking.kalman import MotionModel
    from rfworld.learning.tracking.multi_target import MultiTargetTracker

    cfg = (config or TrackerConfig()).validated()
    gh, gv = grids["horizontal"], grids["vertical"]
    window = max(2, int(round(cfg.background_s * fps)))
    smooth = max(1, int(round(cfg.smooth_s * fps)))
    ah, av = amplitude(horizontal_w), amplitude(vertical_w)
    rh = residual_power(horizontal_w, window, smooth, ah)
    rv = residual_power(vertical_w, window, smooth, av)
    if cfg.micro_motion_weight > 0:
        micro = max(2, int(round(cfg.micro_motion_s * fps)))
        rh += cfg.micro_motion_weight * micro_motion_power(horizontal_w, micro, ah)
        rv += cfg.micro_motion_weight * micro_motion_power(vertical_w, micro, av)
    model = MotionModel(1.0 / fps, cfg.accel_psd, cfg.measurement_sigma_m)
    mtt = MultiTargetTracker(model, cfg.manager)
    t_count, p = len(rh), cfg.max_people
    centers = np.zeros((t_count, p, 3), np.float32)
    active = np.zeros((t_count, p), bool)
    boxes_h = np.zeros((t_count, p, 4), np.float32)
    boxes_v = np.zeros((t_count, p, 4), np.float32)
    ids = np.full((t_count, p), -1, np.int32)
    covs = np.zeros((t_count, p, 2, 2), np.float32)
    slot_of: dict[int, int] = {}
    seen: dict[int, dict] = {}  # per track: smoothed extents and elevation
    strength = np.zeros(p)
    lo_w, hi_w = cfg.box_width_m
    lo_h, hi_h = cfg.box_height_m
    groups = group_cells(ca_cfar(rh, cfg.detector.cfar).detected, gh, cfg.detector)
    bounded = room is not None and cfg.room_margin_m is not None
    for t in range(t_count):
        found = detect_people(rh[t], rv[t], grids, cfg.detector, groups=groups[t])
        if bounded:
            found = [d for d in found if room.inside(d.position_m, cfg.room_margin_m)]
        alive = mtt.step(found)
        live = {tr.track_id for tr in alive}
        slot_of = {k: s for k, s in slot_of.items() if k in live}
        for tr in sorted(alive, key=lambda a: a.born):
            if tr.track_id not in slot_of:
                free = [s for s in range(p) if s not in slot_of.values()]
                if not free:
                    continue
                slot_of[tr.track_id] = free[0]
            s = slot_of[tr.track_id]
            det = tr.detection
            mem = seen.setdefault(tr.track_id, {})
            if det is not None and tr.last_hit == mtt.frame:
                for key, value in (("width", det.width_m), ("extent", det.depth_extent_m),
                                   ("low", det.z_low_m), ("high", det.z_high_m),
                                   ("peak", det.z_peak_m)):  # fmt: skip
                    if np.isfinite(value):
                        mem[key] = value if key not in mem else 0.9 * mem[key] + 0.1 * value
                strength[s] += det.power
            x, y = (float(v) for v in tr.state.position_m)
            low, high = mem.get("low", -0.5), mem.get("high", 0.5)
            z = mem.get("peak", 0.0) - cfg.torso_above_hips_m
            width = _clip(mem.get("width", lo_w) + 2 * cfg.box_margin_m, lo_w, hi_w)
            extent = _clip(mem.get("extent", lo_w) + 2 * cfg.box_margin_m, lo_w, hi_w)
            height = _clip(high - low + 2 * cfg.box_margin_m, lo_h, hi_h)
            centers[t, s] = (x, y, z)
            active[t, s] = True
            ids[t, s] = tr.track_id
            covs[t, s] = tr.state.cov[:2, :2]
            boxes_h[t, s] = _box(np.hypot(y, z), x, extent, width, gh)
            boxes_v[t, s] = _box(np.hypot(x, y), z, extent, height, gv)
    order = np.argsort(-strength, kind="stable")
    return Tracks(
        centers[:, order], active[:, order], boxes_h[:, order], boxes_v[:, order],
        ids[:, order], covs[:, order],
    )  # fmt: skip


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
      median_center_error_m: the median of those distances [m] (person-frames without any
        track count as infinitely far).
    """

    mean_iou_horizontal: float
    mean_iou_vertical: float
    center_error_m: float
    tracked_fraction: float
    person_frames: int
    median_center_error_m: float


def score_tracks(tracks_list, truths, hit_m: float = 0.5) -> TrackScore:
    """Scores trackers' output against truth. ``truths`` holds dicts with ``pelvis_m`` [T, P, 3],
    ``present`` [T, P], ``boxes_horizontal`` / ``boxes_vertical`` [T, P, 4]; each present person is
    matched to the nearest active track of that frame."""
    ious_h, ious_v, errors, hits = [], [], [], []
    for tr, gt in zip(tracks_list, truths, strict=True):
        t, person = np.nonzero(gt["present"])  # present person-frames, frame by frame
        d = np.linalg.norm(tr.centers_m[t] - gt["pelvis_m"][t, person][:, None], axis=-1)
        d = np.where(tr.active[t], d, np.inf)  # [N, P] to each active track of the frame
        k = np.argmin(d, axis=1)
        near = d[np.arange(len(k)), k]
        tracked = np.isfinite(near)  # the frame has a track at all
        iou_h = box_iou(tr.boxes_horizontal[t, k], gt["boxes_horizontal"][t, person])
        iou_v = box_iou(tr.boxes_vertical[t, k], gt["boxes_vertical"][t, person])
        ious_h.append(np.where(tracked, iou_h, 0.0).astype(np.float64))
        ious_v.append(np.where(tracked, iou_v, 0.0).astype(np.float64))
        errors.append(near[tracked].astype(np.float64))
        hits.append(tracked & (near < hit_m))
    ious_h, ious_v = np.concatenate(ious_h or [[]]), np.concatenate(ious_v or [[]])
    errors, hits = np.concatenate(errors or [[]]), np.concatenate(hits or [[]]).astype(bool)
    n = len(hits)
    return TrackScore(
        float(np.mean(ious_h)) if n else 0.0,
        float(np.mean(ious_v)) if n else 0.0,
        float(np.mean(errors)) if len(errors) else float("nan"),
        float(np.mean(hits)) if n else 0.0,
        n,
        float(np.median(np.concatenate([errors, np.full(n - len(errors), np.inf)])))
        if n
        else float("nan"),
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


def sequence_room(manifest: dict, entry: dict) -> RoomFloor | None:
    """The floor plan of the room a manifest's sequence ``entry`` was recorded in (None where the
    manifest has no rooms)."""
    rooms = manifest.get("rooms") or []
    k = int(entry.get("room_index", -1))
    return RoomFloor.from_manifest(rooms[k]) if 0 <= k < len(rooms) else None


def _track_one(
    root: Path, entry: dict, grids: dict, cfg: TrackerConfig, out: Path, room: RoomFloor | None
) -> str:
    """Tracks one sequence and writes its boxes atomically; returns its id."""
    with open_sequence(root / entry["file"]) as f:
        tr = track_sequence(
            read_power(f["radar/horizontal"]),
            read_power(f["radar/vertical"]),
            grids,
            entry["fps"],
            cfg,
            room,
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

    ``workers``: processes tracking sequences side by side (0: one per core, the calling process
    only waits; 1: this process).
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
    procs = min(workers or (os.cpu_count() or 1), len(todo))
    bar = tqdm(total=len(todo), desc="tracking", unit="seq", disable=not progress or not todo)
    with bar:
        if procs <= 1:
            for e in todo:
                _track_one(root, e, grids, cfg, out, sequence_room(manifest, e))
                bar.update()
        else:
            spawn = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(procs, mp_context=spawn) as pool:
                jobs = [
                    pool.submit(_track_one, root, e, grids, cfg, out, sequence_room(manifest, e))
                    for e in todo
                ]
                for job in as_completed(jobs):
                    job.result()
                    bar.update()
    return out


def load_tracks(path: str | Path) -> Tracks:
    with np.load(path) as z:
        return Tracks(**{k: z[k] for k in Tracks.__dataclass_fields__})


def _people_in(present: np.ndarray) -> int:
    """The most people present at once in a sequence."""
    return int(present.sum(1).max()) if len(present) else 0


def score_corpus(
    corpus_dir: str | Path,
    split: str | None = None,
    config: TrackerConfig | None = None,
    progress: bool = True,
) -> dict:
    """Tracks (or reads cached tracks of) a split, or every sequence, and scores them against the
    ground truth, over all sequences and per number of people in the scene (IoU, centre error,
    tracked share, and MOTA, MOTP, IDF1 and identity switches from py-motmetrics); the result is
    also written to ``<cache>/score_<split>.json``."""
    from rfworld.learning.tracking.scores import mot_scores_by_group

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
    fps = float(entries[ids[0]]["fps"]) if ids else 1.0

    people = [_people_in(gt["present"]) for gt in truths]
    groups: dict[str, list[int]] = {"all": list(range(len(ids)))} if ids else {}
    for n in sorted(set(people) - {0}):
        groups[str(n)] = [i for i, m in enumerate(people) if m == n]
    mot = mot_scores_by_group(
        [(gt["pelvis_m"], gt["present"], tr.centers_m, tr.active, tr.track_ids)
         for tr, gt in zip(tracks, truths, strict=True)],
        fps, groups,
    ) if groups else {}  # fmt: skip
    scores = {
        name: asdict(score_tracks([tracks[i] for i in pick], [truths[i] for i in pick]))
        | {k: v for k, v in asdict(mot[name]).items() if k != "person_frames"}
        for name, pick in groups.items()
    }
    first = [Tracks(*(getattr(t, k)[:, :1] for k in Tracks.__dataclass_fields__)) for t in tracks]
    primary = score_tracks(first, [dict(g, present=g["present"][:, :1]) for g in truths])
    result = {
        "corpus": str(root),
        "split": split or "all",
        "sequences": len(ids),
        "config": cfg.to_dict(),
        "any_track": scores.pop("all", {}),
        "by_people": scores,
        "first_track_vs_primary_person": asdict(primary),
    }
    atomic_write_json(folder / f"score_{split or 'all'}.json", result)
    return result
