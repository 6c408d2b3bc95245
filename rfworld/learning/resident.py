"""A split's heatmaps held in the training device's memory (``TrainConfig.heatmap_store``
``device``): every sequence's maps are read from its file once, as stored (float16 dB bit
patterns or float32 power), and each batch's clips are cut there by index, so the loader's
workers read labels only and the card no longer waits for them.

The maps a batch gets are the reader's bit for bit: float16 storage is turned into power [W] by
the reader's own table (``rfworld.datasets.sequence.db16_power``), looked up on the device."""

from __future__ import annotations

import os

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from rfworld.datasets.reader import RadarClipDataset
from rfworld.datasets.schema import VIEWS
from rfworld.datasets.sequence import damaged_file_error, db16_power, open_sequence
from rfworld.errors import InputError

HEATMAP_STORES = ("files", "device")
"""Where a run's training clips get their heatmaps: ``files`` (the loader's workers read them
with the labels) or ``device`` (:class:`ResidentMaps`)."""

MEMORY_SHARE = 0.8
"""The most of the device's free memory (the host's available memory on a CPU) the maps may
take: the rest is the model's and the batches'."""


class _StoredMaps(Dataset):
    """Item k: sequence k's whole heatmaps as stored, {view: [T, rows, cols] int16 bit
    patterns (float16 storage) or float32 power}, with each view's storage."""

    def __init__(self, ds: RadarClipDataset):
        self.root = ds.root
        self.files = {e["id"]: e["file"] for e in ds.manifest["sequences"]}
        self.ids = ds.sequence_ids

    def __len__(self) -> int:
        return len(self.ids)

    def __getitem__(self, k: int) -> dict:
        path = self.root / self.files[self.ids[k]]
        with open_sequence(path) as f:
            out = {}
            for view in VIEWS:
                data = f["radar"][view]
                storage = data.attrs.get("storage", "float32")
                try:
                    x = data[()]
                except OSError as exc:
                    raise damaged_file_error(path, exc) from None
                x = x.view(np.int16) if storage == "float16" else np.asarray(x, np.float32)
                out[view] = (torch.from_numpy(x), storage)
        return out


def _available_bytes(device: torch.device) -> int:
    """Free memory [bytes] on ``device`` (a CPU: the host's available physical memory)."""
    if device.type == "cuda":
        return int(torch.cuda.mem_get_info(device)[0])
    return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))


class ResidentMaps:
    """The heatmaps of every sequence of ``ds`` on ``device``, filled into batches of its clips.

    Args:
      ds: the run's clips (all of one length, ``ds.clip_len``).
      device: where the maps are held and the batches' maps are made.
      workers: processes that read the files (0: this one).
      progress: a bar over the sequences read.

    Raises:
      InputError: the maps need more than ``MEMORY_SHARE`` of the device's free memory, the
        corpus mixes storages, or a file cannot be read.
    """

    def __init__(
        self, ds: RadarClipDataset, device: torch.device, workers: int = 0, progress: bool = False
    ):
        from tqdm import tqdm

        self.device, self.clip_len = device, ds.clip_len
        entries = {e["id"]: e for e in ds.manifest["sequences"]}
        frames = [int(entries[s]["frames"]) for s in ds.sequence_ids]
        self.offsets = torch.tensor(np.cumsum([0, *frames[:-1]]), dtype=torch.long, device=device)
        total = int(sum(frames))
        shapes = {v: tuple(ds.grids[v].shape) for v in VIEWS}
        stored = _StoredMaps(ds)
        with open_sequence(ds.root / entries[ds.sequence_ids[0]]["file"]) as f:  # attributes only
            self.storage = {v: f["radar"][v].attrs.get("storage", "float32") for v in VIEWS}
        dtypes = {v: torch.int16 if self.storage[v] == "float16" else torch.float32 for v in VIEWS}
        need = sum(total * r * c * dtypes[v].itemsize for v, (r, c) in shapes.items())
        free = _available_bytes(device)
        if need > MEMORY_SHARE * free:
            raise InputError(
                f"heatmap_store device: the split's maps need {need / 2**30:.1f} GiB, more than "
                f"{MEMORY_SHARE:.0%} of the {free / 2**30:.1f} GiB free on {device}; use "
                "heatmap_store files or a smaller split",
                ("heatmap_store",),
            )
        self.maps = {
            v: torch.empty((total, *shapes[v]), dtype=dtypes[v], device=device) for v in VIEWS
        }
        self.table = torch.from_numpy(db16_power()).to(device)
        reading = DataLoader(
            stored, batch_size=None, num_workers=workers, prefetch_factor=2 if workers else None
        )
        bar = tqdm(reading, total=len(stored), desc="heatmaps to " + str(device),
                   unit="seq", disable=not progress)  # fmt: skip
        for k, item in enumerate(bar):
            lo, n = int(self.offsets[k]), frames[k]
            for v in VIEWS:
                x, storage = item[v]
                if x.shape[0] != n:
                    raise InputError(
                        f"{ds.root}: {ds.sequence_ids[k]} holds {x.shape[0]} {v} frames, its "
                        f"manifest entry {n}; check the corpus with validate_dataset"
                    )
                if storage != self.storage[v]:
                    raise InputError(
                        f"{ds.root}: heatmap_store device needs one storage per view; "
                        f"{ds.sequence_ids[k]} stores {v} as {storage}, the first file as "
                        f"{self.storage[v]}",
                        ("heatmap_store",),
                    )
                self.maps[v][lo : lo + n].copy_(x)
        self.bytes = need

    def fill(self, batch: dict) -> dict:
        """``batch`` (the loader's, without heatmaps: its ``sequence`` and ``start`` name the
        clips) with ``horizontal`` and ``vertical`` [B, T, rows, cols] float32 power [W] on the
        device, the values the reader gives."""
        seq = torch.as_tensor(batch["sequence"], device=self.device)
        start = torch.as_tensor(batch["start"], device=self.device)
        steps = torch.arange(self.clip_len, device=self.device)
        frames = (self.offsets[seq] + start)[:, None] + steps  # [B, T]
        out = dict(batch)
        for v in VIEWS:
            x = self.maps[v][frames.flatten()]
            if self.storage[v] == "float16":
                x = self.table[x.long() & 0xFFFF]
            out[v] = x.view(*frames.shape, *x.shape[1:])
        return out
