"""ROI Align against a brute-force transcription of torchvision's aligned=True algorithm."""

import numpy as np
import pytest
import torch

from rfworld.learning.roi_align import roi_align


def _bilinear(f, y, x):
    h, w = f.shape
    if y < -1 or y > h or x < -1 or x > w:
        return 0.0
    y, x = max(y, 0.0), max(x, 0.0)
    y0, x0 = int(np.floor(y)), int(np.floor(x))
    if y0 >= h - 1:
        y0 = y1 = h - 1
        y = float(y0)
    else:
        y1 = y0 + 1
    if x0 >= w - 1:
        x0 = x1 = w - 1
        x = float(x0)
    else:
        x1 = x0 + 1
    ly, lx = y - y0, x - x0
    return (
        (1 - ly) * (1 - lx) * f[y0, x0]
        + (1 - ly) * lx * f[y0, x1]
        + ly * (1 - lx) * f[y1, x0]
        + ly * lx * f[y1, x1]
    )


def _reference(f, box, oh, ow, scale, s):
    x0, y0, x1, y1 = (v * scale - 0.5 for v in box)
    bh, bw = (y1 - y0) / oh, (x1 - x0) / ow
    out = np.zeros((oh, ow))
    for i in range(oh):
        for j in range(ow):
            acc = 0.0
            for a in range(s):
                for b in range(s):
                    acc += _bilinear(
                        f, y0 + i * bh + (a + 0.5) * bh / s, x0 + j * bw + (b + 0.5) * bw / s
                    )
            out[i, j] = acc / (s * s)
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_brute_force_including_borders(seed):
    g = torch.Generator().manual_seed(seed)
    f = torch.randn(4, 2, 9, 11, generator=g, dtype=torch.float64)
    lo = torch.rand(4, 2, generator=g, dtype=torch.float64) * 14 - 4
    size = torch.rand(4, 2, generator=g, dtype=torch.float64) * 8 + 0.5
    boxes = torch.cat([lo, lo + size], 1)
    out = roi_align(f, boxes, (3, 5), spatial_scale=0.8, sampling_ratio=2)
    for n in range(4):
        for c in range(2):
            ref = _reference(f[n, c].numpy(), boxes[n].tolist(), 3, 5, 0.8, 2)
            np.testing.assert_allclose(out[n, c].numpy(), ref, atol=1e-12)


def test_gradients_flow_to_features():
    f = torch.randn(2, 3, 8, 8, requires_grad=True)
    out = roi_align(f, torch.tensor([[1.0, 1.0, 5.0, 6.0], [0.0, 2.0, 7.5, 7.0]]), (4, 4))
    out.sum().backward()
    assert f.grad is not None and f.grad.abs().sum() > 0


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="boxes"):
        roi_align(torch.zeros(2, 1, 4, 4), torch.zeros(3, 4), (2, 2))
