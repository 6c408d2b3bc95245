import json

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
    assert err.root_mm == pytest.approx(30 / 2)  # the head moves no hip: only frame 0's shift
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


def test_channels_last_training_follows_the_default_loss_curve(tiny_corpus, tmp_path):
    """The same run in channels-last layout gives the same first loss, within rounding (the
    layout's kernels sum in another order), and then a loss curve within 1 % (Adam's normalised
    steps carry the rounding differences of small gradients forward)."""
    base = dict(epochs=2, batch_size=4, clip_len=20, stride=10, width=4, mask_segments=2)
    runs = {
        fmt: pretrain(
            "inpaint_tgul",
            tiny_corpus,
            tmp_path / fmt,
            TrainConfig(memory_format=fmt, **base),
            progress=False,
        )
        for fmt in ("contiguous", "channels_last")
    }
    want, got = ([e["loss"] for e in runs[f]["epochs"]] for f in ("contiguous", "channels_last"))
    assert got == pytest.approx(want, rel=1e-2)
    first = [
        json.loads((tmp_path / f / "log.jsonl").read_text().splitlines()[0])["loss"]
        for f in ("contiguous", "channels_last")
    ]
    assert first[1] == pytest.approx(first[0], rel=1e-5)
    state = torch.load(tmp_path / "channels_last" / "last.pt", weights_only=True)
    assert state["config"]["memory_format"] == "channels_last"


def test_runs_made_before_the_box_gate_resume_as_they_were_made(tiny_corpus, tmp_path):
    """A checkpoint without ``box_gate_m`` (older runs) reads as made with no gate: a pose run
    resumes with ``box_gate_m=0`` and refuses the new default; pretraining ignores the gate."""
    from rfworld.errors import InputError
    from rfworld.learning.checkpoint import load_checkpoint, save_checkpoint
    from rfworld.learning.tasks.pose import train_pose

    base = dict(batch_size=4, clip_len=20, stride=10, width=4)

    def made_before_the_gate(run):
        state = load_checkpoint(run / "last.pt")
        del state["config"]["box_gate_m"]
        save_checkpoint(run / "last.pt", state)

    pose, pre = tmp_path / "pose", tmp_path / "pre"
    train_pose(tiny_corpus, pose, TrainConfig(epochs=1, box_gate_m=0.0, **base), progress=False)
    pretrain("inpaint_tgul", tiny_corpus, pre, TrainConfig(epochs=1, **base), progress=False)
    made_before_the_gate(pose)
    made_before_the_gate(pre)
    with pytest.raises(InputError, match="other box_gate_m"):
        train_pose(tiny_corpus, pose, TrainConfig(epochs=2, **base), resume=True, progress=False)
    again = TrainConfig(epochs=2, box_gate_m=0.0, **base)
    assert len(train_pose(tiny_corpus, pose, again, resume=True, progress=False)["epochs"]) == 2
    resumed = pretrain("inpaint_tgul", tiny_corpus, pre, TrainConfig(epochs=2, **base), resume=True)
    assert len(resumed["epochs"]) == 2
    assert torch.load(pre / "last.pt", weights_only=True)["config"]["box_gate_m"] == 0.75


@pytest.mark.parametrize("setting", ["fixed", "finetune"])
def test_pose_training_keeps_the_epoch_best_on_the_validation_split(setting, tiny_corpus, tmp_path):
    """Each epoch's history holds its error on ``val``, which is what ``evaluate`` gives for that
    epoch's checkpoint on ``val``; ``best.pt`` is the epoch with the least of it."""
    from rfworld.learning.tasks.pose import evaluate_pose, train_pose

    cfg = TrainConfig(epochs=3, batch_size=4, clip_len=20, stride=10, width=4, lr=3e-3)
    metrics = train_pose(tiny_corpus, tmp_path, cfg, setting=setting, progress=False)
    errors = [h["val_error"] for h in metrics["epochs"]]
    assert len(errors) == 3 and len(set(errors)) == 3
    best = int(np.argmin(errors)) + 1
    assert metrics["best_epoch"] == best
    state = torch.load(tmp_path / "best.pt", weights_only=True)
    assert state["epoch"] == best
    scored = evaluate_pose(tmp_path / "best.pt", tiny_corpus, split="val")["mean_error_mm"]
    assert scored == pytest.approx(errors[best - 1], rel=1e-5)
    last = evaluate_pose(tmp_path / "last.pt", tiny_corpus, split="val")["mean_error_mm"]
    assert last == pytest.approx(errors[-1], rel=1e-5)


