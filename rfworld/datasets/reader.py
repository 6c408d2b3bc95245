"""Reading a corpus: the manifest and a torch Dataset of fixed-length clips."""

from __future__ import annotations

import copy
import itertools
import os
from collections import OrderedDict
from dataclasses import dataclass, replace
from pathlib import Path

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset

from rfworld.datasets.schema import (
    VIEWS,
    VITAL_LABELS,
    manifest_grids,
    read_manifest,
    read_split,
)
from rfworld.datasets.sequence import damaged_file_error, open_sequence, read_power
from rfworld.errors import InputError


def match_tracks_to_people(
    centers_m: np.ndarray, active: np.ndarray, pelvis_m: np.ndarray, present: np.ndarray
) -> np.ndarray:
    """Per frame, the one-to-one assignment of present people to active tracks with the least
    summed pelvis-to-track distance (every assignment tried; a person gets no track only when
    fewer tracks than people are active).

    Args:
      centers_m: [T, S, 3] track positions [m]; active: [T, S] bool.
      pelvis_m: [T, P, 3] people's pelvis positions [m]; present: [T, P] bool.

    Returns:
      [T, P] int64 track slot per person and frame, -1 for none (or an absent person).
    """
    t_count, slots = active.shape
    people = present.shape[1]
    width = max(slots, people)
    dist = np.linalg.norm(pelvis_m[:, :, None, :] - centers_m[:, None, :, :], axis=-1)
    cost = np.full((t_count, people, width), 1e6)  # a missing or inactive track: last resort
    cost[:, :, :slots] = np.where(active[:, None, :], dist, 1e6)
    cost[~present] = 0.0
    best = np.full(t_count, np.inf)
    choice = np.zeros((t_count, people), np.int64)
    for perm in itertools.permutations(range(width), people):
        total = cost[:, np.arange(people), list(perm)].sum(axis=1)
        better = total < best
        best[better] = total[better]
        choice[better] = perm
    slot_active = np.zeros((t_count, width), bool)
    slot_active[:, :slots] = active
    matched = np.take_along_axis(slot_active, choice, axis=1) & present
    return np.where(matched, choice, -1)


def person_keypoints(
    corpus_dir: str | Path, sequence_ids: list[str], max_people: int | None = None
) -> np.ndarray:
    """Keypoints [N, 14, 3] [m] (radar frame) of every present person-frame of the sequences, the
    first ``max_people`` people of each (all by default); labels only, no heatmaps are read."""
    root = Path(corpus_dir)
    files = {e["id"]: e["file"] for e in read_manifest(root)["sequences"]}
    out = [np.zeros((0, 14, 3), np.float32)]
    for sid in sequence_ids:
        with h5py.File(root / files[sid], "r") as f:
            k = f["labels/keypoints"][:, :max_people]
            out.append(k[f["labels/present"][:, :max_people]])
    return np.concatenate(out)


@dataclass(frozen=True)
class ClipIndex:
    """Clip ``k`` covers frames [start, start + length) of sequence ``sequence_id``."""

    sequence_id: str
    file: str
    start: int
    length: int


LABEL_CACHE_BYTES = 128 * 2**20
"""Most bytes of whole sequences' labels a dataset keeps in memory per process (the least
recently read go first): a clip's labels are sliced from them instead of read from the file
field by field, which cost more than the heatmaps for clips of a few frames."""

LABEL_FIELDS = ("keypoints", "present", "boxes_horizontal", "boxes_vertical", "person_ids")
"""The per-sequence label arrays a clip is cut from (with ``actions`` and the vital signs)."""


