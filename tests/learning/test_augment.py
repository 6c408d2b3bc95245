"""The mirror augmentation against the radar itself: a mirrored scene's maps and labels."""

import numpy as np
import pytest
import torch

from rfworld.datasets.schema import KEYPOINT_NAMES, GridSpec
from rfworld.learning.augment import MIRROR_KEYPOINTS, mirror_boxes, mirror_clips
from rfworld.learning.inputs import box_anchor_m
from rfworld.rf_render import RadarPose
from rfworld.rf_render.heatmap import Beamformer
from rfworld.rf_render.if_synthesis import if_from_paths
from rfworld.rf_render.radar import radar_preset

POSE = RadarPose(np.zeros(3), np.eye(3))


def _maps(radar, points, amplitudes):
    points = np.asarray(points, float)[None]
    iq = if_from_paths(radar, POSE, points, np.linalg.norm(points, axis=-1), amplitudes[None])
    bf = Beamformer(radar)
    spec = bf.range_spectrum(iq)
    return bf.view(spec, "horizontal")[0], bf.view(spec, "vertical")[0]


@pytest.mark.parametrize("preset", ["lowres", "rfpose", "ti77"])
def test_the_radar_images_a_mirrored_scene_as_the_mirrored_maps(preset):
    """The premise, from the reference imaging: scatterers at (-x, y, z) give the horizontal map
    flipped along azimuth and the same vertical map (ti77's MIMO arrays are centred too)."""
    radar = radar_preset(preset)
    rng = np.random.default_rng(3)
    pts = np.stack(
        [rng.uniform(-1.5, 1.5, 6), rng.uniform(2.0, 5.0, 6), rng.uniform(-0.8, 0.8, 6)], -1
    )
    amp = rng.uniform(0.5, 1.0, 6) * 1e-6
    h, v = _maps(radar, pts, amp)
    hm, vm = _maps(radar, pts * [-1, 1, 1], amp)
    scale = max(h.max(), v.max())
    np.testing.assert_allclose(hm, h[:, ::-1], atol=2e-4 * scale)
    np.testing.assert_allclose(vm, v, atol=2e-4 * scale)
    assert h.max() > 0 and not np.allclose(h, h[:, ::-1], atol=1e-2 * scale)  # not symmetric


def test_mirror_keypoints_trade_left_and_right_and_keep_the_midline():
    names = [KEYPOINT_NAMES[i] for i in MIRROR_KEYPOINTS]
    for n, m in zip(KEYPOINT_NAMES, names, strict=True):
        assert m == (n.replace("l_", "r_") if n.startswith("l_") else n.replace("r_", "l_"))
    assert sorted(MIRROR_KEYPOINTS) == list(range(14))


def test_a_mirrored_box_has_the_mirrored_anchor_and_empty_boxes_stay_empty():
    grids = {
        "horizontal": GridSpec(("depth", "azimuth"), ((0.0, 8.0), (-4.0, 4.0)), (96, 96)),
        "vertical": GridSpec(("depth", "elevation"), ((0.0, 8.0), (-1.6, 2.0)), (96, 48)),
    }
    boxes = {
        "horizontal": torch.tensor([[30.0, 40.0, 36.0, 47.0], [0.0, 0.0, 0.0, 0.0]]),
        "vertical": torch.tensor([[20.0, 40.0, 28.0, 47.0], [0.0, 0.0, 0.0, 0.0]]),
    }
    mirrored = dict(boxes, horizontal=mirror_boxes(boxes["horizontal"], 96))
    a, b = box_anchor_m(boxes, grids)[0], box_anchor_m(mirrored, grids)[0]
    torch.testing.assert_close(b, a * torch.tensor([-1.0, 1.0, 1.0]))
    assert (mirrored["horizontal"][1] == 0).all()
    torch.testing.assert_close(mirror_boxes(mirrored["horizontal"], 96), boxes["horizontal"])


