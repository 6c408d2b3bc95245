"""What the action and re-ID heads share: each frame's ROI features of both views, and a task
checkpoint restored for evaluation."""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

from rfworld.datasets.schema import read_manifest
from rfworld.learning.checkpoint import load_checkpoint
from rfworld.learning.model import (
    ENCODER_INPUTS,
    FEATURE_STRIDE,
    VIEWS,
    ModelConfig,
    ResBlock2d,
    check_window_grids,
    crop_rois,
    encode_windows,
    pack_people,
    per_person,
    roi_boxes,
    window_pixels,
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
        self,
        feats: dict[str, torch.Tensor],
        boxes: dict[str, torch.Tensor],
        rois: dict[str, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """feats {view: [B, C, T, h, w]}, boxes {view: [B, T, 4]} [pixels] -> [B, T, F]; ``rois``
        {view: [B, T, 4]} [input pixels of feats]: where to read instead of the boxes' ROIs (the
        whole crop, when feats are of window crops)."""
        b, t = boxes["horizontal"].shape[:2]
        at = roi_boxes(boxes, self.grids, self.cfg.roi_window_m) if rois is None else rois
        parts = []
        for v in VIEWS:
            bins = crop_rois(feats[v], at[v], self.cfg.roi_size, 1.0 / FEATURE_STRIDE)
            parts.append(self.pool(self.blocks[v](bins.flatten(0, 1))).view(b, t, -1))
        return torch.cat(parts, -1)


def window_side_px(cfg: ModelConfig, grids: dict | None) -> int:
    """0 where the encoder reads whole maps, else the side [pixels] of the window crops it reads
    (``ModelConfig.encoder_input`` ``window``; ``window_pixels``).

    Raises:
      ValueError: an unknown encoder input, or a window input without a window or the grids.
    """
    if cfg.encoder_input not in ENCODER_INPUTS:
        raise ValueError(
            f"encoder_input: unknown {cfg.encoder_input!r}; choose one of: "
            f"{', '.join(ENCODER_INPUTS)}"
        )
    if cfg.encoder_input == "map":
        return 0
    check_window_grids(grids, cfg.roi_window_m)
    return window_pixels(grids, cfg.roi_window_m)


def per_person_frames(model: nn.Module, x, boxes, feats, head, tail: tuple) -> torch.Tensor:
    """``head(frame features [N, T, F], boxes {view: [N, T, 4]}) -> [N, *tail]`` of a task model
    (its ``encoder``, ``frames`` (``FrameFeatures``) and ``window_px``) for boxes {view: [B, T,
    4]} (-> [B, *tail]) or {view: [B, T, P, 4]} (-> [B, P, *tail]), maps x {view: [B, T, H, W]}.
    ``feats``: the encoder's output for the whole maps when already known (a frozen encoder's);
    with window crops (``window_px`` > 0) the encoder reads each person's windows instead, the
    people of a batch packed into one pass (zeros for a slot without a box in its clip)."""
    single = boxes["horizontal"].dim() == 3
    cfg, grids = model.frames.cfg, model.frames.grids
    if model.window_px:

        def clips(maps, box):
            f, whole, _ = encode_windows(
                model.encoder, maps, box, grids, cfg.roi_window_m, model.window_px
            )
            return head(model.frames(f, box, whole), box)

        people = {v: b[:, :, None] for v, b in boxes.items()} if single else boxes
        out = pack_people(x, people, clips, tail)
        return out[:, 0] if single else out
    feats = model.encoder(x) if feats is None else feats

    def one(box):
        return head(model.frames(feats, box), box)

    return one(boxes) if single else per_person(boxes, one, axis=1)


def restore(checkpoint, data_dir, device):
    """(checkpoint state, device, training config, corpus manifest) of a task checkpoint."""
    state = load_checkpoint(checkpoint)
    dev = _device(device)
    known = {f.name for f in dataclasses.fields(TrainConfig)}
    cfg = TrainConfig(**{k: v for k, v in state["config"].items() if k in known})
    manifest = read_manifest(data_dir)
    return state, dev, cfg, manifest
