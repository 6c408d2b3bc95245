"""The network in channels-last layout computes what it computes in the default layout."""

import pytest
import torch

from rfworld.learning.contrastive import ContrastiveConfig
from rfworld.learning.methods import METHODS, MaskConfig
from rfworld.learning.model import ModelConfig, to_channels_last
from rfworld.learning.train import TrainConfig


def test_channels_last_gives_the_same_loss_with_ndhwc_features():
    torch.manual_seed(0)
    model = METHODS["inpaint_tgul"](ModelConfig(width=4), MaskConfig(), ContrastiveConfig()).eval()
    shapes = {"horizontal": (16, 16), "vertical": (16, 8)}
    x = {v: torch.randn(2, 8, *shapes[v]) for v in shapes}
    box = {v: torch.tensor([2.0, 2.0, 8.0, 8.0]).expand(2, 8, 4) for v in shapes}
    with torch.no_grad():
        want = model.loss(x, box, torch.Generator().manual_seed(1))["loss"]
        to_channels_last(model)
        got = model.loss(x, box, torch.Generator().manual_seed(1))["loss"]
        feats = model.encoder(x)
    assert all(f.is_contiguous(memory_format=torch.channels_last_3d) for f in feats.values())
    assert not feats["horizontal"].is_contiguous()
    torch.testing.assert_close(got, want, rtol=1e-4, atol=1e-6)


def test_memory_format_is_checked():
    from rfworld.errors import InputError
    from rfworld.learning.train import channels_last_on

    assert TrainConfig(memory_format="channels_last").validated().memory_format == "channels_last"
    # auto: NDHWC on CUDA (3.1x the encoder's speed on an H100), PyTorch's layout on the CPU.
    assert TrainConfig().memory_format == "auto"
    cpu, cuda = torch.device("cpu"), torch.device("cuda", 0)
    assert [channels_last_on(f, cpu) for f in ("auto", "contiguous", "channels_last")] == [
        False,
        False,
        True,
    ]
    assert [channels_last_on(f, cuda) for f in ("auto", "contiguous", "channels_last")] == [
        True,
        False,
        True,
    ]
    with pytest.raises(InputError, match="memory_format: unknown 'nhwc'; choose one of"):
        TrainConfig(memory_format="nhwc").validated()


def test_cudnn_algorithms_is_checked():
    from rfworld.errors import InputError

    assert TrainConfig(cudnn_algorithms="search").validated().cudnn_algorithms == "search"
    with pytest.raises(InputError, match="cudnn_algorithms: unknown 'fast'; choose one of"):
        TrainConfig(cudnn_algorithms="fast").validated()


def test_pose_head_keeps_the_bins_it_is_asked_for():
    """pose_pool = roi_size keeps every ROI bin: the head then sees where in its box the body's
    reflections lie; 2 (the earlier head) averages them into 2 x 2."""
    from rfworld.errors import InputError
    from rfworld.learning.model import PoseHead

    rois = {v: torch.randn(5, 8, 6, 6) for v in ("horizontal", "vertical")}
    for pool in (1, 2, 6):
        head = PoseHead(ModelConfig(width=4, pose_pool=pool), 8)
        assert head.mlp[0].in_features == 2 * 8 * pool * pool
        assert head(rois).shape == (5, 14, 3)
    # Pooling to 6 bins of 6 is the identity: moving one bin's features changes the output.
    head = PoseHead(ModelConfig(width=4, pose_pool=6), 8).eval()
    moved = {v: r.roll(1, dims=-1) for v, r in rois.items()}
    assert not torch.allclose(head(rois), head(moved))
    assert TrainConfig(pose_pool=6).model_config().pose_pool == 6
    for bad in (0, 7):
        with pytest.raises(InputError, match="pose_pool: must be an integer from 1 to 6"):
            TrainConfig(pose_pool=bad).validated()


def test_temporal_pose_head_sees_other_frames_and_the_frame_head_does_not():
    """A change in frame 0's features or track moves the temporal head's answer at frame 20
    (its dilated convolutions reach 31 frames) and leaves the frame head's alone; both start at
    the mean offset."""
    from rfworld.errors import InputError
    from rfworld.learning.model import box_track, pose_head

    torch.manual_seed(0)
    b, t = 2, 32
    rois = {v: torch.randn(b * t, 8, 6, 6) for v in ("horizontal", "vertical")}
    anchor = torch.randn(b, t, 3)
    track = box_track(anchor, torch.ones(b, t, dtype=torch.bool))
    changed = {v: r.clone() for v, r in rois.items()}
    for r in changed.values():
        r.view(b, t, 8, 6, 6)[:, 0] += 5.0
    for kind, reaches in (("frame", False), ("temporal", True)):
        head = pose_head(ModelConfig(width=4, pose_head=kind), 8).eval()
        mean = torch.randn(14, 3)
        head.init_mean_offset(mean)
        out = head(rois, track).view(b, t, 14, 3)
        assert torch.allclose(out, mean.expand_as(out))  # the mean pose at the start
        torch.nn.init.normal_(head.output_layer.weight)
        before = head(rois, track).view(b, t, 14, 3)[:, 20]
        after = head(changed, track).view(b, t, 14, 3)[:, 20]
        assert (not torch.allclose(before, after)) == reaches
    with pytest.raises(ValueError, match="needs the box track"):
        pose_head(ModelConfig(width=4, pose_head="temporal"), 8)(rois)
    with pytest.raises(InputError, match="pose_head: unknown 'lstm'; choose one of: frame"):
        TrainConfig(pose_head="lstm").validated()


