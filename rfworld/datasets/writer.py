"""The corpus writer: output-directory checks, sequences written atomically, the manifest and splits.

A corpus is written sequence by sequence. After each one the manifest is replaced atomically, so a
killed run leaves a valid corpus of the finished sequences; running the same command again skips
sequences whose file matches its recorded sha256 and writes the rest.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from rfworld.datasets.atomic import atomic_write_json
from rfworld.datasets.card import write_card
from rfworld.datasets.schema import (
    MANIFEST_NAME,
    SCHEMA_VERSION,
    SEQUENCES_DIR,
    SPLITS_DIR,
)
from rfworld.datasets.sequence import SequenceData, file_sha256, write_sequence
from rfworld.errors import InputError


def check_output_dir(out_dir: str | Path, config: dict, defaults: dict | None = None) -> bool:
    """Checks that ``out_dir`` may receive this corpus, creating nothing.

    Returns:
      True when ``out_dir`` already holds an rfworld corpus with the same config (resume; a
      field its config lacks counts at its value in ``defaults``).

    Raises:
      InputError: a file in the way, a non-empty directory that is not an rfworld corpus, a corpus of
        another config, or a location that cannot be written.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"out {out}: exists and is not a directory", ("out",))
    if out.is_dir() and any(out.iterdir()):
        manifest = out / MANIFEST_NAME
        if not manifest.is_file():
            raise InputError(
                f"out {out}: directory is not empty and is not an rfworld corpus", ("out",)
            )
        try:
            existing = json.loads(manifest.read_text())
        except (OSError, json.JSONDecodeError):
            raise InputError(f"out {out}: unreadable {MANIFEST_NAME}", ("out",)) from None
        if {**(defaults or {}), **existing.get("config", {})} != config:
            raise InputError(
                f"out {out}: holds an rfworld corpus made with another config; "
                "use a new directory or the same flags",
                ("out",),
            )
        return True
    parent = out if out.is_dir() else out.parent
    while not parent.exists():
        parent = parent.parent
    if not os.access(parent, os.W_OK):
        raise InputError(f"out {out}: {parent} is not writable", ("out",))
    return False


def write_entry(
    out: str | Path,
    seq: SequenceData,
    subjects: list[int],
    room_index: int,
    storage: str = "float32",
) -> dict:
    """Writes one sequence file into corpus ``out`` (atomically, heatmaps as ``storage``) and
    returns its manifest entry."""
    rel = f"{SEQUENCES_DIR}/{seq.sequence_id}.h5"
    digest = write_sequence(Path(out) / rel, seq, storage)
    return {
        "id": seq.sequence_id,
        "file": rel,
        "sha256": digest,
        "frames": seq.num_frames,
        "fps": seq.fps,
        "room": seq.room,
        "room_index": int(room_index),
        "subjects": [int(s) for s in subjects],
        "seed": int(seq.seed),
    }


class CorpusWriter:
    """Writes one corpus into ``out_dir``.

    Args:
      out_dir: corpus directory (checked with :func:`check_output_dir` first).
      header: manifest fields other than ``sequences`` (schema_version is set here).
    """

    def __init__(self, out_dir: str | Path, header: dict):
        self.out = Path(out_dir)
        self.header = {**header, "schema_version": SCHEMA_VERSION}
        self.sequences: dict[str, dict] = {}
        manifest = self.out / MANIFEST_NAME
        if manifest.is_file():
            for entry in json.loads(manifest.read_text()).get("sequences", []):
                self.sequences[entry["id"]] = entry

    def is_done(self, sequence_id: str) -> bool:
        """True when the sequence's file exists and matches its recorded checksum."""
        entry = self.sequences.get(sequence_id)
        if entry is None:
            return False
        path = self.out / entry["file"]
        return path.is_file() and file_sha256(path) == entry["sha256"]

    def start(self) -> None:
        """Creates the directories, removes temporary files a killed run left, and writes the
        manifest of what is finished so far."""
        (self.out / SEQUENCES_DIR).mkdir(parents=True, exist_ok=True)
        (self.out / SPLITS_DIR).mkdir(exist_ok=True)
        for folder in (self.out, self.out / SEQUENCES_DIR, self.out / SPLITS_DIR):
            for stale in folder.glob(".*.tmp"):
                stale.unlink()
        self._write_manifest(complete=False)

    def add(self, seq: SequenceData, subjects: list[int], room_index: int) -> None:
        """Writes one sequence (its people's identity ids, the first the primary subject, and its
        room's index) and records it in the manifest."""
        self.record(write_entry(self.out, seq, subjects, room_index))

    def record(self, entry: dict) -> None:
        """Records a sequence file already written by :func:`write_entry` (in any process)."""
        self.sequences[entry["id"]] = entry
        self._write_manifest(complete=False)

    def finish(self, splits: dict[str, dict], card: bool = True) -> None:
        """Writes the splits (name -> ``{"sequences": [...], ...}``), the dataset card (unless
        ``card`` is False) and marks the manifest complete."""
        for name, record in splits.items():
            atomic_write_json(self.out / SPLITS_DIR / f"{name}.json", record)
        if card:
            write_card(self.out, {**self.header, "sequences": self._entries()})
        self._write_manifest(complete=True)

    def _entries(self) -> list[dict]:
        return [self.sequences[k] for k in sorted(self.sequences)]

    def _write_manifest(self, complete: bool) -> None:
        manifest = {
            **self.header,
            "complete": complete,
            "sequences": self._entries(),
        }
        atomic_write_json(self.out / MANIFEST_NAME, manifest)
