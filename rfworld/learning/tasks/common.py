"""What the action and re-ID heads share: each frame's ROI features of both views, and a task
checkpoint restored for evaluation."""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

from rfworld.datasets.schema import read_manifest
from rfworld.learning.checkpoint import load_checkpoint
from rfworld.learning.model import (
    FEATURE_STRIDE,
    VIEWS,
    ModelConfig,
    ResBlock2d,
    check_window_grids,
    crop_rois,
    roi_boxes,
)
from rfworld.learning.train import TrainConfig, _device


class FrameFeatures(nn.Module):
    """Per-frame ROI features of both views (``ModelConfig.roi_window_m``: at the boxes or in a
    fixed window around them), pooled to ``task_pool`` x ``task_pool`` bins per view and
    flattened: [B, T, F] with F = ``size(cfg, C)``."""

    def __init__(self, cfg: ModelConfig, channels: int, grids: dict | None = None):
        super().__init__()
        self.cfg, self.grids = cfg, grids
        self.blocks = nn.ModuleDict({v: ResBlock2d(channels) for v in VIEWS})
        self.pool = nn.AdaptiveAvgPool2d(cfg.task_pool)
        check_window_grids(grids, cfg.roi_window_m)  # here, not at the first forward pass

    @staticmethod
    def size(cfg: ModelConfig, channels: int) -> int:
        return 2 * channels * cfg.task_pool**2

    def forward(
        self, feats: dict[str, torch.Tensor], boxes: dict[str, torch.Tensor]
    ) -> torch.Tensor:
        b, t = boxes["horizontal"].shape[:2]
        at = roi_boxes(boxes, self.grids, self.cfg.roi_window_m)
        parts = []
        for v in VIEWS:
            rois = crop_rois(feats[v], at[v], self.cfg.roi_size, 1.0 / FEATURE_STRIDE)
            parts.append(self.pool(self.blocks[v](rois.flatten(0, 1))).view(b, t, -1))
        return torch.cat(parts, -1)


def restore(checkpoint, data_dir, device):
    """(checkpoint state, device, training config, corpus manifest) of a task checkpoint."""
    state = load_checkpoint(checkpoint)
    dev = _device(device)
    known = {f.name for f in dataclasses.fields(TrainConfig)}
    cfg = TrainConfig(**{k: v for k, v in state["config"].items() if k in known})
    manifest = read_manifest(data_dir)
    return state, dev, cfg, manifest
