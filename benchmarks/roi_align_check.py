"""Cross-check of rfworld's ROI Align against torchvision.ops.roi_align (aligned=True) where
torchvision is installed (the GPU machine), on random maps and boxes including partly outside ones.

    python benchmarks/roi_align_check.py --device cuda --out roi.json
"""

from __future__ import annotations

import argparse
import json

import torch

from rfworld.datasets.atomic import atomic_write_json
from rfworld.learning.roi_align import roi_align


def run(device: str) -> dict:
    import torchvision

    out = {
        "torch": torch.__version__,
        "torchvision": torchvision.__version__,
        "device": device,
        "cases": [],
    }
    g = torch.Generator().manual_seed(0)
    for dtype in (torch.float64, torch.float32):
        for scale, ratio, size in ((1.0, 2, (12, 12)), (0.25, 2, (7, 7)), (0.5, 3, (5, 9))):
            f = torch.randn(64, 16, 24, 30, generator=g, dtype=dtype).to(device)
            lo = torch.rand(64, 2, generator=g, dtype=dtype) * 40 - 6
            boxes = torch.cat([lo, lo + torch.rand(64, 2, generator=g, dtype=dtype) * 25 + 0.5], 1)
            boxes = boxes.to(device)
            ours = roi_align(f, boxes, size, spatial_scale=scale, sampling_ratio=ratio)
            rois = torch.cat([torch.arange(64, dtype=dtype, device=device)[:, None], boxes], 1)
            ref = torchvision.ops.roi_align(
                f, rois, size, spatial_scale=scale, sampling_ratio=ratio, aligned=True
            )
            out["cases"].append(
                {
                    "dtype": str(dtype),
                    "spatial_scale": scale,
                    "sampling_ratio": ratio,
                    "output_size": list(size),
                    "max_abs_diff": float((ours - ref).abs().max()),
                    "relative_l2": float((ours - ref).norm() / ref.norm()),
                }
            )
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cuda")
    p.add_argument("--out", default=None)
    a = p.parse_args()
    result = run(a.device)
    print(json.dumps(result, indent=1))
    if a.out:
        atomic_write_json(a.out, result)


if __name__ == "__main__":
    main()