def test_run_batches_are_each_epochs_batches_back_to_back():
    """One loader iterator serves a whole run: epoch after epoch from the resumed one, the batches
    torch's BatchSampler cuts from that epoch's order (the last one short), also under DDP."""
    from torch.utils.data import BatchSampler, DistributedSampler

    from rfworld.learning.loading import EpochSampler, RunBatches

    for sampler in (EpochSampler(10, seed=3), DistributedSampler(range(10), 2, 1, seed=3)):
        expected = []
        for epoch in (2, 3, 4):
            sampler.set_epoch(epoch)
            expected += list(BatchSampler(sampler, 4, drop_last=False))
        run = RunBatches(sampler, 4, start=2, stop=5)
        assert list(run) == expected
        assert len(run) == len(expected) == 3 * run.per_epoch


def test_jittered_batches_pair_each_clip_of_the_order_with_a_seeded_shift():
    """The order is the unjittered one; shifts lie within +-jitter, repeat for the same seed and
    epoch (a resumed run) and change from epoch to epoch."""
    from rfworld.learning.loading import EpochSampler, RunBatches

    plain = list(RunBatches(EpochSampler(40, seed=1), 8, start=0, stop=3))
    run = list(RunBatches(EpochSampler(40, seed=1), 8, start=0, stop=3, jitter=5, seed=1))
    assert [[k for k, _ in b] for b in run] == plain
    shifts = [[s for _, s in b] for b in run]
    flat = [s for b in shifts for s in b]
    assert min(flat) >= -5 and max(flat) <= 5 and len(set(flat)) > 5
    resumed = list(RunBatches(EpochSampler(40, seed=1), 8, start=1, stop=3, jitter=5, seed=1))
    assert resumed == run[5:]
    assert shifts[:5] != shifts[5:10]


def test_pose_model_scores_every_person_with_one_encoder_pass(toy_grids):
    """Boxes [B, T, P, 4] give each person the prediction a one-person call with their box gives;
    the loss skips person-frames that are absent, have no box, or (gated) a box far from them."""
    import torch

    from rfworld.learning.model import ModelConfig
    from rfworld.learning.tasks.pose import PoseModel, _keypoint_loss

    grids = toy_grids
    torch.manual_seed(0)
    model = PoseModel(ModelConfig(width=4, encoder_blocks=3, decoder_blocks=1), grids).eval()
    x = {"horizontal": torch.randn(2, 5, 16, 16), "vertical": torch.randn(2, 5, 16, 8)}
    boxes = {
        "horizontal": torch.tensor([[2.0, 3, 8, 9], [6, 1, 12, 7]]).expand(2, 5, 2, 4),
        "vertical": torch.tensor([[3.0, 1, 9, 5], [5, 2, 11, 7]]).expand(2, 5, 2, 4),
    }
    with torch.no_grad():
        both = model(x, boxes)
        each = [model(x, {v: b[:, :, k] for v, b in boxes.items()}) for k in range(2)]
    assert both.shape == (2, 5, 2, 14, 3)
    for k in range(2):
        torch.testing.assert_close(both[:, :, k], each[k])
    present = torch.ones(2, 5, 2, dtype=torch.bool)
    present[0, :, 1] = False  # person 1 of clip 0 absent
    bh = boxes["horizontal"].clone()
    bh[1, 0, 0] = 0.0  # person 0 of clip 1, frame 0: no track
    batch = {"keypoints": torch.zeros(2, 5, 2, 14, 3), "present": present,
             "boxes_horizontal": bh, "boxes_vertical": boxes["vertical"]}  # fmt: skip
    pred = torch.zeros(2, 5, 2, 14, 3)
    pred[..., 0] = 1.0  # 1 m off everywhere ...
    pred[0, :, 1, :, 0] = 7.0  # ... except where absent ...
    pred[1, 0, 0, :, 0] = 9.0  # ... or unboxed
    loss = _keypoint_loss(pred, batch, torch.device("cpu"))
    assert abs(float(loss) - 1.0) < 1e-6
    # The loss is the root's distance plus the mean root-relative distance: moving one keypoint
    # (not a hip) 0.14 m adds 0.14 / 14 m; moving a hip also moves the root by half as much.
    pred[..., 0, 1] = 0.14
    assert abs(float(_keypoint_loss(pred, batch, torch.device("cpu"))) - 1.01) < 1e-6
    pred[..., 0, 1] = 0.0
    pred[..., 8, 1] = 0.2  # r_hip: root 0.1 m off in y, every other keypoint 0.1 m, r_hip 0.1 m
    expected = np.hypot(1.0, 0.1) + 0.1
    assert abs(float(_keypoint_loss(pred, batch, torch.device("cpu"))) - expected) < 1e-6
    # With a gate, person-frames whose box anchor lies farther than it from the true root (here
    # the origin) are left out: clip 0's person 0 has its box 2 m off and is predicted 5 m off.
    anchor = torch.zeros(2, 5, 2, 3)
    anchor[0, :, 0, 0] = 2.0
    pred[0, :, 0, :, 0] = 5.0
    far = np.hypot(5.0, 0.1) + 0.1
    cpu = torch.device("cpu")
    kept = (5 * far + 9 * expected) / 14  # 14 present, boxed person-frames
    assert abs(float(_keypoint_loss(pred, batch, cpu, anchor, gate_m=0.0)) - kept) < 1e-5
    assert abs(float(_keypoint_loss(pred, batch, cpu, anchor, gate_m=0.75)) - expected) < 1e-6
    assert abs(float(_keypoint_loss(pred, batch, cpu, anchor, gate_m=2.5)) - kept) < 1e-5


