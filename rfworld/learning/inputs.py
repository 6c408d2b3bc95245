"""Network inputs from corpus clips: log-power normalisation, boxes, and 3D box anchors."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from rfworld.datasets.schema import GridSpec

POWER_FLOOR_W = 1e-18
"""Added to power [W] before the log, below any thermal noise floor."""


STATIC_REMOVALS = ("none", "clip")
"""What of the static scene the network input keeps: all of it (``none``), or each pixel's
amplitude less its median over the clip (``clip``: walls and furniture go, and so does a body
that holds still for most of the clip)."""


def remove_static(power_w: torch.Tensor) -> torch.Tensor:
    """Power [W] of maps [..., T, H, W] with each pixel's median amplitude over T (the static
    scene) taken off its amplitude, clipped at zero."""
    amplitude = power_w.float().clamp_min(0.0).sqrt()
    return (amplitude - amplitude.median(dim=-3, keepdim=True).values).clamp_min(0.0) ** 2


@dataclass(frozen=True)
class Normalizer:
    """x = (log10(P + floor) - mean) / std per view, P each map's power [W] after
    ``static_removal`` (``STATIC_REMOVALS``); statistics from training clips."""

    mean: dict[str, float]
    std: dict[str, float]
    static_removal: str = "none"  # inputs of runs made before the option kept the whole scene

    @classmethod
    def fit(cls, clips: list[dict], static_removal: str = "none") -> Normalizer:
        if static_removal not in STATIC_REMOVALS:
            raise ValueError(
                f"static_removal must be one of {', '.join(STATIC_REMOVALS)} "
                f"(got {static_removal!r})"
            )
        mean, std = {}, {}
        for v in ("horizontal", "vertical"):
            x = torch.cat([cls._log(c[v], static_removal).flatten() for c in clips])
            mean[v], std[v] = float(x.mean()), float(x.std().clamp_min(1e-6))
        return cls(mean, std, static_removal)

    @staticmethod
    def _log(power_w: torch.Tensor, static_removal: str) -> torch.Tensor:
        p = power_w.float()
        return torch.log10((remove_static(p) if static_removal == "clip" else p) + POWER_FLOOR_W)

    def __call__(self, batch: dict, device: torch.device) -> dict[str, torch.Tensor]:
        out = {}
        for v in ("horizontal", "vertical"):
            x = self._log(batch[v].to(device, non_blocking=True), self.static_removal)
            out[v] = (x - self.mean[v]) / self.std[v]
        return out

    def state(self) -> dict:
        return {
            "mean": dict(self.mean),
            "std": dict(self.std),
            "static_removal": self.static_removal,
        }


def person_boxes(batch: dict, device: torch.device, person: int = 0) -> dict[str, torch.Tensor]:
    """{view: [B, T, 4]} boxes of one person (ground truth for now)."""
    return {
        "horizontal": batch["boxes_horizontal"][:, :, person].to(device).float(),
        "vertical": batch["boxes_vertical"][:, :, person].to(device).float(),
    }


def box_centre_px(boxes: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(row, col) [pixels] of the centres of boxes [..., 4] (x0, y0, x1, y1) [pixels]."""
    return (boxes[..., 1] + boxes[..., 3]) / 2, (boxes[..., 0] + boxes[..., 2]) / 2


def box_centre_m(boxes: torch.Tensor, grid: GridSpec) -> tuple[torch.Tensor, torch.Tensor]:
    """(row, col) [m] of the centres of one view's boxes [..., 4] (x0, y0, x1, y1) [pixels]."""
    (r0, _), (c0, _) = grid.extent_m
    dr, dc = grid.pixel_size_m()
    row, col = box_centre_px(boxes)
    return r0 + row * dr, c0 + col * dc


def window_boxes(boxes: torch.Tensor, grid: GridSpec, window_m: float) -> torch.Tensor:
    """[..., 4] ROI (x0, y0, x1, y1) [pixels] of the ``window_m`` square centred on each box
    (x0, y0, x1, y1) [pixels] of a view on ``grid``."""
    dr, dc = grid.pixel_size_m()
    row, col = box_centre_px(boxes)
    hc, hr = window_m / 2 / dc, window_m / 2 / dr
    return torch.stack([col - hc, row - hr, col + hc, row + hr], -1)


def box_anchor_m(boxes: dict[str, torch.Tensor], grids: dict[str, GridSpec]) -> torch.Tensor:
    """[..., 3] radar-frame point [m] at the boxes' centres.

    The horizontal box centre gives azimuth offset x and horizontal depth sqrt(y^2 + z^2); the vertical
    box centre gives elevation z; so y = sqrt(depth_h^2 - z^2).
    """
    depth_h, x = box_centre_m(boxes["horizontal"], grids["horizontal"])
    _, z = box_centre_m(boxes["vertical"], grids["vertical"])
    y = torch.sqrt(torch.clamp(depth_h**2 - z**2, min=1e-4))
    return torch.stack([x, y, z], -1)


TASK_PEOPLE = 3
"""People per clip the supervised tasks read (the corpus holds 1 to 3 per sequence)."""


def has_box(boxes: dict[str, torch.Tensor]) -> torch.Tensor:
    """[...] bool: the boxes {view: [..., 4]} have positive area in every view."""
    ok = None
    for b in boxes.values():
        pos = ((b[..., 2] - b[..., 0]) * (b[..., 3] - b[..., 1])) > 0
        ok = pos if ok is None else ok & pos
    return ok


def boxed(batch: dict) -> torch.Tensor:
    """[B, T, P] bool: the person is present and has a box of positive area in both views (a
    tracker may have no track for them)."""
    return batch["present"] & has_box({v: batch[f"boxes_{v}"] for v in ("horizontal", "vertical")})


def all_boxes(batch: dict, device: torch.device) -> dict[str, torch.Tensor]:
    """{view: [B, T, P, 4]} boxes of every person slot."""
    return {v: batch[f"boxes_{v}"].to(device).float() for v in ("horizontal", "vertical")}
