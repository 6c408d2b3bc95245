"""The task encoders on each person's window (``ModelConfig.encoder_input="window"``): crops of the
maps at the input's resolution that follow the box, encoded on their own (pose, action, re-ID)."""

import dataclasses
import math

import pytest
import torch

from rfworld.datasets.schema import GridSpec
from rfworld.errors import InputError
from rfworld.learning.features import FeatureCache, frozen_features
from rfworld.learning.inputs import box_anchor_m
from rfworld.learning.model import FEATURE_STRIDE, ModelConfig, window_pixels
from rfworld.learning.tasks.action import ActionModel
from rfworld.learning.tasks.pose import PoseModel
from rfworld.learning.tasks.reid import ReidModel
from rfworld.learning.train import TrainConfig

GRIDS = {  # the rfpose grids: 8.3 cm x 8.3 cm horizontal, 8.3 cm x 7.5 cm vertical pixels
    "horizontal": GridSpec(("depth", "azimuth"), ((0.0, 8.0), (-4.0, 4.0)), (96, 96)),
    "vertical": GridSpec(("depth", "elevation"), ((0.0, 8.0), (-1.6, 2.0)), (96, 48)),
}
CFG = ModelConfig(width=4, encoder_blocks=3, decoder_blocks=1, roi_window_m=2.4,
                  encoder_input="window")  # fmt: skip


@pytest.mark.parametrize("window_m", [0.5, 2.4, 2.41, 3.0])
def test_the_crop_samples_the_window_at_the_finest_pixel(window_m):
    n = window_pixels(GRIDS, window_m)
    finest = 3.6 / 48  # [m] the vertical view's elevation pixel
    assert n % FEATURE_STRIDE == 0
    assert n * finest >= window_m - 1e-9 and (n - FEATURE_STRIDE) * finest < window_m
    assert window_pixels(GRIDS, 2.4) == math.ceil(2.4 / finest) == 32
    with pytest.raises(ValueError, match="window side > 0"):
        window_pixels(GRIDS, 0.0)


def _boxes(shift_px: float = 0.0, people: int = 0):
    h = torch.tensor([40.0 + shift_px, 30, 46 + shift_px, 34])
    v = torch.tensor([10.0, 30, 30, 34])
    shape = (2, 5, people, 4) if people else (2, 5, 4)
    return {"horizontal": h.expand(shape).clone(), "vertical": v.expand(shape).clone()}


def test_the_encoder_sees_the_person_centred_wherever_the_box_is():
    """Maps and box moved together by whole pixels across the range give the frame head the same
    offsets from the box anchor: the encoder reads only the window, following the box; content
    outside the window does not reach it."""
    torch.manual_seed(0)
    model = PoseModel(CFG, GRIDS).eval()
    torch.nn.init.normal_(model.head.output_layer.weight, std=0.1)
    x = {"horizontal": torch.zeros(2, 5, 96, 96), "vertical": torch.randn(2, 5, 96, 48)}
    x["horizontal"][..., 28:36, 38:50] = torch.randn(2, 5, 8, 12)
    moved = {"horizontal": torch.roll(x["horizontal"], 6, dims=-1), "vertical": x["vertical"]}
    with torch.no_grad():
        base = model(x, _boxes())
        shifted = model(moved, _boxes(6.0))
        a0, a1 = box_anchor_m(_boxes(), GRIDS), box_anchor_m(_boxes(6.0), GRIDS)
        torch.testing.assert_close(shifted - a1[..., None, :], base - a0[..., None, :])
        far = {v: t.clone() for v, t in x.items()}
        far["horizontal"][..., 80:90, 80:90] += 5.0  # 4 m from the box: outside its window
        torch.testing.assert_close(model(far, _boxes()), base)
        near = {v: t.clone() for v, t in x.items()}
        near["horizontal"][..., 22:24, 43:45] += 5.0  # 0.75 m from the box centre: inside
        assert not torch.allclose(model(near, _boxes()), base)


MODELS = {  # a task model on window crops, and the axis of its people in a multi-person output
    "pose": (lambda: PoseModel(CFG, GRIDS), 2),
    "action": (lambda: ActionModel(dataclasses.replace(CFG, task_pool=2), 7, GRIDS), 2),
    "reid": (lambda: ReidModel(dataclasses.replace(CFG, task_pool=2), 4, GRIDS), 1),
}