def test_mirror_clips_mirrors_only_the_chosen_clips_and_twice_is_the_identity():
    g = torch.Generator().manual_seed(0)
    b, t, p = 3, 4, 2
    x = {"horizontal": torch.randn(b, t, 8, 6, generator=g), "vertical": torch.randn(b, t, 8, 5)}
    batch = {
        "boxes_horizontal": torch.rand(b, t, p, 4, generator=g) * 6,
        "boxes_vertical": torch.rand(b, t, p, 4, generator=g) * 5,
        "keypoints": torch.randn(b, t, p, 14, 3, generator=g),
        "actions": torch.zeros(b, t, p, dtype=torch.long),
    }
    flip = torch.tensor([True, False, True])
    x2, batch2 = mirror_clips(x, batch, flip)
    torch.testing.assert_close(x2["horizontal"][0], x["horizontal"][0].flip(-1))
    torch.testing.assert_close(x2["horizontal"][1], x["horizontal"][1])
    assert x2["vertical"] is x["vertical"] and batch2["actions"] is batch["actions"]
    k = KEYPOINT_NAMES.index("l_wrist")
    r = KEYPOINT_NAMES.index("r_wrist")
    torch.testing.assert_close(
        batch2["keypoints"][2, :, :, k, 0], -batch["keypoints"][2, :, :, r, 0]
    )
    torch.testing.assert_close(
        batch2["keypoints"][2, :, :, k, 1:], batch["keypoints"][2, :, :, r, 1:]
    )
    torch.testing.assert_close(batch2["keypoints"][1], batch["keypoints"][1])
    x3, batch3 = mirror_clips(x2, batch2, flip)
    torch.testing.assert_close(x3["horizontal"], x["horizontal"])
    for key in ("boxes_horizontal", "keypoints"):
        torch.testing.assert_close(batch3[key], batch[key])
    with pytest.raises(ValueError, match="cached features"):
        mirror_clips({}, batch, flip)


def test_the_flip_test_of_a_mirrored_clip_is_the_mirrored_flip_test(toy_grids):
    """Averaging a clip's keypoints with its mirror image's makes any pose model exactly
    mirror-equivariant (a model of random weights is not): the flip test's keypoints of the
    mirrored clip are its keypoints of the clip, mirrored."""
    from rfworld.learning.augment import mirror_keypoints
    from rfworld.learning.model import ModelConfig
    from rfworld.learning.tasks.pose import PoseModel, mirror_averaged

    torch.manual_seed(0)
    cfg = ModelConfig(width=4, encoder_blocks=3, decoder_blocks=1, pose_head="temporal")
    model = PoseModel(cfg, toy_grids).eval()
    x = {"horizontal": torch.randn(2, 5, 16, 16), "vertical": torch.randn(2, 5, 16, 8)}
    batch = {
        "boxes_horizontal": torch.tensor([[2.0, 3, 8, 9], [5, 1, 12, 7]]).expand(2, 5, 2, 4),
        "boxes_vertical": torch.tensor([[3.0, 1, 9, 5], [5, 2, 11, 7]]).expand(2, 5, 2, 4),
        "keypoints": torch.zeros(2, 5, 2, 14, 3),
    }

    def flip_test(x, batch):
        pred = model(x, {v: batch[f"boxes_{v}"] for v in ("horizontal", "vertical")})
        return pred, mirror_averaged(model, x, batch, pred)

    with torch.no_grad():
        plain, averaged = flip_test(x, batch)
        xm, bm = mirror_clips(x, batch, torch.ones(2, dtype=torch.bool))
        plain_m, averaged_m = flip_test(xm, bm)
    assert (plain_m - mirror_keypoints(plain)).abs().max() > 1e-3  # not equivariant by itself
    torch.testing.assert_close(averaged_m, mirror_keypoints(averaged), atol=1e-5, rtol=1e-5)