def test_dilated_decoder_reaches_exactly_its_dilations_on_each_side():
    """A change at one frame moves the outputs of the frames within 1 + 2 + 4 + 8 + 16 = 31 of
    it and of no other (stacked 3-tap convolutions of dilation d reach d each); the action
    model's local head reaches 2 frames."""
    from rfworld.learning.model import TEMPORAL_DILATIONS, DilatedDecoder

    torch.manual_seed(0)
    reach = sum(TEMPORAL_DILATIONS)
    t, at = 201, 100
    x = torch.randn(1, 8, t)
    changed = x.clone()
    changed[:, :, at] += 3.0
    decoder = DilatedDecoder(8, 5, hidden=16).eval()
    local = torch.nn.Sequential(torch.nn.Conv1d(8, 16, 5, padding=2), torch.nn.Conv1d(16, 5, 1))
    for net, frames in ((decoder, reach), (local, 2)):
        with torch.no_grad():
            moved = (net(x) - net(changed)).abs().amax(1)[0] > 0
        assert net(x).shape == (1, 5, t)
        assert torch.equal(moved.nonzero().flatten(), torch.arange(at - frames, at + frames + 1))


def test_action_model_heads_score_every_frame_of_every_person():
    from rfworld.errors import InputError
    from rfworld.learning.tasks.action import ActionModel

    torch.manual_seed(0)
    x = {"horizontal": torch.randn(2, 9, 16, 16), "vertical": torch.randn(2, 9, 16, 8)}
    box = torch.tensor([2.0, 2.0, 12.0, 12.0])
    boxes = {
        "horizontal": box.expand(2, 9, 3, 4).clone(),
        "vertical": torch.tensor([2.0, 2.0, 12.0, 6.0]).expand(2, 9, 3, 4).clone(),
    }
    for head in ("local", "temporal"):
        model = ActionModel(ModelConfig(width=4, encoder_blocks=2, action_head=head), 25).eval()
        assert model(x, boxes).shape == (2, 9, 3, 25)
    with pytest.raises(ValueError, match="action_head: unknown 'lstm'"):
        ActionModel(ModelConfig(width=4, action_head="lstm"), 25)
    with pytest.raises(InputError, match="action_head: unknown 'lstm'; choose one of: local"):
        TrainConfig(action_head="lstm").validated()


def test_saved_model_configs_read_back_and_older_ones_keep_their_head():
    cfg = ModelConfig(width=4, action_head="local")
    assert ModelConfig.from_dict(cfg.to_dict()) == cfg
    assert ModelConfig.from_dict(ModelConfig().to_dict()).action_head == "temporal"
    older = {k: v for k, v in ModelConfig().to_dict().items() if k != "action_head"}
    assert ModelConfig.from_dict(older).action_head == "local"


def test_box_track_is_relative_to_the_clip_and_zero_without_a_box():
    from rfworld.learning.model import box_track

    anchor = torch.tensor([[[1.0, 2.0, 0.0], [2.0, 2.0, 0.0], [9.0, 9.0, 9.0], [3.0, 2.0, 0.0]]])
    boxed = torch.tensor([[True, True, False, True]])
    got = box_track(anchor, boxed)[0]
    torch.testing.assert_close(
        got[:, :3], torch.tensor([[-1.0, 0, 0], [0, 0, 0], [0, 0, 0], [1, 0, 0]])
    )
    torch.testing.assert_close(
        got[:, 3:6], torch.tensor([[0.0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 0, 0]])
    )
    torch.testing.assert_close(got[:, 6], torch.tensor([1.0, 1.0, 0.0, 1.0]))


def test_pose_crop_reads_the_input_inside_the_box_only():
    """With --pose-crop the head reads the input heatmap at the box: changing input pixels inside
    the box moves the keypoints even where the encoder's features are held fixed; changing them
    outside does not."""
    from rfworld.datasets.schema import GridSpec
    from rfworld.errors import InputError
    from rfworld.learning.tasks.pose import PoseModel

    torch.manual_seed(0)
    grids = {
        "horizontal": GridSpec(("depth", "azimuth"), ((0.0, 8.0), (-4.0, 4.0)), (16, 16)),
        "vertical": GridSpec(("depth", "elevation"), ((0.0, 8.0), (-1.6, 2.0)), (16, 8)),
    }
    model = PoseModel(ModelConfig(width=4, pose_crop=8), grids).eval()
    torch.nn.init.normal_(model.head.output_layer.weight)
    x = {"horizontal": torch.randn(1, 4, 16, 16), "vertical": torch.randn(1, 4, 16, 8)}
    box = {v: torch.tensor([2.0, 4.0, 6.0, 9.0]).expand(1, 4, 4) for v in x}
    feats = model.encoder(x)
    with torch.no_grad():
        base = model(x, box, feats)
        inside = {v: t.clone() for v, t in x.items()}
        inside["horizontal"][..., 5:8, 3:5] += 3.0
        outside = {v: t.clone() for v, t in x.items()}
        outside["horizontal"][..., 12:, 10:] += 3.0
        assert not torch.allclose(model(inside, box, feats), base)
        torch.testing.assert_close(model(outside, box, feats), base)
    with pytest.raises(InputError, match="pose_crop: must be an integer from 0 to 64"):
        TrainConfig(pose_crop=-1).validated()
