"""Exporters to the published layouts of HIBER and MMVR, so their loaders can read rfworld data.

Both resample the heatmaps onto the target dataset's Cartesian grid (bilinear, power [W]; zero or
NaN outside rfworld's grid and field of view, as the target does), convert boxes to the target grid's
pixels and keypoints to the target's joints. Neither dataset's camera exists here: image keypoints
and boxes come from a virtual pinhole camera at the radar looking along its boresight
(``VIRTUAL_CAMERA``). MMVR's segmentation ``mask`` is approximated from the skeleton in that camera
(capsules around the bones, the torso, a head disc: ``rfworld.datasets.silhouette``); HIBER's
SILHOUETTE files are the same silhouettes at its camera's 1640 x 1248, written only when asked
(``silhouettes=True``, ``export --silhouettes``: 2 MB per person and annotation frame, as HIBER's).

HIBER (github.com/Intelligent-Perception-Lab/HIBER, HIBERTools README)::

    OUT/{train,val,test}/{ACTION|MULTI}/HORIZONTAL_HEATMAPS/EE_GG/FFFF.npy   (160, 200, 2) float64
    OUT/.../VERTICAL_HEATMAPS/EE_GG/FFFF.npy                                 (160, 200, 2)
    OUT/.../ANNOTATIONS/3DPOSE/EE_GG.npy   (frames, persons, 14, 3) [m], radar frame
    OUT/.../ANNOTATIONS/2DPOSE/EE_GG.npy   (frames, persons, 14, 2) virtual-camera pixels
    OUT/.../ANNOTATIONS/BOUNDINGBOX/{HORIZONTAL,VERTICAL}/EE_GG.npy  (frames, persons, 4) xyxy

EE is the room (environment, 1-based), GG the sequence's number in its room (1-based). HIBER pairs
two consecutive radar frames per annotation frame (RF at twice the label rate): annotation frame f
holds radar frames 2f and 2f + 1. Grids: depth 0-8 m (160 rows), cross -5..5 m (200 columns), 5 cm.
Splits: rfworld's cross-subject train / val / test; ACTION holds one-person sequences, MULTI the rest.

MMVR (MERL, ECCV 2024; its loader globs ``*_meta.npz``)::

    OUT/PNN/dDsS/000/FFFFF_{radar,pose,bbox,mask,meta}.npz
    OUT/data_split.npz    data_split_dict = [{split: {"P1S1": [...], "P2S1": [...]}}]

PNN is the primary subject, D the day (MMVR's loader looks up per-day normalisation constants,
which exist for its days 1-9 only, so room r is written as day r mod 9 + 1 and the room index goes
into ``meta``), S the subject's session number (unique per subject, so folders never collide). ``radar``: ``hm_hori`` (256, 128) depth 0-8 m x azimuth -1..4 m and ``hm_vert`` (256, 128)
depth 0-8 m x elevation -2..3 m, float32 power, NaN outside the field of view; ``pose``: ``kp``
(persons, 17, 3) COCO-17 virtual-camera pixels and visibility, plus ``kp3d`` (persons, 17, 3) [m];
``bbox``: ``bbox_i``, ``bbox_hori``, ``bbox_vert`` (persons, 4) xyxy. The split types are named after
the paper's protocols (P1: one person, P2: several; S1: rfworld's cross-subject split).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
from tqdm import tqdm

from rfworld.datasets.atomic import atomic_write, atomic_write_json
from rfworld.datasets.schema import (
    COCO17_FROM_OURS,
    GridSpec,
    manifest_grids,
    read_manifest,
    read_split,
)
from rfworld.datasets.sequence import read_power
from rfworld.datasets.silhouette import skeleton_masks
from rfworld.errors import InputError

FORMATS = ("hiber", "mmvr")
EXPORT_MARKER = ".rfworld_export.json"


@dataclass(frozen=True)
class TargetGrid:
    """A target dataset's view grid: rows over depth [m], columns over cross-range [m]."""

    depth_m: tuple[float, float]
    cross_m: tuple[float, float]
    shape: tuple[int, int]

    def centers_m(self) -> tuple[np.ndarray, np.ndarray]:
        """([depth], [cross]) [m] of the pixel centres (as the corpus grids' ``centers_m``)."""
        return GridSpec(("depth", "cross"), (self.depth_m, self.cross_m), self.shape).centers_m()

    def to_pixel(self, depth_m: np.ndarray, cross_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Metric (depth, cross) [m] to continuous (row, col) pixels."""
        (d0, d1), (c0, c1), (nr, nc) = self.depth_m, self.cross_m, self.shape
        return (depth_m - d0) / (d1 - d0) * nr, (cross_m - c0) / (c1 - c0) * nc


HIBER_GRID = TargetGrid((0.0, 8.0), (-5.0, 5.0), (160, 200))
MMVR_DAYS = 9
"""Days MMVR's loader has normalisation constants for (d1 to d9)."""

MMVR_GRIDS = {
    "horizontal": TargetGrid((0.0, 8.0), (-1.0, 4.0), (256, 128)),
    "vertical": TargetGrid((0.0, 8.0), (-2.0, 3.0), (256, 128)),
}


@dataclass(frozen=True)
class VirtualCamera:
    """Pinhole camera at the radar, looking along +y, image x along +x, image y along -z."""

    width: int
    height: int
    focal_px: float

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """Radar-frame points [..., 3] [m] to pixels [..., 2]."""
        y = np.maximum(points_m[..., 1], 1e-3)
        u = self.width / 2 + self.focal_px * points_m[..., 0] / y
        v = self.height / 2 - self.focal_px * points_m[..., 2] / y
        return np.stack([u, v], axis=-1)


VIRTUAL_CAMERA = {
    "hiber": VirtualCamera(1640, 1248, 1100.0),
    "mmvr": VirtualCamera(640, 480, 480.0),
}


def resample(maps: np.ndarray, src: GridSpec, dst: TargetGrid, outside: float) -> np.ndarray:
    """Bilinear resampling of [T, rows, cols] maps from ``src`` onto ``dst`` [T, *dst.shape];
    ``outside`` where the target pixel lies outside the source grid."""
    depth, cross = dst.centers_m()
    rows, cols = src.to_pixel(depth, cross)
    r = rows - 0.5  # pixel centres sit at i + 0.5
    c = cols - 0.5
    nr, nc = src.shape
    r0 = np.clip(np.floor(r).astype(int), 0, nr - 2)
    c0 = np.clip(np.floor(c).astype(int), 0, nc - 2)
    wr = np.clip(r - r0, 0.0, 1.0)[:, None]
    wc = np.clip(c - c0, 0.0, 1.0)[None, :]
    m = maps
    top = m[:, r0][:, :, c0] * (1 - wc) + m[:, r0][:, :, c0 + 1] * wc
    bottom = m[:, r0 + 1][:, :, c0] * (1 - wc) + m[:, r0 + 1][:, :, c0 + 1] * wc
    out = top * (1 - wr) + bottom * wr
    inside = ((r >= -0.5) & (r <= nr - 0.5))[:, None] & ((c >= -0.5) & (c <= nc - 0.5))[None, :]
    out[:, ~inside] = outside
    return out


def _boxes_to(boxes: np.ndarray, src: GridSpec, dst: TargetGrid) -> np.ndarray:
    """[..., 4] xyxy boxes (x: cross column, y: depth row) from ``src`` pixels to ``dst`` pixels."""
    (r0, _), (c0, _) = src.extent_m
    dr, dc = src.pixel_size_m()
    x0, y0, x1, y1 = (boxes[..., k] for k in range(4))
    rows0, cols0 = dst.to_pixel(r0 + y0 * dr, c0 + x0 * dc)
    rows1, cols1 = dst.to_pixel(r0 + y1 * dr, c0 + x1 * dc)
    return np.stack([cols0, rows0, cols1, rows1], axis=-1)


def _image_boxes(points_px: np.ndarray) -> np.ndarray:
    return np.concatenate([points_px.min(axis=-2), points_px.max(axis=-2)], axis=-1)


def _coco17(keypoints: np.ndarray) -> np.ndarray:
    """[..., 14, 3] ours -> [..., 17, 3] COCO-17 (nose, eyes and ears all at our head)."""
    index = [0 if ours is None else ours for ours in COCO17_FROM_OURS.values()]
    return keypoints[..., index, :]


def _save_npy(path: Path, array: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            np.save(f, array)

    atomic_write(path, write)


def _save_npz(path: Path, **arrays) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)

    atomic_write(path, write)


def _check_out(out: Path, fmt: str) -> None:
    if out.exists() and not out.is_dir():
        raise InputError(f"out {out}: exists and is not a directory", ("out",))
    if out.is_dir() and any(out.iterdir()):
        marker = out / EXPORT_MARKER
        if not marker.is_file() or json.loads(marker.read_text()).get("format") != fmt:
            raise InputError(
                f"out {out}: directory is not empty and is not an rfworld {fmt} export", ("out",)
            )


def _read(root: Path, entry: dict) -> dict:
    with h5py.File(root / entry["file"], "r") as f:
        return {
            "horizontal": read_power(f["radar/horizontal"]),
            "vertical": read_power(f["radar/vertical"]),
            "fov_horizontal": f["radar/fov_horizontal"][()],
            "fov_vertical": f["radar/fov_vertical"][()],
            "keypoints": f["labels/keypoints"][()],
            "present": f["labels/present"][()],
            "person_ids": f["labels/person_ids"][()],
            "boxes_horizontal": f["labels/boxes_horizontal"][()],
            "boxes_vertical": f["labels/boxes_vertical"][()],
        }


def _fov_nan(data: dict, grids: dict, view: str, dst: TargetGrid) -> np.ndarray:
    """The view resampled with NaN outside rfworld's field of view (MMVR's convention)."""
    power = resample(data[view].astype(np.float64), grids[view], dst, np.nan)
    fov = resample(data[f"fov_{view}"][None].astype(np.float64), grids[view], dst, 0.0)[0]
    power[:, fov < 0.5] = np.nan
    return power.astype(np.float32)


def export_corpus(
    corpus_dir: str | Path,
    fmt: str,
    out_dir: str | Path,
    progress: bool = True,
    silhouettes: bool = False,
):
    """Writes corpus ``corpus_dir`` in format ``fmt`` (``FORMATS``) into ``out_dir``; returns the
    number of sequences written. ``silhouettes``: also HIBER's SILHOUETTE files (skeleton
    silhouettes at HIBER's camera resolution: 2 MB per person and annotation frame).

    Raises:
      InputError: unknown format, no corpus, or a non-empty ``out_dir`` that is not such an export.
    """
    if fmt not in FORMATS:
        raise InputError(f"format {fmt}: choose one of: {', '.join(FORMATS)}", ("format",))
    root, out = Path(corpus_dir), Path(out_dir)
    manifest = read_manifest(root)
    _check_out(out, fmt)
    grids = manifest_grids(manifest)
    split_of = {}
    for split in ("train", "val", "test"):
        for sid in read_split(root, split):
            split_of.setdefault(sid, split)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / EXPORT_MARKER, {"format": fmt, "corpus": str(root.resolve())})
    entries = [e for e in manifest["sequences"] if e["id"] in split_of]
    groups: dict[int, int] = {}
    sessions: dict[int, int] = {}
    listing: dict[str, dict[str, list[str]]] = {
        s: {"P1S1": [], "P2S1": []} for s in split_of.values()
    }
    for entry in tqdm(entries, desc=f"export {fmt}", unit="seq", disable=not progress):
        data = _read(root, entry)
        env = int(entry.get("room_index", 0)) + 1
        split = split_of[entry["id"]]
        people = len(data["person_ids"])
        if fmt == "hiber":
            groups[env] = groups.get(env, 0) + 1
            _export_hiber(
                out / split / ("ACTION" if people == 1 else "MULTI"),
                data,
                grids,
                f"{env:02d}_{groups[env]:02d}",
                silhouettes,
            )
        else:
            subject = int(entry["subjects"][0])
            sessions[subject] = sessions.get(subject, 0) + 1
            day = (env - 1) % MMVR_DAYS + 1
            rel = f"P{subject:02d}/d{day}s{sessions[subject]}/000"
            _export_mmvr(out / rel, data, grids, env - 1)
            listing[split]["P1S1" if people == 1 else "P2S1"].append(rel)
    if fmt == "mmvr":
        split_dict = np.array([listing], dtype=object)
        _save_npz(out / "data_split.npz", data_split_dict=split_dict)
    return len(entries)


