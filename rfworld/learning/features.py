"""Frozen-encoder features computed once per clip, for the fixed-feature setting.

With the encoder frozen (weights fixed, batch norm on its stored statistics, no augmentation of the
task's clips) a clip's feature maps are the same in every epoch, so a task head trained for many
epochs on few labels need not run the encoder more than once per clip: the head's epochs then cost
little beside the loader. Clips are keyed by their sequence index and first frame (the
``sequence`` and ``start`` fields of a :class:`rfworld.datasets.reader.RadarClipDataset` batch).
"""

from __future__ import annotations

import torch
from torch import nn

# 4 GiB of feature maps on the CPU; clips beyond a cache's budget are encoded every time.
DEFAULT_MAX_BYTES = 4 << 30
CUDA_MEMORY_SHARE = 5  # on CUDA a cache may take 1/5 of the card's memory (if more than 4 GiB)


def default_max_bytes(device: torch.device) -> int:
    """A cache's budget [B] on ``device``: 4 GiB, or a fifth of a CUDA card's memory if more
    (at width 16 an rfpose clip's features take 11 MB in bf16 and 22 MB in float32)."""
    if device.type == "cuda":
        total = torch.cuda.get_device_properties(device).total_memory
        return max(DEFAULT_MAX_BYTES, total // CUDA_MEMORY_SHARE)
    return DEFAULT_MAX_BYTES


def _clip_keys(batch: dict) -> list[tuple[int, int]]:
    """Each clip of ``batch`` as (sequence index, first frame), the cache's key."""
    return list(zip(batch["sequence"].tolist(), batch["start"].tolist(), strict=True))


class FeatureCache:
    """Per-clip encoder outputs {view: [C, T, h, w]} on the device they were computed on.

    Attributes:
      max_bytes: the most feature bytes kept [B] (None: :func:`default_max_bytes` of the device
        of the first features); later clips are encoded every time.
      hits, misses: batches served from the cache alone, and batches that ran the encoder (on
        their clips not in the cache only).
      clips_encoded: clips the encoder ran on.
    """

    def __init__(self, max_bytes: int | None = None):
        if max_bytes is not None and max_bytes < 0:
            raise ValueError(f"max_bytes must be >= 0 (got {max_bytes})")
        self.max_bytes = None if max_bytes is None else int(max_bytes)
        self.bytes = 0
        self.hits = self.misses = self.clips_encoded = 0
        self._store: dict[tuple[int, int], dict[str, torch.Tensor]] = {}

    def __len__(self) -> int:
        return len(self._store)

    def holds(self, batch: dict) -> bool:
        """Whether every clip of ``batch`` is kept."""
        return all(k in self._store for k in _clip_keys(batch))

    def stats(self) -> dict:
        """The counters and sizes, for a run's metrics."""
        return {
            "clips": len(self),
            "bytes": self.bytes,
            "max_bytes": self.max_bytes,
            "hits": self.hits,
            "misses": self.misses,
            "clips_encoded": self.clips_encoded,
        }

    def __call__(
        self, encoder: nn.Module, x: dict[str, torch.Tensor], batch: dict
    ) -> dict[str, torch.Tensor]:
        """The encoder's output for the batch's clips, {view: [B, C, T, h, w]}: clips in the cache
        are gathered from it, the encoder runs (without gradients; it is frozen) on the others
        only, and their outputs are kept while they fit."""
        keys = _clip_keys(batch)
        missing = [i for i, k in enumerate(keys) if k not in self._store]
        if not missing:
            self.hits += 1
            views = self._store[keys[0]].keys()
            return {v: torch.stack([self._store[k][v] for k in keys]) for v in views}
        self.misses += 1
        self.clips_encoded += len(missing)
        with torch.no_grad():
            if len(missing) == len(keys):
                new = encoder(x)
            else:
                rows = torch.tensor(missing, device=next(iter(x.values())).device)
                new = encoder({v: t.index_select(0, rows) for v, t in x.items()})
        if self.max_bytes is None:
            self.max_bytes = default_max_bytes(next(iter(new.values())).device)
        fresh = {}
        for j, i in enumerate(missing):
            one = {v: f[j].detach() for v, f in new.items()}
            fresh[keys[i]] = one
            size = sum(t.numel() * t.element_size() for t in one.values())
            if keys[i] not in self._store and self.bytes + size <= self.max_bytes:
                self._store[keys[i]] = {v: t.clone() for v, t in one.items()}
                self.bytes += size
        if len(missing) == len(keys):
            return new
        rows = [fresh[k] if k in fresh else self._store[k] for k in keys]
        return {v: torch.stack([r[v] for r in rows]).to(new[v].dtype) for v in new}


def frozen_features(
    cache: FeatureCache | None, model: nn.Module, x: dict[str, torch.Tensor], batch: dict
) -> dict[str, torch.Tensor] | None:
    """``model.encoder``'s features for the batch from ``cache``, the encoder in eval mode (batch
    norm on its stored statistics); None without a cache, or (the encoder still put in eval
    mode) for a model whose encoder reads window crops (``window_px`` > 0: no whole-map features
    to reuse); the model then encodes x itself."""
    if cache is None:
        return None
    model.encoder.eval()
    if getattr(model, "window_px", 0):
        return None
    return cache(model.encoder, x, batch)
