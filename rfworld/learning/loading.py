"""A run's clips and their order: the split's dataset with its ROI source, seeded epoch orders
(with the clips' seeded jitter), and one loader iterated once for the whole run (its workers are
not restarted each epoch), its maps read from the files or held on the device.

``cfg`` is the run's ``rfworld.learning.train.TrainConfig`` (read here: ``clip_len``, ``boxes``,
``batch_size``, ``num_workers``, ``heatmap_store``)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import torch
from torch.utils.data import DataLoader

from rfworld.datasets.reader import RadarClipDataset
from rfworld.datasets.schema import read_split
from rfworld.errors import InputError
from rfworld.learning.resident import ResidentMaps
from rfworld.learning.tracker import ensure_tracks


class EpochSampler(torch.utils.data.Sampler):
    """A seeded permutation per epoch (``set_epoch``, as ``DistributedSampler``): every epoch's
    order depends on the seed and epoch only, so a resumed run sees the same batches."""

    def __init__(self, size: int, seed: int):
        self.size, self.seed, self.epoch = size, seed, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __iter__(self):
        g = torch.Generator().manual_seed(self.seed * 1000 + self.epoch)
        return iter(torch.randperm(self.size, generator=g).tolist())

    def __len__(self) -> int:
        return self.size


class RunBatches(torch.utils.data.Sampler):
    """The batches of epochs ``start`` to ``stop`` - 1 back to back, each epoch's order from
    ``sampler.set_epoch`` (an :class:`EpochSampler` or ``DistributedSampler``) cut into batches of
    ``batch_size`` (the last one short), so that one loader iterator serves the whole run and its
    workers load the next epoch's first batches while the current epoch ends.

    With ``jitter`` > 0 every index becomes a pair ``(k, shift)`` (``RadarClipDataset``'s
    shifted clip): each clip's start moves by a shift drawn uniformly from -jitter to +jitter
    frames, anew each epoch from ``seed`` and the epoch alone (a resumed run sees the same clips),
    so the clips' boundaries fall elsewhere every epoch."""

    def __init__(
        self, sampler, batch_size: int, start: int, stop: int, jitter: int = 0, seed: int = 0
    ):
        self.sampler, self.batch_size, self.start, self.stop = sampler, batch_size, start, stop
        self.jitter, self.seed = int(jitter), int(seed)
        self.per_epoch = math.ceil(len(sampler) / batch_size)

    def _order(self, epoch: int) -> list:
        self.sampler.set_epoch(epoch)
        order = list(self.sampler)
        if self.jitter <= 0:
            return order
        g = torch.Generator().manual_seed(JITTER_SEED_OFFSET + self.seed * 1000 + epoch)
        shifts = torch.randint(-self.jitter, self.jitter + 1, (len(order),), generator=g)
        return list(zip(order, shifts.tolist(), strict=True))

    def __iter__(self):
        for epoch in range(self.start, self.stop):
            order = self._order(epoch)
            for i in range(0, len(order), self.batch_size):
                yield order[i : i + self.batch_size]

    def __len__(self) -> int:
        return (self.stop - self.start) * self.per_epoch


JITTER_SEED_OFFSET = 7_919_000
"""Added to the epoch's seed for the clip shifts: a stream apart from the epoch order's."""


def _reading(ds, workers: int, pin: bool, generator, **batching) -> DataLoader:
    """A DataLoader of ``ds`` read by ``workers`` processes (each keeping 4 batches ahead),
    page-locked for a GPU (``pin``), its workers seeded by ``generator`` (None: the global
    RNG); ``batching`` is the DataLoader's batch_size or batch_sampler."""
    return DataLoader(
        ds,
        num_workers=workers,
        pin_memory=pin,
        prefetch_factor=4 if workers > 0 else None,
        generator=generator,
        **batching,
    )


def _loader(
    ds: RadarClipDataset,
    cfg,
    batches: RunBatches,
    pin: bool,
    generator: torch.Generator | None = None,
) -> DataLoader:
    """One loader, iterated once, for the whole run (no stall at epoch starts: the workers keep
    prefetching across them); batches are page-locked for a GPU (``pin``) so copies run
    asynchronously. ``generator`` seeds the workers (None: the global RNG)."""
    return _reading(ds, cfg.num_workers, pin, generator, batch_sampler=batches)


def batch_stream(
    ds: RadarClipDataset, cfg, run_batches: RunBatches, dev: torch.device, progress: bool
):
    """The run's batch iterator, and what holding the maps took (the metrics'
    ``heatmaps_held_gib`` and ``heatmaps_load_s``; else nothing): with
    ``cfg.heatmap_store`` ``device`` the training split's maps are held on ``dev``, the loader
    reads labels only and each batch gets its maps there (``ResidentMaps.fill``)."""
    if cfg.heatmap_store == "files":
        return iter(_loader(ds, cfg, run_batches, pin=dev.type == "cuda")), {}
    t0 = time.perf_counter()
    resident = ResidentMaps(ds, dev, cfg.num_workers, progress)
    held = {"heatmaps_held_gib": resident.bytes / 2**30,
            "heatmaps_load_s": time.perf_counter() - t0}  # fmt: skip
    labels = _loader(ds.without_heatmaps(), cfg, run_batches, pin=dev.type == "cuda")
    return map(resident.fill, labels), held


def in_order(
    ds: RadarClipDataset, batch_size: int, num_workers: int = 0, pin: bool = False
) -> DataLoader:
    """The clips of ``ds`` in order, in batches of ``batch_size``, read by ``num_workers``
    processes (0: this one) for validation and evaluation: the same batches whatever the
    worker count. Its own generator seeds the workers, so the global RNG (training's) is left
    alone."""
    if num_workers < 0:
        raise InputError(f"num_workers: {num_workers} (need 0 or more)", ("num_workers",))
    return _reading(ds, num_workers, pin, torch.Generator(), batch_size=batch_size)


def _dataset(
    data_dir: str | Path,
    split: str,
    cfg,
    stride: int,
    progress: bool = False,
    within: list[str] | None = None,
    match_people: bool = True,
    max_people: int = 1,
) -> RadarClipDataset:
    """A split's clips (only its sequences in ``within``, when given) with the configured ROI
    source (tracking and caching what is missing); tracker boxes matched to the labelled people
    (``match_people``, for supervised tasks) or in the tracker's own slot order (pretraining)."""
    ids = read_split(data_dir, split)
    if within is not None:
        ids = [i for i in ids if i in set(within)]
        if not ids:
            raise InputError(f"split {split!r} has no sequence of the task's training split")
    # Checks the clips first: a bad clip length fails before any tracking is done or cached.
    ds = RadarClipDataset(
        data_dir, split, cfg.clip_len, stride, max_people=max_people, sequence_ids=ids
    )
    if cfg.boxes == "truth":
        return ds
    boxes_dir = ensure_tracks(data_dir, ids, progress=progress)
    return RadarClipDataset(
        data_dir,
        split,
        cfg.clip_len,
        stride,
        max_people=max_people,
        sequence_ids=ids,
        boxes_dir=boxes_dir,
        match_people=match_people,
    )
