"""The fixed metric ROI window (``ModelConfig.roi_window_m``): ROIs of one size [m] centred on the
boxes, so that a body's size reaches the heads, which box-sized ROIs normalise away."""

import pytest
import torch

from rfworld.datasets.schema import GridSpec
from rfworld.learning.model import ModelConfig, crop_rois, roi_boxes
from rfworld.learning.tasks import ActionModel, ReidModel

GRIDS = {
    "horizontal": GridSpec(("depth", "azimuth"), ((0.0, 8.0), (-4.0, 4.0)), (96, 96)),
    "vertical": GridSpec(("depth", "elevation"), ((0.0, 8.0), (-1.6, 2.0)), (96, 48)),
}


def test_the_window_is_the_metric_square_centred_on_each_box():
    boxes = {"horizontal": torch.tensor([[40.0, 30, 46, 34]]),
             "vertical": torch.tensor([[10.0, 30, 30, 34]])}  # fmt: skip
    assert roi_boxes(boxes, GRIDS, 0.0) is boxes
    win = roi_boxes(boxes, GRIDS, 2.4)
    for v, grid in GRIDS.items():
        dr, dc = grid.pixel_size_m()
        x0, y0, x1, y1 = win[v][0].tolist()
        b = boxes[v][0]
        assert (x0 + x1) / 2 == pytest.approx(float(b[0] + b[2]) / 2)
        assert (y0 + y1) / 2 == pytest.approx(float(b[1] + b[3]) / 2)
        assert (x1 - x0) * dc == pytest.approx(2.4) and (y1 - y0) * dr == pytest.approx(2.4)
    with pytest.raises(ValueError, match="grids"):
        roi_boxes(boxes, None, 2.4)


def _blob(height_px: int) -> tuple[torch.Tensor, torch.Tensor]:
    """A [1, 1, 1, 48, 24] feature map holding a uniform body ``height_px`` rows tall, and its
    tight box [1, 1, 4]."""
    f = torch.zeros(1, 1, 1, 48, 24)
    f[..., 10 : 10 + height_px, 8:12] = 1.0
    return f, torch.tensor([[[8.0, 10.0, 12.0, 10.0 + height_px]]])


def test_box_sized_rois_hide_a_body_size_that_the_window_keeps():
    """Two bodies of other heights, each in its tight box: their box-sized ROIs are the same, their
    windowed ROIs are not, and the taller one fills more of the window."""
    grid = GRIDS["vertical"]
    rois, windows = [], []
    for height in (8, 12):
        f, box = _blob(height)
        rois.append(crop_rois(f, box, 6, 1.0))
        win = roi_boxes({"vertical": box}, {"vertical": grid}, 2.4)["vertical"]
        windows.append(crop_rois(f, win, 6, 1.0))
    # The same up to the bilinear samples at the body's edges.
    assert float(rois[1].sum()) == pytest.approx(float(rois[0].sum()), rel=0.03)
    assert float(windows[1].sum()) > 1.25 * float(windows[0].sum())  # 12 rows against 8


def test_the_task_heads_read_windows_and_keep_pooled_bins():
    torch.manual_seed(0)
    cfg = ModelConfig(width=4, encoder_blocks=3, decoder_blocks=1, roi_window_m=2.4, task_pool=3)
    x = {"horizontal": torch.randn(2, 5, 96, 96), "vertical": torch.randn(2, 5, 96, 48)}
    boxes = {"horizontal": torch.tensor([40.0, 30, 46, 34]).expand(2, 5, 4).clone(),
             "vertical": torch.tensor([10.0, 30, 30, 34]).expand(2, 5, 4).clone()}  # fmt: skip
    with torch.no_grad():
        assert ActionModel(cfg, 7, GRIDS).eval()(x, boxes).shape == (2, 5, 7)
        reid = ReidModel(cfg, 3, GRIDS).eval()
        assert reid.frames(reid.encoder(x), boxes).shape == (2, 5, 2 * 16 * 9)
        assert reid(x, boxes).shape[0] == 2
    with pytest.raises(ValueError, match="grids"):
        ReidModel(cfg, 3)


def test_a_flat_crop_reads_every_input_value_of_the_window():
    """With ``pose_crop_net="flat"`` and a window, the head's crop code is the window's input
    samples themselves (a fresh batch norm in eval mode: identity up to its epsilon), and an
    input pixel outside the box but inside the window moves the keypoints."""
    from rfworld.learning.tasks.pose import PoseModel

    torch.manual_seed(0)
    cfg = ModelConfig(width=4, encoder_blocks=1, decoder_blocks=1, roi_window_m=2.4,
                      pose_crop=6, pose_crop_net="flat")  # fmt: skip
    model = PoseModel(cfg, GRIDS).eval()
    torch.nn.init.normal_(model.head.output_layer.weight)
    x = {"horizontal": torch.randn(1, 3, 96, 96), "vertical": torch.randn(1, 3, 96, 48)}
    boxes = {"horizontal": torch.tensor([40.0, 30, 46, 34]).expand(1, 3, 4).clone(),
             "vertical": torch.tensor([10.0, 30, 30, 34]).expand(1, 3, 4).clone()}  # fmt: skip
    win = roi_boxes(boxes, GRIDS, 2.4)
    crop = crop_rois(x["horizontal"][:, None], win["horizontal"], 6, 1.0).flatten(0, 1)
    with torch.no_grad():
        code = model.head.crops["horizontal"](crop)
        torch.testing.assert_close(code, crop.flatten(1) / (1 + 1e-5) ** 0.5)
        feats = model.encoder(x)
        base = model(x, boxes, feats)
        beside = {v: t.clone() for v, t in x.items()}
        beside["horizontal"][..., 28:30, 40:42] += 3.0  # rows 28-30: in the window, not the box
        assert not torch.allclose(model(beside, boxes, feats), base)
    with pytest.raises(ValueError, match="pose_crop_net: unknown 'mlp'; choose one of: conv, flat"):
        PoseModel(ModelConfig(width=4, pose_crop=6, pose_crop_net="mlp"), GRIDS)
