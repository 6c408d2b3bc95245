"""The heatmap pose head: per-view keypoint heatmaps at the input's resolution, read out by
soft-argmax and lifted to 3D by the maps' own geometry (integral regression, Sun et al., ECCV
2018; the per-view heatmaps of RF-Pose3D, Zhao et al., SenSys 2018).

The pooled heads regress 42 numbers from a few feature bins at a quarter of the input's
resolution, where a person spans one or two bins on lowres and rfpose; they cannot resolve a
limb. This head looks at a fixed metric window around each box centre, sampled at
``HEATMAP_SAMPLES`` x ``HEATMAP_SAMPLES`` from both the normalised input map and the encoder's
features (ROI Align at the input's and the features' scale), and gives each keypoint a heatmap
in each view. A heatmap's expectation is the keypoint's (depth, cross) offset [m] from the box
centre in that view, differentiable and below a sample's size. The views' geometry
(``rfworld.rf_render.grid``: the horizontal map's rows are sqrt(y^2 + z^2) and its columns x,
the vertical map's rows sqrt(x^2 + y^2) and its columns z) then gives x and z directly, and y
twice, once per view; the head averages the two.

Shapes: N ROIs (clips x frames), K keypoints, S samples per window side.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from rfworld.datasets.schema import VIEWS, GridSpec
from rfworld.learning.inputs import box_centre_m, window_boxes
from rfworld.learning.roi_align import roi_align

HEATMAP_WINDOW_M = 2.4
"""[m] side of the square window (depth x cross) each view's heatmaps cover, centred on the box:
a standing or lying adult with arms out fits."""

HEATMAP_SAMPLES = 32
"""Samples per window side: 7.5 cm apart, finer than rfpose's 8.3 cm pixels."""

HEATMAP_CHANNELS = 32
"""Channels of the heatmap network."""

FEATURE_CODE = 16
"""Channels the encoder's ROI features are reduced to before joining the input crop."""

PRIOR_SIGMA_SAMPLES = 2.0
"""[samples] width of the starting heatmap bump at the mean keypoint offset."""


class _DilatedBlock(nn.Module):
    """Two dilated 3x3 convolutions with batch norm and a skip (context without downsampling)."""

    def __init__(self, channels: int, dilation: int):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(channels, channels, 3, padding=dilation, dilation=dilation, bias=False),
            nn.BatchNorm2d(channels),
            nn.ReLU(inplace=True),
            nn.Conv2d(channels, channels, 3, padding=dilation, dilation=dilation, bias=False),
            nn.BatchNorm2d(channels),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.body(x) + x)


def soft_argmax(logits: torch.Tensor, window_m: float) -> tuple[torch.Tensor, torch.Tensor]:
    """(row, col) [N, K] [m] expectations, from the window's centre, of heatmap logits
    [N, K, S, S] (softmax over the S x S samples, sample centres at (i + 0.5) / S of the window)."""
    n, k, s, _ = logits.shape
    p = torch.softmax(logits.float().flatten(2), -1).view(n, k, s, s)
    centres = (torch.arange(s, device=logits.device, dtype=p.dtype) + 0.5) / s * window_m
    centres = centres - window_m / 2
    return (p.sum(3) * centres).sum(2), (p.sum(2) * centres).sum(2)


def lift_to_3d(
    depth_h: torch.Tensor, x: torch.Tensor, depth_v: torch.Tensor, z: torch.Tensor
) -> torch.Tensor:
    """[..., 3] radar-frame points [m] from each view's (row, col) [m]: the horizontal view's
    depth sqrt(y^2 + z^2) and x, the vertical view's depth sqrt(x^2 + y^2) and z; y is the mean
    of its two estimates."""
    y_h = torch.sqrt(torch.clamp(depth_h**2 - z**2, min=1e-4))
    y_v = torch.sqrt(torch.clamp(depth_v**2 - x**2, min=1e-4))
    return torch.stack([x, (y_h + y_v) / 2, z], -1)


def project_to_views(points_m: torch.Tensor) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    """{view: (row, col) [m]} of radar-frame points [..., 3] [m] (the inverse of ``lift_to_3d``
    for points in front of the radar)."""
    x, y, z = points_m.unbind(-1)
    return {"horizontal": (torch.hypot(y, z), x), "vertical": (torch.hypot(x, y), z)}


