"""The heatmap pose head's geometry: its views' projection is the corpus's, soft-argmax reads a
heatmap's centre of mass, and a head whose heatmaps sit on a pose returns that pose."""

import numpy as np
import pytest
import torch

from rfworld.datasets.preview import project_keypoints
from rfworld.datasets.schema import GridSpec
from rfworld.learning.heatmap_head import (
    HEATMAP_SAMPLES,
    HEATMAP_WINDOW_M,
    HeatmapPoseHead,
    lift_to_3d,
    project_to_views,
    soft_argmax,
)
from rfworld.learning.model import ModelConfig, pose_head

GRIDS = {
    "horizontal": GridSpec(("depth", "azimuth"), ((0.0, 8.0), (-4.0, 4.0)), (96, 96)),
    "vertical": GridSpec(("depth", "elevation"), ((0.0, 8.0), (-1.6, 2.0)), (96, 48)),
}


def _points(n: int = 50) -> np.ndarray:
    rng = np.random.default_rng(0)
    return np.stack(
        [rng.uniform(-2, 2, n), rng.uniform(1, 6, n), rng.uniform(-1.2, 1.0, n)], -1
    )  # [n, 3] in front of the radar


def test_views_project_as_the_corpus_and_lift_back():
    """project_to_views is the corpus's projection (the preview's, from rf_render.grid), and
    lift_to_3d inverts it."""
    p = _points()
    views = project_to_views(torch.tensor(p))
    for v, g in GRIDS.items():
        col_row = project_keypoints(v, g, p)  # [n, 2] pixels
        row, col = g.to_pixel(views[v][0].numpy(), views[v][1].numpy())
        np.testing.assert_allclose(np.stack([col, row], -1), col_row, atol=1e-9)
    back = lift_to_3d(*views["horizontal"], *views["vertical"])
    np.testing.assert_allclose(back.numpy(), p, atol=1e-9)


def test_soft_argmax_reads_the_centre_of_mass_in_metres():
    s, step = HEATMAP_SAMPLES, HEATMAP_WINDOW_M / HEATMAP_SAMPLES
    logits = torch.full((1, 2, s, s), -1e4)
    logits[0, 0, 3, 20] = 0.0  # one sample
    logits[0, 1, 10, 5] = logits[0, 1, 12, 5] = 0.0  # two: their midpoint
    row, col = soft_argmax(logits, HEATMAP_WINDOW_M)
    centre = lambda i: (i + 0.5) * step - HEATMAP_WINDOW_M / 2  # noqa: E731
    torch.testing.assert_close(row[0], torch.tensor([centre(3), centre(11)]))
    torch.testing.assert_close(col[0], torch.tensor([centre(20), centre(5)]))
    flat = soft_argmax(torch.zeros(1, 1, s, s), HEATMAP_WINDOW_M)
    torch.testing.assert_close(torch.cat(flat), torch.zeros(2, 1), atol=1e-6, rtol=0)


def _boxes_around(point_m: np.ndarray, half_px: float = 3.0) -> dict[str, torch.Tensor]:
    """{view: [1, 4]} boxes [pixels] centred on a point's projection."""
    out = {}
    for v, g in GRIDS.items():
        col, row = project_keypoints(v, g, point_m)
        out[v] = torch.tensor([[col - half_px, row - half_px, col + half_px, row + half_px]])
    return out


def test_a_head_whose_heatmaps_sit_on_a_pose_returns_it():
    """Heatmaps peaked at a pose's projected keypoints, around boxes at its centre, read back as
    that pose: the window, the box centre and the lift agree with the corpus's geometry."""
    torch.manual_seed(0)
    centre = np.array([0.7, 3.5, -0.2])
    pose = centre + np.random.default_rng(1).uniform(-0.7, 0.7, (14, 3))
    head = HeatmapPoseHead(8, GRIDS).eval()
    boxes = _boxes_around(centre)
    s, step = HEATMAP_SAMPLES, HEATMAP_WINDOW_M / HEATMAP_SAMPLES
    views = project_to_views(torch.tensor(pose))
    with torch.no_grad():
        for k, v in enumerate(("horizontal", "vertical")):
            (r0, _), (c0, _) = GRIDS[v].extent_m
            dr, dc = GRIDS[v].pixel_size_m()
            b = boxes[v][0]
            at_r = r0 + float(b[1] + b[3]) / 2 * dr
            at_c = c0 + float(b[0] + b[2]) / 2 * dc
            i = torch.arange(s) + 0.5 - s / 2
            rr = (views[v][0] - at_r).float() / step
            cc = (views[v][1] - at_c).float() / step
            d2 = (i[None, :, None] - rr[:, None, None]) ** 2 + (
                i[None, None, :] - cc[:, None, None]
            ) ** 2
            head.prior[k].copy_(-d2 / (2 * 0.5**2))  # sharp bumps: their mean is their centre
    maps = {"horizontal": torch.randn(1, 1, 96, 96), "vertical": torch.randn(1, 1, 96, 48)}
    feats = {"horizontal": torch.randn(1, 8, 24, 24), "vertical": torch.randn(1, 8, 24, 12)}
    with torch.no_grad():
        got = head(maps, feats, boxes)[0].numpy()
    np.testing.assert_allclose(got, pose, atol=2e-3)


def test_the_head_starts_at_the_mean_offset_and_needs_the_grids():
    """init_mean_offset makes every heatmap a bump at the mean offset from the anchor: the head
    then answers about anchor + offset for a person 3 m ahead (before any training)."""
    torch.manual_seed(0)
    offset = torch.tensor(np.random.default_rng(2).uniform(-0.6, 0.6, (14, 3)), dtype=torch.float32)
    head = pose_head(ModelConfig(width=4, pose_head="heatmap"), 8, GRIDS).eval()
    head.init_mean_offset(offset)
    anchor = np.array([0.0, 3.0, 0.0])
    maps = {"horizontal": torch.randn(1, 1, 96, 96), "vertical": torch.randn(1, 1, 96, 48)}
    feats = {"horizontal": torch.randn(1, 8, 24, 24), "vertical": torch.randn(1, 8, 24, 12)}
    got = head(maps, feats, _boxes_around(anchor))[0]
    torch.testing.assert_close(
        got, torch.tensor(anchor, dtype=torch.float32) + offset, atol=0.02, rtol=0
    )
    with pytest.raises(ValueError, match="needs the views' grids"):
        pose_head(ModelConfig(width=4, pose_head="heatmap"), 8)