@pytest.mark.parametrize("task", MODELS)
def test_several_people_give_what_each_gives_alone(task):
    """People packed into one encoder pass get what each gets alone; a slot without a box in its
    clip (nobody there) is not encoded and gets zeros."""
    torch.manual_seed(0)
    make, axis = MODELS[task]
    model = make().eval()
    x = {"horizontal": torch.randn(2, 5, 96, 96), "vertical": torch.randn(2, 5, 96, 48)}
    three = _boxes(people=3)
    three["horizontal"][:, :, 1] += torch.tensor([20.0, 0, 20, 0])
    three["horizontal"][1, :, 1] = 0.0  # the second clip has one person
    for b in three.values():
        b[:, :, 2] = 0.0  # nobody in the third slot
    with torch.no_grad():
        every = model(x, three)
        tail = {"pose": (14, 3), "action": (7,), "reid": (128,)}[task]
        assert every.shape == ((2, 5, 3, *tail) if axis == 2 else (2, 3, *tail))
        for k in range(2):
            alone = model(x, {v: b[:, :, k] for v, b in three.items()})
            torch.testing.assert_close(every.select(axis, k), alone)
        assert (every.select(axis, 2) == 0).all() and (every.select(axis, 1)[1] == 0).all()
        nobody = {v: torch.zeros_like(b) for v, b in three.items()}
        assert (model.train()(x, nobody) == 0).all()


@pytest.mark.parametrize("task", ["action", "reid"])
def test_the_action_and_reid_encoders_read_only_the_window(task):
    """Maps and box moved together give the same scores or embedding (nothing of where in the
    room the window lies reaches these heads); content outside the window does not reach them,
    content inside does."""
    torch.manual_seed(0)
    model = MODELS[task][0]().eval()
    x = {"horizontal": torch.zeros(2, 5, 96, 96), "vertical": torch.randn(2, 5, 96, 48)}
    x["horizontal"][..., 28:36, 38:50] = torch.randn(2, 5, 8, 12)
    moved = {"horizontal": torch.roll(x["horizontal"], 6, dims=-1), "vertical": x["vertical"]}
    with torch.no_grad():
        base = model(x, _boxes())
        torch.testing.assert_close(model(moved, _boxes(6.0)), base)
        far = {v: t.clone() for v, t in x.items()}
        far["horizontal"][..., 80:90, 80:90] += 5.0
        torch.testing.assert_close(model(far, _boxes()), base)
        near = {v: t.clone() for v, t in x.items()}
        near["horizontal"][..., 22:24, 43:45] += 5.0
        assert not torch.allclose(model(near, _boxes()), base)


def test_a_frozen_window_encoder_is_in_eval_mode_and_caches_nothing():
    """The fixed setting's feature cache holds whole-map features; an encoder on window crops has
    none to reuse, so nothing is stored, and its batch norm still runs on stored statistics."""
    model = MODELS["reid"][0]().train()
    cache = FeatureCache()
    x = {"horizontal": torch.randn(1, 5, 96, 96), "vertical": torch.randn(1, 5, 96, 48)}
    batch = {"sequence": torch.tensor([0]), "start": torch.tensor([0])}
    assert frozen_features(cache, model, x, batch) is None
    assert len(cache) == 0 and not model.encoder.training and model.frames.training


def test_a_window_input_needs_a_window_and_a_frame_or_temporal_head():
    with pytest.raises(InputError, match="roi_window_m > 0") as e:
        TrainConfig(encoder_input="window").validated()
    assert "encoder_input" in e.value.fields
    with pytest.raises(InputError, match="pose_head 'heatmap'"):
        TrainConfig(encoder_input="window", roi_window_m=2.4, pose_head="heatmap").validated()
    with pytest.raises(
        InputError, match="encoder_input: unknown 'crop'; choose one of: map, window"
    ):
        TrainConfig(encoder_input="crop").validated()
    with pytest.raises(ValueError, match="not with the heatmap head"):
        PoseModel(ModelConfig(roi_window_m=2.4, encoder_input="window", pose_head="heatmap"), GRIDS)
