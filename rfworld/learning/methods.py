"""Pretraining methods (a registry): the predictive TGUL methods reconstruct the ROI of the input."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from rfworld.learning.contrastive import CONTRASTIVE, ContrastiveConfig
from rfworld.learning.masking import frame_mask
from rfworld.learning.method_base import PretrainingMethod
from rfworld.learning.model import (
    FEATURE_STRIDE,
    VIEWS,
    ModelConfig,
    RadarEncoder,
    ResBlock2d,
    RoiDecoder,
    crop_rois,
)
from rfworld.learning.roi_align import roi_align


@dataclass(frozen=True)
class MaskConfig:
    """Masking for inpainting: strategy and sizes (paper defaults: five 5-frame segments)."""

    strategy: str = "random_segments"
    segments: int = 5
    segment_len: int = 5


def roi_reconstruction_loss(
    prediction: torch.Tensor, target: torch.Tensor, frame_weight: torch.Tensor
) -> torch.Tensor:
    """Mean over weighted frames of the per-frame squared L2 error inside the ROI.

    Args:
      prediction, target: [B, T, h, w] ROI crops.
      frame_weight: [B, T] weights (1 for frames that count, 0 otherwise).
    """
    per_frame = ((prediction - target) ** 2).flatten(2).mean(-1)
    return (per_frame * frame_weight).sum() / frame_weight.sum().clamp_min(1.0)


def _encode_masked(encoder, mask: MaskConfig, x: dict[str, torch.Tensor], gen: torch.Generator):
    """The frame mask [B, T] (True: zeroed) drawn for ``x`` and the encoder features of the
    masked clip."""
    b, t = x["horizontal"].shape[:2]
    m = frame_mask(mask.strategy, b, t, gen, mask.segments, mask.segment_len)
    m = m.to(x["horizontal"].device)
    return m, encoder({v: x[v] * (~m)[:, :, None, None] for v in VIEWS})


class PredictiveTGUL(PretrainingMethod):
    """Autoencoding or inpainting with the loss inside the trajectory ROI (TGUL section 5.2).

    The masked clip goes through the encoder; ROI Align crops each frame's features at its box; the
    decoder predicts the same box cropped from the unmasked input.
    """

    def __init__(self, cfg: ModelConfig, mask: MaskConfig):
        super().__init__()
        self.cfg = cfg
        self.mask = mask
        self.encoder = RadarEncoder(cfg)
        self.decoders = nn.ModuleDict(
            {v: RoiDecoder(cfg, self.encoder.out_channels) for v in VIEWS}
        )

    def loss(
        self, x: dict[str, torch.Tensor], boxes: dict[str, torch.Tensor], gen: torch.Generator
    ) -> dict[str, torch.Tensor]:
        """Returns {"loss", "loss_masked", "loss_all"} for inputs {view: [B, T, H, W]}."""
        b, t = x["horizontal"].shape[:2]
        m, feats = _encode_masked(self.encoder, self.mask, x, gen)
        r, s = self.cfg.roi_size, self.cfg.target_size
        total_all, total_masked = 0.0, 0.0
        for v in VIEWS:
            rois = crop_rois(feats[v], boxes[v], r, 1.0 / FEATURE_STRIDE)
            pred = self.decoders[v](rois.flatten(0, 1)).view(b, t, 2 * r, 2 * r)
            pred = F.interpolate(pred, size=(s, s), mode="bilinear", align_corners=False)
            target = roi_align(x[v].flatten(0, 1)[:, None], boxes[v].reshape(-1, 4), (s, s))
            target = target.view(b, t, s, s)
            ones = torch.ones(b, t, device=pred.device)
            total_all = total_all + roi_reconstruction_loss(pred, target, ones)
            total_masked = total_masked + roi_reconstruction_loss(pred, target, m.float())
        # The paper's L_r sums the error over all T frames; the masked-frame loss is reported apart.
        return {"loss": total_all, "loss_masked": total_masked, "loss_all": total_all}


class MapDecoder(nn.Module):
    """Whole-map decoder for the methods without ROI: 3 residual blocks and two stride-2
    deconvolutions from features [N, C, h, w] back to the input's [N, 1, H, W]."""

    def __init__(self, cfg: ModelConfig, in_channels: int):
        super().__init__()
        c = in_channels
        self.blocks = nn.Sequential(*[ResBlock2d(c) for _ in range(cfg.decoder_blocks)])
        self.up = nn.Sequential(
            nn.ConvTranspose2d(c, c // 2, 4, stride=2, padding=1),
            nn.ReLU(inplace=True),
            nn.ConvTranspose2d(c // 2, c // 4, 4, stride=2, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(c // 4, 1, 3, padding=1),
        )

    def forward(self, x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        y = self.up(self.blocks(x))
        return F.interpolate(y, size=size, mode="bilinear", align_corners=False)


class WholeMapPredictive(PretrainingMethod):
    """Autoencoding or inpainting without TGUL: the loss over the whole heatmap of every frame
    (the paper's baselines), no ROI."""

    def __init__(self, cfg: ModelConfig, mask: MaskConfig):
        super().__init__()
        self.cfg = cfg
        self.mask = mask
        self.encoder = RadarEncoder(cfg)
        self.decoders = nn.ModuleDict(
            {v: MapDecoder(cfg, self.encoder.out_channels) for v in VIEWS}
        )

    def loss(self, x, boxes, gen):
        b, t = x["horizontal"].shape[:2]
        m, feats = _encode_masked(self.encoder, self.mask, x, gen)
        total_all, total_masked = 0.0, 0.0
        for v in VIEWS:
            f = feats[v].permute(0, 2, 1, 3, 4).flatten(0, 1)  # [B T, C, h, w]
            pred = self.decoders[v](f, tuple(x[v].shape[2:])).view(b, t, *x[v].shape[2:])
            ones = torch.ones(b, t, device=pred.device)
            total_all = total_all + roi_reconstruction_loss(pred, x[v], ones)
            total_masked = total_masked + roi_reconstruction_loss(pred, x[v], m.float())
        return {"loss": total_all, "loss_masked": total_masked, "loss_all": total_all}


MethodFactory = Callable[[ModelConfig, MaskConfig, ContrastiveConfig], nn.Module]


def _contrastive(cls) -> MethodFactory:
    def make(cfg: ModelConfig, mask: MaskConfig, contrastive: ContrastiveConfig) -> nn.Module:
        return cls(cfg, contrastive)

    return make


METHODS: dict[str, MethodFactory] = {
    "autoencoder": lambda cfg, mask, c: WholeMapPredictive(cfg, MaskConfig("none")),
    "inpaint": lambda cfg, mask, c: WholeMapPredictive(cfg, mask),
    "autoencoder_tgul": lambda cfg, mask, c: PredictiveTGUL(cfg, MaskConfig("none")),
    "inpaint_tgul": lambda cfg, mask, c: PredictiveTGUL(cfg, mask),
    **{name: _contrastive(cls) for name, cls in CONTRASTIVE.items()},
}
"""Pretraining methods by name: whole-map autoencoder / inpaint, their TGUL versions (loss in the
ROI), and the contrastive TGUL methods (``rfworld.learning.contrastive``)."""