class HeatmapPoseHead(nn.Module):
    """Per-view keypoint heatmaps over a window around the box -> soft-argmax -> 3D keypoints [m].

    Each view's network reads the window's input samples and its encoder features (reduced to
    ``FEATURE_CODE`` channels), runs dilated residual blocks at full sample resolution (receptive
    field 31 samples, 2.3 m), and after the first block adds a code of both views' pooled features to
    each, so the top view can tell a wrist from a knee by the side view's heights. A learned
    per-keypoint prior (``init_mean_offset``: a bump at the mean offset) is added to the logits.
    """

    def __init__(self, in_channels: int, grids: dict[str, GridSpec], num_keypoints: int = 14):
        super().__init__()
        self.num_keypoints = num_keypoints
        self.grids = grids
        c, s = HEATMAP_CHANNELS, HEATMAP_SAMPLES
        self.reduce = nn.ModuleDict({v: nn.Conv2d(in_channels, FEATURE_CODE, 1) for v in VIEWS})
        self.stem = nn.ModuleDict(
            {
                v: nn.Sequential(
                    nn.Conv2d(1 + FEATURE_CODE, c, 3, padding=1, bias=False),
                    nn.BatchNorm2d(c),
                    nn.ReLU(inplace=True),
                    _DilatedBlock(c, 1),
                )
                for v in VIEWS
            }
        )
        self.exchange = nn.Linear(2 * c, 2 * c)
        self.blocks = nn.ModuleDict(
            {v: nn.Sequential(_DilatedBlock(c, 2), _DilatedBlock(c, 4)) for v in VIEWS}
        )
        self.out = nn.ModuleDict({v: nn.Conv2d(c, num_keypoints, 1) for v in VIEWS})
        self.prior = nn.Parameter(torch.zeros(len(VIEWS), num_keypoints, s, s))
        for v in VIEWS:
            nn.init.zeros_(self.out[v].weight)
            nn.init.zeros_(self.out[v].bias)

    @torch.no_grad()
    def init_mean_offset(self, offset_m: torch.Tensor) -> None:
        """Starts every heatmap as a bump (``PRIOR_SIGMA_SAMPLES``) at the mean keypoint offset
        [14, 3] [m] from the box anchor, as seen from an anchor 3 m in front of the radar."""
        anchor = torch.tensor([0.0, 3.0, 0.0], dtype=offset_m.dtype)
        at = project_to_views(anchor)
        seen = project_to_views(anchor + offset_m.reshape(-1, 3))
        s, step = HEATMAP_SAMPLES, HEATMAP_WINDOW_M / HEATMAP_SAMPLES
        i = torch.arange(s, dtype=torch.float32) + 0.5 - s / 2  # sample centres [samples]
        for k, v in enumerate(VIEWS):
            row = (seen[v][0] - at[v][0]).float() / step  # [K] [samples]
            col = (seen[v][1] - at[v][1]).float() / step
            d2 = (i[None, :, None] - row[:, None, None]) ** 2 + (
                i[None, None, :] - col[:, None, None]
            ) ** 2
            self.prior[k].copy_(-d2 / (2 * PRIOR_SIGMA_SAMPLES**2))

    def logits(self, maps: dict, feats: dict, boxes: dict) -> dict[str, torch.Tensor]:
        """{view: [N, K, S, S]} heatmap logits: maps {view: [N, 1, H, W]} (normalised input),
        feats {view: [N, C, h, w]} (encoder, stride ``H / h``), boxes {view: [N, 4]} [pixels]."""
        s = (HEATMAP_SAMPLES, HEATMAP_SAMPLES)
        h = {}
        for v in VIEWS:
            roi = window_boxes(boxes[v], self.grids[v], HEATMAP_WINDOW_M)
            scale = feats[v].shape[-1] / maps[v].shape[-1]
            x = roi_align(maps[v], roi, s, 1.0)
            f = self.reduce[v](roi_align(feats[v], roi, s, scale))
            h[v] = self.stem[v](torch.cat([x, f.to(x.dtype)], 1))
        pooled = torch.cat([h[v].mean(dim=(2, 3)) for v in VIEWS], 1)
        shift = self.exchange(pooled).view(pooled.shape[0], len(VIEWS), -1)
        return {
            v: self.out[v](self.blocks[v](h[v] + shift[:, k, :, None, None])) + self.prior[k]
            for k, v in enumerate(VIEWS)
        }

    def forward(self, maps: dict, feats: dict, boxes: dict) -> torch.Tensor:
        """[N, K, 3] radar-frame keypoints [m] (arguments as ``logits``)."""
        logits = self.logits(maps, feats, boxes)
        coords = {}
        for v in VIEWS:
            dr, dc = soft_argmax(logits[v], HEATMAP_WINDOW_M)
            r0, c0 = box_centre_m(boxes[v].float(), self.grids[v])
            coords[v] = (r0[:, None] + dr, c0[:, None] + dc)
        return lift_to_3d(*coords["horizontal"], *coords["vertical"])
