import numpy as np
import pytest
import torch

from rfworld.learning.masking import frame_mask
from rfworld.learning.methods import roi_reconstruction_loss
from rfworld.learning.metrics import pose_error
from rfworld.learning.train import TrainConfig, pretrain


def test_random_segments_mask_exactly_the_drawn_segments():
    g = torch.Generator().manual_seed(0)
    m = frame_mask("random_segments", 50, 100, g, segments=5, segment_len=5)
    counts = m.sum(1)
    assert (counts >= 5).all() and (counts <= 25).all()
    runs = (m[:, 1:] & ~m[:, :-1]).sum(1) + m[:, 0]
    assert (runs <= 5).all()
    c = frame_mask("center_segment", 2, 100, g, center_len=25)
    assert c[0].nonzero().flatten().tolist() == list(range(37, 62))


def test_roi_loss_counts_only_weighted_frames():
    pred = torch.zeros(1, 3, 2, 2)
    target = torch.tensor([1.0, 2.0, 3.0]).view(1, 3, 1, 1).expand(1, 3, 2, 2)
    w = torch.tensor([[0.0, 1.0, 1.0]])
    assert roi_reconstruction_loss(pred, target, w).item() == pytest.approx((4 + 9) / 2)


def test_pose_error_by_hand():
    true = np.zeros((2, 14, 3))
    pred = true.copy()
    pred[0, :, 0] = 0.03  # 30 mm everywhere in frame 0
    pred[1, 0, 1] = 0.14  # 140 mm on the head in frame 1
    err = pose_error(pred, true, np.array([True, True]))
    assert err.mean_mm == pytest.approx((30 * 14 + 140) / 28)
    assert err.root_relative_mm == pytest.approx(140 / 28)  # a shift leaves root-relative at 0
    only_first = pose_error(pred, true, np.array([True, False]))
    assert only_first.mean_mm == pytest.approx(30.0)


def test_inpainting_loss_goes_down(tiny_corpus, tmp_path):
    cfg = TrainConfig(
        epochs=4,
        batch_size=4,
        clip_len=20,
        stride=10,
        width=4,
        mask_segments=2,
        mask_size=3,
        lr=3e-3,
    )
    metrics = pretrain("inpaint_tgul", tiny_corpus, tmp_path / "run", cfg, progress=False)
    losses = [e["loss"] for e in metrics["epochs"]]
    assert losses[-1] < losses[0]
    state = torch.load(tmp_path / "run" / "last.pt", weights_only=True)
    assert state["epoch"] == 4 and "optimizer" in state and "rng" in state


def test_resume_continues_exactly(tiny_corpus, tmp_path):
    base = dict(batch_size=4, clip_len=20, stride=10, width=4, mask_segments=2, mask_size=3)
    whole = pretrain(
        "inpaint_tgul",
        tiny_corpus,
        tmp_path / "whole",
        TrainConfig(epochs=2, **base),
        progress=False,
    )
    pretrain(
        "inpaint_tgul", tiny_corpus, tmp_path / "cut", TrainConfig(epochs=1, **base), progress=False
    )
    resumed = pretrain(
        "inpaint_tgul",
        tiny_corpus,
        tmp_path / "cut",
        TrainConfig(epochs=2, **base),
        resume=True,
        progress=False,
    )
    assert [e["loss"] for e in resumed["epochs"]] == [e["loss"] for e in whole["epochs"]]
