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

DEFAULT_MAX_BYTES = 4 << 30  # 4 GiB of feature maps; clips beyond it are encoded every time


class FeatureCache:
    """Per-clip encoder outputs {view: [C, T, h, w]} on the device they were computed on.

    Attributes:
      max_bytes: the most feature bytes kept [B]; later clips are encoded every time.
      hits, misses: batches served from the cache, and batches that ran the encoder.
    """

    def __init__(self, max_bytes: int = DEFAULT_MAX_BYTES):
        if max_bytes < 0:
            raise ValueError(f"max_bytes must be >= 0 (got {max_bytes})")
        self.max_bytes = int(max_bytes)
        self.bytes = 0
        self.hits = self.misses = 0
        self._store: dict[tuple[int, int], dict[str, torch.Tensor]] = {}

    def __len__(self) -> int:
        return len(self._store)

    def __call__(
        self, encoder: nn.Module, x: dict[str, torch.Tensor], batch: dict
    ) -> dict[str, torch.Tensor]:
        """The encoder's output for the batch's clips, {view: [B, C, T, h, w]}: gathered from
        the cache when every clip is in it, else the encoder runs (without gradients; it is
        frozen) and its outputs are kept while they fit."""
        keys = list(zip(batch["sequence"].tolist(), batch["start"].tolist(), strict=True))
        if all(k in self._store for k in keys):
            self.hits += 1
            views = self._store[keys[0]].keys()
            return {v: torch.stack([self._store[k][v] for k in keys]) for v in views}
        self.misses += 1
        with torch.no_grad():
            feats = encoder(x)
        for i, k in enumerate(keys):
            one = {v: f[i].detach().clone() for v, f in feats.items()}
            size = sum(t.numel() * t.element_size() for t in one.values())
            if k not in self._store and self.bytes + size <= self.max_bytes:
                self._store[k] = one
                self.bytes += size
        return feats


def frozen_features(
    cache: FeatureCache | None, model: nn.Module, x: dict[str, torch.Tensor], batch: dict
) -> dict[str, torch.Tensor] | None:
    """``model.encoder``'s features for the batch from ``cache``, the encoder in eval mode (batch
    norm on its stored statistics); None without a cache (the model then encodes x itself)."""
    if cache is None:
        return None
    model.encoder.eval()
    return cache(model.encoder, x, batch)
