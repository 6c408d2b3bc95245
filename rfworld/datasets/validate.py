"""Corpus validation: checksums, shapes, dtypes, finite values, label ranges and splits."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from rfworld.datasets.schema import (
    MANIFEST_NAME,
    SPLITS_DIR,
    VITAL_LABELS,
    read_manifest,
    read_split,
)
from rfworld.datasets.sequence import file_sha256, read_power
from rfworld.datasets.splits import SPLIT_NAMES, check_splits, too_small_splits
from rfworld.errors import InputError


@dataclass
class ValidationReport:
    """What was checked, every fault found, and warnings (what a small corpus lacks by design)."""

    sequences: int = 0
    frames: int = 0
    faults: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.faults

    def lines(self) -> list[str]:
        head = f"{self.sequences} sequences, {self.frames} frames: " + (
            "OK" if self.ok else f"{len(self.faults)} fault(s)"
        )
        return [head, *[f"FAULT {f}" for f in self.faults], *[f"WARN {w}" for w in self.warnings]]


def _check_sequence(path: Path, entry: dict, manifest: dict, report: ValidationReport) -> None:
    sid = entry["id"]
    grids = manifest["grids"]
    n_classes = len(manifest["action_classes"])
    ids = {i["identity_id"] for i in manifest["identities"]}
    with h5py.File(path, "r") as f:
        t = entry["frames"]
        expect = {
            "radar/horizontal": ((t, *grids["horizontal"]["shape"]), (np.float16, np.float32)),
            "radar/vertical": ((t, *grids["vertical"]["shape"]), (np.float16, np.float32)),
            "labels/keypoints": (None, (np.float32,)),
            "labels/present": (None, (np.bool_,)),
            "labels/person_ids": (None, (np.int64, np.int32)),
            "labels/boxes_horizontal": (None, (np.float32,)),
            "labels/boxes_vertical": (None, (np.float32,)),
            "labels/actions": (None, (np.int64, np.int32)),
        }
        for name, (shape, dtypes) in expect.items():
            if name not in f:
                report.faults.append(f"{sid}: missing {name}")
                return
            ds = f[name]
            if shape is not None and ds.shape != shape:
                report.faults.append(f"{sid}: {name} shape {ds.shape}, expected {shape}")
            if ds.dtype.type not in dtypes:
                report.faults.append(f"{sid}: {name} dtype {ds.dtype}")
        for view in ("horizontal", "vertical"):
            x = read_power(f[f"radar/{view}"])
            if not np.isfinite(x).all():
                report.faults.append(f"{sid}: radar/{view} has NaN or Inf")
            if (x < 0).any():
                report.faults.append(f"{sid}: radar/{view} has negative power")
        for view in ("horizontal", "vertical"):
            name = f"radar/field_{view}"
            if name in f:
                z = f[name]
                if z.shape != (t, *grids[view]["shape"]) or z.dtype != np.complex64:
                    report.faults.append(f"{sid}: {name} must be complex64 like radar/{view}")
                elif not np.isfinite(z[()]).all():
                    report.faults.append(f"{sid}: {name} has NaN or Inf")
        p = f["labels/person_ids"].shape[0]
        kp = f["labels/keypoints"][()]
        if kp.shape != (t, p, 14, 3) or not np.isfinite(kp).all():
            report.faults.append(f"{sid}: labels/keypoints must be finite [{t}, {p}, 14, 3]")
        for view in ("horizontal", "vertical"):
            b = f[f"labels/boxes_{view}"][()]
            rows, cols = grids[view]["shape"]
            if b.shape != (t, p, 4):
                report.faults.append(f"{sid}: labels/boxes_{view} shape {b.shape}")
            elif (
                ((b[..., 0] > b[..., 2]) | (b[..., 1] > b[..., 3])).any()
                or (b < 0).any()
                or (b[..., [0, 2]] > cols).any()
                or (b[..., [1, 3]] > rows).any()
            ):
                report.faults.append(f"{sid}: labels/boxes_{view} outside the grid or inverted")
        for pid in f["labels/person_ids"][()]:
            if int(pid) not in ids:
                report.faults.append(f"{sid}: person id {pid} not among the manifest identities")
        for person, cls, a, b in f["labels/actions"][()].reshape(-1, 4):
            if not (0 <= person < p and 0 <= cls < n_classes and 0 <= a < b <= t):
                report.faults.append(f"{sid}: action row {[person, cls, a, b]} out of range")
        for name, (dtype, _, _) in VITAL_LABELS.items():
            if name in f["labels"]:
                x = f["labels"][name]
                if x.shape != (t, p) or x.dtype != dtype:
                    report.faults.append(
                        f"{sid}: labels/{name} must be {np.dtype(dtype)} [{t}, {p}]"
                    )
                elif not np.isfinite(x[()]).all() or (x[()] < 0).any():
                    report.faults.append(f"{sid}: labels/{name} must be finite and >= 0")
        if float(f.attrs["fps"]) != float(entry["fps"]) or f.attrs["room"] != entry["room"]:
            report.faults.append(f"{sid}: file attributes disagree with the manifest")


def validate_corpus(corpus_dir: str | Path) -> ValidationReport:
    """Checks a whole corpus (its directory or its ``manifest.json``) and returns the report
    (``report.ok`` is False on any fault).

    Raises:
      InputError: no corpus at ``corpus_dir``.
    """
    root = Path(corpus_dir)
    if root.name == MANIFEST_NAME and root.is_file():
        root = root.parent
    manifest = read_manifest(root)
    report = ValidationReport()
    if not manifest.get("complete", False):
        report.faults.append("manifest: generation did not finish (complete = false); rerun it")
    known = set()
    for entry in manifest["sequences"]:
        known.add(entry["id"])
        report.sequences += 1
        report.frames += int(entry["frames"])
        path = root / entry["file"]
        if not path.is_file():
            report.faults.append(f"{entry['id']}: missing file {entry['file']}")
            continue
        if file_sha256(path) != entry["sha256"]:
            report.faults.append(f"{entry['id']}: sha256 mismatch (corrupt or changed file)")
            continue
        try:
            _check_sequence(path, entry, manifest, report)
        except (OSError, InputError) as exc:
            report.faults.append(f"{entry['id']}: unreadable HDF5 ({exc})")
    splits = {}
    for split in SPLIT_NAMES:
        try:
            read_split(root, split)
        except InputError:
            continue
        splits[split] = json.loads((root / SPLITS_DIR / f"{split}.json").read_text())
    by_id = {e["id"]: e for e in manifest["sequences"]}
    # A split the corpus's size leaves empty (too few identities, rooms or sessions) is what the
    # generator makes and warns of: a warning here, not a fault.
    cfg = manifest.get("config", {})
    small = frozenset(
        too_small_splits(
            manifest["sequences"], cfg.get("subjects", 0), cfg.get("rooms", 0), manifest["seed"]
        )
    )
    report.faults.extend(check_splits(splits, by_id, len(manifest["identities"]), small))
    report.warnings.extend(
        f"splits/{name}.json is empty: the corpus is too small for it"
        for name in sorted(small)
        if name in splits and not splits[name].get("sequences")
    )
    return report
