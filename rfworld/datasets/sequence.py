"""One sequence: the record written to ``sequences/<id>.h5`` and read back."""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from rfworld.datasets.atomic import atomic_write
from rfworld.datasets.schema import STORAGES, VITAL_LABELS
from rfworld.errors import InputError

POWER_UNITS = "W (received power per pixel after matched filtering and beamforming)"
DB_UNITS = "dB re 1 W (10 log10 of the received power per pixel; -inf where it is 0)"


def encode_power(power_w: np.ndarray, storage: str) -> np.ndarray:
    """Heatmap power [W] as stored: float32 power, or float16 10 log10(P) [dB] (``STORAGES``)."""
    if storage == "float32":
        return np.asarray(power_w, np.float32)
    with np.errstate(divide="ignore"):
        return (10.0 * np.log10(np.asarray(power_w, np.float64))).astype(np.float16)


def damaged_file_error(path, exc: Exception) -> InputError:
    """The one-line error for a sequence file h5py cannot read."""
    first = str(exc).splitlines()[0][:120] if str(exc) else ""
    return InputError(
        f"{path}: unreadable sequence ({type(exc).__name__}: {first}); check the corpus with "
        "validate_dataset and re-run generate_dataset to rewrite damaged files"
    )


def open_sequence(path: str | Path) -> h5py.File:
    """A sequence file opened for reading.

    Raises:
      InputError: a file h5py cannot open (truncated, overwritten), naming it.
    """
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise damaged_file_error(path, exc) from None


def read_power(dataset: h5py.Dataset, selection=(), storage: str | None = None) -> np.ndarray:
    """float32 power [W] of a stored heatmap (or of ``dataset[selection]``), whatever its storage
    (``storage``: the dataset's ``storage`` attribute, when the caller has read it already).

    Raises:
      InputError: the file's data cannot be read (a damaged file), naming the file.
    """
    try:
        x = dataset[selection]
    except OSError as exc:
        raise damaged_file_error(dataset.file.filename, exc) from None
    if (storage or dataset.attrs.get("storage", "float32")) == "float16":
        return db16_power()[np.asarray(x, np.float16).view(np.uint16)]
    return x


@functools.cache
def db16_power() -> np.ndarray:
    """[65536] float32 power [W] of every float16 bit pattern read as dB: 10^(x / 10) in float32,
    looked up instead of computed (the same values, about five times faster than ``np.power``
    on a reader's clips)."""
    db = np.arange(65536, dtype=np.uint32).astype(np.uint16).view(np.float16)
    with np.errstate(invalid="ignore", over="ignore"):
        return np.power(np.float32(10.0), db.astype(np.float32) / np.float32(10.0))


@dataclass(frozen=True)
class SequenceData:
    """Everything stored for one sequence (T frames, P people, K action segments).

    Attributes:
      sequence_id: file stem, unique in the corpus.
      horizontal: [T, depth, azimuth] float32 power [W].
      vertical: [T, depth, elevation] float32 power [W].
      fov_horizontal: [depth, azimuth] bool, inside the field of view.
      fov_vertical: [depth, elevation] bool.
      keypoints: [T, P, 14, 3] float32 keypoints [m] in the radar frame.
      present: [T, P] bool, person in the scene.
      person_ids: [P] int64 identity ids.
      boxes_horizontal: [T, P, 4] float32 (x0, y0, x1, y1) in horizontal-grid pixels (x along azimuth).
      boxes_vertical: [T, P, 4] float32 (x0, y0, x1, y1) in vertical-grid pixels (x along elevation).
      actions: [K, 4] int64 (person index, class id, start frame, end frame exclusive).
      fps: frame rate [1/s].
      room: room id.
      seed: the sequence's seed.
      vitals: per person-frame vital signs by name, each [T, P] (``VITAL_LABELS``: breathing
        and heart rate [1/min], chest-wall displacement [m], breathing event); empty for a
        corpus without them.
      field_horizontal: [T, depth, azimuth] complex64 beamformed field [sqrt(W)], or None.
      field_vertical: [T, depth, elevation] complex64, or None.
    """

    sequence_id: str
    horizontal: np.ndarray
    vertical: np.ndarray
    fov_horizontal: np.ndarray
    fov_vertical: np.ndarray
    keypoints: np.ndarray
    present: np.ndarray
    person_ids: np.ndarray
    boxes_horizontal: np.ndarray
    boxes_vertical: np.ndarray
    actions: np.ndarray
    fps: float
    room: str
    seed: int
    vitals: dict[str, np.ndarray] = field(default_factory=dict)
    field_horizontal: np.ndarray | None = None
    field_vertical: np.ndarray | None = None

    @property
    def num_frames(self) -> int:
        return int(self.horizontal.shape[0])