def _export_hiber(base: Path, data: dict, grids: dict, group: str, silhouettes: bool) -> None:
    cam = VIRTUAL_CAMERA["hiber"]
    frames = len(data["horizontal"]) // 2
    for view, folder in (("horizontal", "HORIZONTAL_HEATMAPS"), ("vertical", "VERTICAL_HEATMAPS")):
        maps = resample(data[view].astype(np.float64), grids[view], HIBER_GRID, 0.0)
        for f in range(frames):
            pair = np.stack([maps[2 * f], maps[2 * f + 1]], axis=-1)  # (160, 200, 2)
            _save_npy(base / folder / group / f"{f:04d}.npy", pair)
    kp = data["keypoints"][0 : 2 * frames : 2].astype(np.float64)  # (frames, persons, 14, 3)
    ann = base / "ANNOTATIONS"
    _save_npy(ann / "3DPOSE" / f"{group}.npy", kp)
    _save_npy(ann / "2DPOSE" / f"{group}.npy", cam.project(kp))
    for view, folder in (("horizontal", "HORIZONTAL"), ("vertical", "VERTICAL")):
        b = data[f"boxes_{view}"][0 : 2 * frames : 2].astype(np.float64)
        _save_npy(
            ann / "BOUNDINGBOX" / folder / f"{group}.npy", _boxes_to(b, grids[view], HIBER_GRID)
        )
    if silhouettes:  # (persons, 1248, 1640) bool per annotation frame, as HIBER's
        present = data["present"][0 : 2 * frames : 2]
        for f in range(frames):
            masks = skeleton_masks(kp[f], present[f], cam.width, cam.height, cam.focal_px)
            _save_npy(ann / "SILHOUETTE" / group / f"{f:04d}.npy", masks.astype(bool))