class RadarClipDataset(Dataset):
    """Clips of ``clip_len`` frames from a split, every ``stride`` frames.

    Each item is a dict of tensors (T = clip_len, P = max_people):

    - ``horizontal`` [T, depth, azimuth], ``vertical`` [T, depth, elevation] float32 power [W]
    - ``keypoints`` [T, P, 14, 3] float32 [m] radar frame; ``present`` [T, P] bool
    - ``boxes_horizontal``, ``boxes_vertical`` [T, P, 4] float32 pixels (x0, y0, x1, y1)
    - ``person_ids`` [P] int64 (-1 for padding); ``actions`` [T, P] int64 class id per frame (-1: none)
    - ``sequence`` (int, index into ``self.sequence_ids``), ``room`` (int, the sequence's room
      index in the manifest; -1 where it has none) and ``start`` (int, first frame)
    - where the corpus has them, the vital signs ``breathing_rate_bpm``, ``heart_rate_bpm``,
      ``chest_displacement_m`` [T, P] float32 and ``breathing_event`` [T, P] int8 (0 padding),
      and (with the heatmaps) the complex fields ``field_horizontal`` [T, depth, azimuth] and
      ``field_vertical`` complex64 [sqrt(W)]

    (:meth:`without_heatmaps`: the same items without the two heatmaps.)

    An index may also be a pair ``(k, shift)``: clip ``k`` with its start moved by ``shift``
    frames (either way), kept inside its sequence (training's clip jitter, ``RunBatches``).

    HDF5 files are opened lazily per process, so DataLoader workers each hold their own handles.
    With ``boxes_dir`` (precomputed boxes, e.g. the unsupervised tracker's: ``<id>.npz`` holding
    ``boxes_horizontal`` and ``boxes_vertical`` [T, slots, 4]), the box items come from there instead
    of the ground truth: the track slots in their own order (label-free use, e.g. pretraining), or
    with ``match_people`` each person's matched track (:func:`match_tracks_to_people` on the files'
    ``centers_m`` and ``active``; zeros where a person has none), so a supervised task pairs a
    person's labels with the box around that person.

    Raises:
      InputError: missing corpus or split, or no sequence long enough for one clip.
    """

    def __init__(
        self,
        corpus_dir: str | Path,
        split: str = "train",
        clip_len: int = 100,
        stride: int | None = None,
        max_people: int = 1,
        sequence_ids: list[str] | None = None,
        boxes_dir: str | Path | None = None,
        match_people: bool = False,
    ):
        if clip_len < 1:
            raise InputError(f"clip length must be >= 1 frame (got {clip_len})")
        self.root = Path(corpus_dir)
        self.manifest = read_manifest(self.root)
        self.clip_len = int(clip_len)
        self.stride = int(stride or clip_len)
        if self.stride < 1:
            raise InputError(f"stride must be >= 1 frame (got {stride})")
        self.max_people = int(max_people)
        ids = sequence_ids if sequence_ids is not None else read_split(self.root, split)
        entries = {e["id"]: e for e in self.manifest["sequences"]}
        missing = [i for i in ids if i not in entries]
        if missing:
            raise InputError(f"split {split!r} names sequences not in the manifest: {missing[:3]}")
        self.sequence_ids = list(ids)
        self._index = {sid: k for k, sid in enumerate(self.sequence_ids)}
        self.rooms = [int(entries[sid].get("room_index", -1)) for sid in self.sequence_ids]
        self.clips: list[ClipIndex] = []
        self._frames = {sid: int(entries[sid]["frames"]) for sid in self.sequence_ids}
        for sid in self.sequence_ids:
            e = entries[sid]
            for start in range(0, e["frames"] - self.clip_len + 1, self.stride):
                self.clips.append(ClipIndex(sid, e["file"], start, self.clip_len))
        if not self.clips:
            longest = max((entries[sid]["frames"] for sid in self.sequence_ids), default=0)
            raise InputError(
                f"split {split!r}: no sequence has {self.clip_len} frames (the longest has "
                f"{longest}); lower clip_len",
                ("clip_len",),
            )
        self.grids = manifest_grids(self.manifest)
        self.boxes_dir = None if boxes_dir is None else Path(boxes_dir)
        if self.boxes_dir is not None:
            missing = [s for s in self.sequence_ids if not (self.boxes_dir / f"{s}.npz").is_file()]
            if missing:
                raise InputError(f"{self.boxes_dir}: no precomputed boxes for {missing[:3]}")
        self.match_people = bool(match_people)
        self._boxes: dict[str, dict] = {}
        self._handles: dict[str, h5py.File] = {}
        self._labels: OrderedDict[str, dict[str, np.ndarray]] = OrderedDict()
        self._maps: dict[str, dict[str, tuple[h5py.Dataset, str]]] = {}
        self._pid = os.getpid()
        self.heatmaps = True

    def without_heatmaps(self) -> RadarClipDataset:
        """The same clips whose items leave out the ``horizontal`` and ``vertical`` heatmaps
        (labels, boxes and keys only: for a frozen encoder whose features are already cached)."""
        light = copy.copy(self)
        light._handles, light._boxes, light._labels, light._maps = {}, {}, OrderedDict(), {}
        light.heatmaps = False
        return light

    def __len__(self) -> int:
        return len(self.clips)

    def _file(self, rel: str) -> h5py.File:
        if os.getpid() != self._pid:
            self._handles, self._labels, self._maps = {}, OrderedDict(), {}
            self._pid = os.getpid()
        if rel not in self._handles:
            self._handles[rel] = open_sequence(self.root / rel)
        return self._handles[rel]

    def _radar_maps(self, rel: str, f: h5py.File) -> dict[str, tuple[h5py.Dataset, str]]:
        """The file's heatmap and complex-field datasets with their storage, looked up once."""
        if rel not in self._maps:
            radar = f["radar"]
            names = (*VIEWS, *(f"field_{view}" for view in VIEWS))  # power, complex as stored
            self._maps[rel] = {
                n: (radar[n], radar[n].attrs.get("storage", "float32")) for n in names if n in radar
            }
        return self._maps[rel]

    def _sequence_labels(self, rel: str, lab: h5py.Group) -> dict[str, np.ndarray]:
        """The whole label arrays of the sequence in file ``rel``, kept (``LABEL_CACHE_BYTES``)."""
        if rel in self._labels:
            self._labels.move_to_end(rel)
            return self._labels[rel]
        names = [*LABEL_FIELDS, "actions", *(n for n in VITAL_LABELS if n in lab)]
        arrays = {name: lab[name][()] for name in names}
        self._labels[rel] = arrays
        held = sum(a.nbytes for seq in self._labels.values() for a in seq.values())
        while held > LABEL_CACHE_BYTES and len(self._labels) > 1:
            _, gone = self._labels.popitem(last=False)
            held -= sum(a.nbytes for a in gone.values())
        return arrays

    def _precomputed(self, sequence_id: str, labels: h5py.Group) -> dict[str, np.ndarray]:
        """A sequence's precomputed boxes [T, slots or people, 4] by view (see the class)."""
        with np.load(self.boxes_dir / f"{sequence_id}.npz") as z:
            boxes = {k: z[k] for k in ("boxes_horizontal", "boxes_vertical", "centers_m", "active")}
        if not self.match_people:
            return boxes
        names = list(self.manifest["keypoint_names"])
        hips = [names.index("r_hip"), names.index("l_hip")]
        pelvis = labels["keypoints"][()][:, :, hips].mean(axis=2)
        slot = match_tracks_to_people(
            boxes["centers_m"], boxes["active"], pelvis, labels["present"][()]
        )
        out = {}
        for view in ("boxes_horizontal", "boxes_vertical"):
            picked = np.take_along_axis(boxes[view], np.maximum(slot, 0)[..., None], axis=1)
            out[view] = np.where(slot[..., None] >= 0, picked, 0.0).astype(np.float32)
        return out

    def clip(self, k: int | tuple[int, int]) -> ClipIndex:
        """Clip ``k``, or for a pair ``(k, shift)`` clip ``k`` moved by ``shift`` frames and kept
        inside its sequence (its first frame from 0 to the sequence's length less the clip's)."""
        if isinstance(k, tuple):
            k, shift = k
            c = self.clips[k]
            last = self._frames[c.sequence_id] - c.length
            return replace(c, start=min(max(c.start + int(shift), 0), last))
        return self.clips[k]

    def __getitem__(self, k: int | tuple[int, int]) -> dict:
        c = self.clip(k)
        try:
            return self._item(c)
        except (OSError, KeyError) as exc:  # h5py's errors on a damaged file
            raise damaged_file_error(self.root / c.file, exc) from None

    def _item(self, c: ClipIndex) -> dict:
        f = self._file(c.file)
        s = slice(c.start, c.start + c.length)
        seq = self._index[c.sequence_id]
        lab = self._sequence_labels(c.file, f["labels"])
        people = lab["person_ids"].shape[0]
        p = min(people, self.max_people)
        T, P = c.length, self.max_people
        keypoints = np.zeros((T, P, 14, 3), np.float32)
        present = np.zeros((T, P), bool)
        boxes_h = np.zeros((T, P, 4), np.float32)
        boxes_v = np.zeros((T, P, 4), np.float32)
        ids = np.full(P, -1, np.int64)
        keypoints[:, :p] = lab["keypoints"][s, :p]
        present[:, :p] = lab["present"][s, :p]
        if self.boxes_dir is None:
            boxes_h[:, :p] = lab["boxes_horizontal"][s, :p]
            boxes_v[:, :p] = lab["boxes_vertical"][s, :p]
        else:
            if c.sequence_id not in self._boxes:
                self._boxes[c.sequence_id] = self._precomputed(c.sequence_id, f["labels"])
            pre = self._boxes[c.sequence_id]
            q = min(P, pre["boxes_horizontal"].shape[1])
            boxes_h[:, :q] = pre["boxes_horizontal"][s, :q]
            boxes_v[:, :q] = pre["boxes_vertical"][s, :q]
        ids[:p] = lab["person_ids"][:p]
        actions = np.full((T, P), -1, np.int64)
        for person, cls, a, b in lab["actions"]:
            if person < P:
                lo, hi = max(a, c.start), min(b, c.start + T)
                if lo < hi:
                    actions[lo - c.start : hi - c.start, person] = cls
        views = {}
        if self.heatmaps:
            for name, (data, storage) in self._radar_maps(c.file, f).items():
                x = read_power(data, s, storage) if name in VIEWS else data[s]
                views[name] = torch.from_numpy(x)
        vitals = {}
        for name, (dtype, _, _) in VITAL_LABELS.items():
            if name in lab:
                x = np.zeros((T, P), dtype)
                x[:, :p] = lab[name][s, :p]
                vitals[name] = torch.from_numpy(x)
        return {
            **views,
            **vitals,
            "keypoints": torch.from_numpy(keypoints),
            "present": torch.from_numpy(present),
            "boxes_horizontal": torch.from_numpy(boxes_h),
            "boxes_vertical": torch.from_numpy(boxes_v),
            "person_ids": torch.from_numpy(ids),
            "actions": torch.from_numpy(actions),
            "sequence": seq,
            "room": self.rooms[seq],
            "start": c.start,
        }
