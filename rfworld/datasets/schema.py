"""Corpus schema v1: names, shapes and the manifest. Renaming a field or changing its meaning bumps
``SCHEMA_VERSION``; adding one does not.

Layout of a corpus directory ``DIR``::

    DIR/manifest.json                 everything below, plus one entry per sequence
    DIR/sequences/<sequence_id>.h5    radar/{horizontal,vertical}, radar/fov_{horizontal,vertical},
                                      labels/{keypoints,present,person_ids,boxes_horizontal,
                                      boxes_vertical,actions}, and (added to v1; older corpora
                                      lack them) labels/{breathing_rate_bpm,heart_rate_bpm,
                                      chest_displacement_m,breathing_event}
    DIR/splits/{train,val,test}.json  sequence ids
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rfworld.errors import InputError

SCHEMA_VERSION = 1
MANIFEST_NAME = "manifest.json"
SEQUENCES_DIR = "sequences"
SPLITS_DIR = "splits"

STORAGES = ("float32", "float16")
"""How heatmaps are stored: ``float32`` power [W], or ``float16`` log power 10 log10(P / 1 W)
[dB] (half the bytes before compression; readers give float32 power back either way, within
``FLOAT16_DB_ERROR`` for powers of at least ``FLOAT16_MIN_POWER_W``)."""

FLOAT16_DB_ERROR = 0.0625
"""Largest error [dB] float16 log-power storage adds: half of float16's spacing, 2**-3 dB, between
128 and 256 dB of magnitude."""

FLOAT16_MIN_POWER_W = 1e-25
"""Smallest power [W] the error bound holds for (-250 dB); zero power stays zero."""

VITAL_LABELS = {
    # name: (dtype, units, meaning)
    "breathing_rate_bpm": (np.float32, "1/min", "breaths per minute (0 during an apnoea)"),
    "heart_rate_bpm": (np.float32, "1/min", "heartbeats per minute"),
    "chest_displacement_m": (
        np.float32,
        "m",
        "outward displacement of the sternum from full exhalation (breathing and heartbeat)",
    ),
    "breathing_event": (np.int8, "", "0 none, 1 sigh, 2 apnoea"),
}
"""Per person-frame vital-sign labels under ``labels/`` ([T, P] each)."""

VIEWS = ("horizontal", "vertical")
"""The two heatmap views, in the corpus's order: depth x azimuth and depth x elevation."""

KEYPOINT_NAMES: tuple[str, ...] = (
    "head",
    "neck",
    "r_shoulder",
    "r_elbow",
    "r_wrist",
    "l_shoulder",
    "l_elbow",
    "l_wrist",
    "r_hip",
    "r_knee",
    "r_ankle",
    "l_hip",
    "l_knee",
    "l_ankle",
)
"""The 14 keypoints in corpus order (HIBER's order; shared/notes/motion.md)."""

SKELETON_EDGES: tuple[tuple[int, int], ...] = (
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 4),
    (1, 5),
    (5, 6),
    (6, 7),
    (1, 8),
    (8, 9),
    (9, 10),
    (1, 11),
    (11, 12),
    (12, 13),
    (8, 11),
)
"""Bones as pairs of keypoint indices."""

COCO17_FROM_OURS: dict[str, int | tuple[int, int] | None] = {
    "nose": 0,
    "left_eye": None,
    "right_eye": None,
    "left_ear": None,
    "right_ear": None,
    "left_shoulder": 5,
    "right_shoulder": 2,
    "left_elbow": 6,
    "right_elbow": 3,
    "left_wrist": 7,
    "right_wrist": 4,
    "left_hip": 11,
    "right_hip": 8,
    "left_knee": 12,
    "right_knee": 9,
    "left_ankle": 13,
    "right_ankle": 10,
}
"""COCO-17 joints from ours (the head stands in for the nose; COCO has no neck: its neck is the
shoulder midpoint, ours is kept separately). None: no counterpart."""


@dataclass(frozen=True)
class GridSpec:
    """One view's grid as the manifest records it: rows along ``axes[0]``, columns along ``axes[1]``.

    Attributes:
      axes: axis names, e.g. ("depth", "azimuth").
      extent_m: ((row_start, row_stop), (col_start, col_stop)) [m].
      shape: (rows, cols).
    """

    axes: tuple[str, str]
    extent_m: tuple[tuple[float, float], tuple[float, float]]
    shape: tuple[int, int]

    @classmethod
    def from_dict(cls, d: dict) -> GridSpec:
        return cls(
            axes=tuple(d["axes"]),
            extent_m=tuple(tuple(float(v) for v in e) for e in d["extent_m"]),
            shape=tuple(int(v) for v in d["shape"]),
        )

    def pixel_size_m(self) -> tuple[float, float]:
        """(row, col) pixel size [m]."""
        (r0, r1), (c0, c1) = self.extent_m
        return ((r1 - r0) / self.shape[0], (c1 - c0) / self.shape[1])

    def centers_m(self) -> tuple[np.ndarray, np.ndarray]:
        """([rows], [cols]) metric coordinates [m] of the pixel centres."""
        (r0, r1), (c0, c1) = self.extent_m
        nr, nc = self.shape
        rows = r0 + (np.arange(nr) + 0.5) * (r1 - r0) / nr
        cols = c0 + (np.arange(nc) + 0.5) * (c1 - c0) / nc
        return rows, cols

    def to_pixel(self, row_m: np.ndarray, col_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Metric (row, col) coordinates [m] to continuous pixel coordinates (row, col)."""
        (r0, _), (c0, _) = self.extent_m
        dr, dc = self.pixel_size_m()
        return (np.asarray(row_m) - r0) / dr, (np.asarray(col_m) - c0) / dc


def manifest_grids(manifest: dict) -> dict[str, GridSpec]:
    """{view: GridSpec} of a parsed manifest."""
    return {k: GridSpec.from_dict(v) for k, v in manifest["grids"].items()}


def read_manifest(corpus_dir: str | Path) -> dict:
    """The parsed manifest of a corpus.

    Raises:
      InputError: no corpus there, unreadable manifest, or another schema version.
    """
    path = Path(corpus_dir) / MANIFEST_NAME
    if Path(corpus_dir).name == MANIFEST_NAME and Path(corpus_dir).is_file():
        raise InputError(
            f"{corpus_dir}: this is the manifest; give the corpus directory ({Path(corpus_dir).parent})"
        )
    if not path.is_file():
        raise InputError(f"{corpus_dir}: not an rfworld corpus (no {MANIFEST_NAME})")
    try:
        manifest = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: unreadable manifest ({exc})") from None
    version = manifest.get("schema_version")
    if version != SCHEMA_VERSION:
        raise InputError(f"{path}: schema_version {version!r}, this rfworld reads {SCHEMA_VERSION}")
    return manifest


def read_split(corpus_dir: str | Path, split: str) -> list[str]:
    """Sequence ids of a split.

    Raises:
      InputError: unknown or missing split.
    """
    path = Path(corpus_dir) / SPLITS_DIR / f"{split}.json"
    if not path.is_file():
        have = sorted(p.stem for p in (Path(corpus_dir) / SPLITS_DIR).glob("*.json"))
        raise InputError(f"unknown split {split!r}; this corpus has: {', '.join(have) or 'none'}")
    return list(json.loads(path.read_text())["sequences"])
