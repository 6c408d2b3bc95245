"""The network input: log-power normalisation and the static scene's removal."""

import numpy as np
import pytest
import torch

from rfworld.errors import InputError
from rfworld.learning.inputs import POWER_FLOOR_W, Normalizer, remove_static
from rfworld.learning.train import TrainConfig


def test_remove_static_matches_a_per_pixel_median_of_the_amplitude():
    rng = np.random.default_rng(0)
    power = rng.exponential(size=(2, 7, 3, 4))  # [B, T, H, W]
    got = remove_static(torch.tensor(power)).numpy()
    amp = np.sqrt(power)
    want = np.zeros_like(power)
    for b in range(2):
        for i in range(3):
            for j in range(4):
                series = amp[b, :, i, j]
                want[b, :, i, j] = np.maximum(series - np.median(series), 0.0) ** 2
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-9)  # float32 amplitudes


def test_static_removal_drops_a_still_wall_and_keeps_a_moving_spot():
    frames = torch.full((9, 5, 5), 4.0)  # a wall returning 4 W in every pixel of every frame
    for t in range(9):
        frames[t, t % 5, 2] = 100.0  # a body crossing the map
    out = remove_static(frames)
    assert torch.all(out[:, :, [0, 1, 3, 4]] == 0.0)
    for t in range(9):
        assert out[t, t % 5, 2] == pytest.approx((10.0 - 2.0) ** 2)


def test_normalizer_carries_its_static_removal_through_its_state():
    clips = [
        {
            v: torch.rand(6, 4, 4) + (torch.arange(6.0)[:, None, None] == 2)
            for v in ("horizontal", "vertical")
        }
        for _ in range(3)
    ]
    norm = Normalizer.fit(clips, "clip")
    again = Normalizer(**norm.state())
    assert again == norm and again.static_removal == "clip"
    batch = {v: torch.stack([c[v] for c in clips]) for v in ("horizontal", "vertical")}
    x = again(batch, torch.device("cpu"))["horizontal"]
    want = torch.log10(remove_static(batch["horizontal"]) + POWER_FLOOR_W)
    torch.testing.assert_close(x, (want - norm.mean["horizontal"]) / norm.std["horizontal"])
    # a checkpoint from before the option kept the whole scene
    old = Normalizer(mean=norm.mean, std=norm.std)
    assert old.static_removal == "none"
    with pytest.raises(ValueError, match="static_removal must be one of none, clip"):
        Normalizer.fit(clips, "sequence")
    with pytest.raises(InputError, match="static_removal: unknown 'frame'; choose one of: none"):
        TrainConfig(static_removal="frame").validated()