def test_mirrored_pose_runs_resume_exactly_and_the_cosine_rate_falls_to_zero(tiny_corpus, tmp_path):
    """With ``augment="mirror"`` a run cut after one epoch and resumed, with another number of
    loader workers, gives the whole run's losses (the flips come from the checkpointed
    generator, the clip order from the seeded sampler); with ``lr_schedule="cosine"`` the
    logged rate starts at ``lr`` and falls as half a cosine over the run's steps."""
    from rfworld.errors import InputError
    from rfworld.learning.tasks.pose import train_pose
    from rfworld.learning.train import cosine_lr

    base = dict(batch_size=4, clip_len=20, stride=10, width=4, lr=2e-3)
    base |= dict(augment="mirror", box_gate_m=0.0)
    tune = dict(setting="finetune", progress=False)
    whole = train_pose(tiny_corpus, tmp_path / "whole", TrainConfig(epochs=2, **base), **tune)
    train_pose(tiny_corpus, tmp_path / "cut", TrainConfig(epochs=1, **base), **tune)
    resumed = train_pose(
        tiny_corpus, tmp_path / "cut", TrainConfig(epochs=2, num_workers=1, **base), resume=True,
        **tune,
    )  # fmt: skip
    assert [e["loss"] for e in resumed["epochs"]] == [e["loss"] for e in whole["epochs"]]
    cos = TrainConfig(epochs=2, lr_schedule="cosine", **base)
    train_pose(tiny_corpus, tmp_path / "cos", cos, **tune)
    lines = [json.loads(s) for s in (tmp_path / "cos" / "log.jsonl").read_text().splitlines()]
    assert lines[0]["lr"] == pytest.approx(2e-3)
    for line in lines:
        assert line["lr"] == pytest.approx(cosine_lr(2e-3, line["step"] - 1, len(lines)))
    assert len(lines) >= 3 and all(
        a["lr"] > b["lr"] for a, b in zip(lines[:-1], lines[1:], strict=True)
    )
    with pytest.raises(InputError, match="augment mirror"):
        train_pose(tiny_corpus, tmp_path / "fixed", TrainConfig(epochs=1, **base), progress=False)


def test_a_long_cpu_run_is_told_its_cost_and_a_small_setting():
    from rfworld.learning.run_log import CPU_TRY_FLAGS, CPU_WARN_S, cpu_cost_warning

    assert cpu_cost_warning(0.5, int(CPU_WARN_S / 0.5)) is None
    note = cpu_cost_warning(2.0, 5400)
    assert note.startswith("warning: about 3.0 h for the 5400 steps left at 2.00 s a step")
    assert CPU_TRY_FLAGS in note
