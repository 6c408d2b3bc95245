"""ROI Align over ``grid_sample`` (He et al., Mask R-CNN, 2017), matching
``torchvision.ops.roi_align(..., aligned=True)`` for a fixed ``sampling_ratio``.

Each output bin averages ``sampling_ratio`` x ``sampling_ratio`` bilinear samples at the bin's regular
sub-grid points. Coordinates are continuous pixels where pixel i covers [i, i + 1); the half-pixel
shift of ``aligned=True`` maps them onto sample centres. Samples more than one pixel outside the map
contribute zero; samples within one pixel of the border are clamped to it (torchvision's rule).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def roi_align(
    features: torch.Tensor,
    boxes: torch.Tensor,
    output_size: tuple[int, int],
    spatial_scale: float = 1.0,
    sampling_ratio: int = 2,
) -> torch.Tensor:
    """Crops and resizes one box per feature map.

    Args:
      features: [N, C, H, W] feature maps.
      boxes: [N, 4] (x0, y0, x1, y1) in input pixels; ``spatial_scale`` maps them onto ``features``.
      output_size: (out_h, out_w) bins.
      spatial_scale: feature pixels per input pixel (e.g. 1/4 after two stride-2 stages).
      sampling_ratio: samples per bin along each axis (> 0).

    Returns:
      [N, C, out_h, out_w].

    Raises:
      ValueError: mismatched shapes or a non-positive sampling ratio.
    """
    if features.dim() != 4 or boxes.shape != (features.shape[0], 4):
        raise ValueError(
            f"need features [N, C, H, W] and boxes [N, 4]; got {tuple(features.shape)}"
            f" and {tuple(boxes.shape)}"
        )
    if sampling_ratio < 1:
        raise ValueError(f"sampling_ratio must be >= 1 (got {sampling_ratio})")
    n, _, h, w = features.shape
    oh, ow = output_size
    s = sampling_ratio
    b = boxes.to(features.dtype) * spatial_scale - 0.5
    x0, y0, x1, y1 = b.unbind(-1)
    bin_w = (x1 - x0) / ow
    bin_h = (y1 - y0) / oh
    # Sample offsets inside the ROI, in bins: (i + (k + 0.5) / s) for bin i, sample k.
    fy = (torch.arange(oh * s, device=features.device, dtype=features.dtype) + 0.5) / s
    fx = (torch.arange(ow * s, device=features.device, dtype=features.dtype) + 0.5) / s
    ys = y0[:, None] + fy[None, :] * bin_h[:, None]  # [N, oh*s]
    xs = x0[:, None] + fx[None, :] * bin_w[:, None]  # [N, ow*s]
    valid_y = (ys >= -1.0) & (ys <= h)
    valid_x = (xs >= -1.0) & (xs <= w)
    ys = ys.clamp(0, h - 1)
    xs = xs.clamp(0, w - 1)
    # align_corners=True: -1 is the centre of pixel 0, +1 the centre of pixel size-1.
    gy = ys / max(h - 1, 1) * 2 - 1
    gx = xs / max(w - 1, 1) * 2 - 1
    grid = torch.stack(
        [gx[:, None, :].expand(n, oh * s, ow * s), gy[:, :, None].expand(n, oh * s, ow * s)], -1
    )
    sampled = F.grid_sample(features, grid, mode="bilinear", align_corners=True)
    mask = (valid_y[:, :, None] & valid_x[:, None, :]).to(features.dtype)[:, None]
    sampled = sampled * mask
    return F.avg_pool2d(sampled, kernel_size=s, stride=s)