def _dataset(group: h5py.Group, name: str, data: np.ndarray, **attrs) -> None:
    chunks = None
    if data.ndim == 3 and data.shape[0] > 1:
        chunks = (min(32, data.shape[0]), *data.shape[1:])
    ds = group.create_dataset(
        name,
        data=data,
        chunks=chunks,
        # Byte shuffle + gzip level 1: on 60 s lowres sequences 0.43 s to write and 19.0 MB
        # against 0.64 s and 20.5 MB for plain gzip 4 (noise-like float32 compresses little).
        compression="gzip" if chunks else None,
        compression_opts=1 if chunks else None,
        shuffle=bool(chunks),
        track_times=False,
    )
    for k, v in attrs.items():
        ds.attrs[k] = v


def write_sequence(path: str | Path, seq: SequenceData, storage: str = "float32") -> str:
    """Writes ``seq`` to ``path`` atomically, its heatmaps as ``storage`` (``STORAGES``); returns
    the file's sha256 hex digest.

    The bytes depend only on ``seq`` (no timestamps), so the same data gives the same file.

    Raises:
      InputError: unknown storage.
    """
    if storage not in STORAGES:
        raise InputError(f"storage {storage}: choose one of: {', '.join(STORAGES)}", ("storage",))
    map_units = POWER_UNITS if storage == "float32" else DB_UNITS

    def write(tmp: str) -> None:
        with h5py.File(tmp, "w", track_order=True, libver=("earliest", "v110")) as f:
            f.attrs["fps"] = float(seq.fps)
            f.attrs["room"] = seq.room
            f.attrs["seed"] = int(seq.seed)
            f.attrs["sequence_id"] = seq.sequence_id
            radar = f.create_group("radar", track_order=True)
            for view, dims in (("horizontal", "azimuth"), ("vertical", "elevation")):
                _dataset(
                    radar,
                    view,
                    encode_power(getattr(seq, view), storage),
                    units=map_units,
                    dims=f"time, depth, {dims}",
                    # float32 files carry no storage attribute (their bytes are unchanged)
                    **({"storage": storage} if storage != "float32" else {}),
                )
            for view, dims in (("horizontal", "azimuth"), ("vertical", "elevation")):
                z = getattr(seq, f"field_{view}")
                if z is not None:
                    _dataset(
                        radar,
                        f"field_{view}",
                        np.asarray(z, np.complex64),
                        units="sqrt(W) (beamformed complex field; |field|^2 is the power)",
                        dims=f"time, depth, {dims}",
                    )
            _dataset(radar, "fov_horizontal", seq.fov_horizontal.astype(bool))
            _dataset(radar, "fov_vertical", seq.fov_vertical.astype(bool))
            labels = f.create_group("labels", track_order=True)
            _dataset(
                labels,
                "keypoints",
                seq.keypoints.astype(np.float32),
                units="m",
                frame="radar",
                dims="time, person, keypoint, xyz",
            )
            _dataset(labels, "present", seq.present.astype(bool), dims="time, person")
            _dataset(labels, "person_ids", seq.person_ids.astype(np.int64), dims="person")
            _dataset(
                labels,
                "boxes_horizontal",
                seq.boxes_horizontal.astype(np.float32),
                units="pixel",
                layout="x0, y0, x1, y1 (x: azimuth column, y: depth row)",
            )
            _dataset(
                labels,
                "boxes_vertical",
                seq.boxes_vertical.astype(np.float32),
                units="pixel",
                layout="x0, y0, x1, y1 (x: elevation column, y: depth row)",
            )
            _dataset(
                labels,
                "actions",
                seq.actions.astype(np.int64).reshape(-1, 4),
                layout="person index, class id, start frame, end frame (exclusive)",
            )
            for name, (dtype, units, meaning) in VITAL_LABELS.items():
                if name in seq.vitals:
                    data = np.asarray(seq.vitals[name]).astype(dtype)
                    _dataset(labels, name, data, units=units, dims="time, person", meaning=meaning)

    atomic_write(path, write)
    return file_sha256(path)


def file_sha256(path: str | Path) -> str:
    """sha256 hex digest of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