def _export_mmvr(base: Path, data: dict, grids: dict, room_index: int) -> None:
    cam = VIRTUAL_CAMERA["mmvr"]
    hori = _fov_nan(data, grids, "horizontal", MMVR_GRIDS["horizontal"])
    vert = _fov_nan(data, grids, "vertical", MMVR_GRIDS["vertical"])
    kp3d = _coco17(data["keypoints"].astype(np.float32))  # [T, P, 17, 3]
    px = cam.project(kp3d)
    present = data["present"]
    for t in range(len(hori)):
        stem = f"{t:05d}"
        vis = np.where(present[t], 2.0, 0.0)[:, None].repeat(17, axis=1)
        _save_npz(base / f"{stem}_radar.npz", hm_hori=hori[t], hm_vert=vert[t])
        _save_npz(
            base / f"{stem}_pose.npz",
            kp=np.concatenate([px[t], vis[..., None]], axis=-1).astype(np.float32),
            kp3d=kp3d[t],
        )
        _save_npz(
            base / f"{stem}_bbox.npz",
            bbox_i=_image_boxes(px[t]).astype(np.float32),
            bbox_hori=_boxes_to(
                data["boxes_horizontal"][t], grids["horizontal"], MMVR_GRIDS["horizontal"]
            ).astype(np.float32),
            bbox_vert=_boxes_to(
                data["boxes_vertical"][t], grids["vertical"], MMVR_GRIDS["vertical"]
            ).astype(np.float32),
        )
        _save_npz(
            base / f"{stem}_mask.npz",
            mask=skeleton_masks(
                data["keypoints"][t], present[t], cam.width, cam.height, cam.focal_px
            ),
        )
        _save_npz(
            base / f"{stem}_meta.npz",
            frame=np.int64(t),
            room_index=np.int64(room_index),
            person_ids=data["person_ids"],
            present=present[t],
        )
