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
    with pytest.raises(InputError, match="--memory-format: unknown 'nhwc'; choose one of"):
        TrainConfig(memory_format="nhwc").validated()


def test_cudnn_algorithms_is_checked():
    from rfworld.errors import InputError

    assert TrainConfig(cudnn_algorithms="search").validated().cudnn_algorithms == "search"
    with pytest.raises(InputError, match="--cudnn-algorithms: unknown 'fast'; choose one of"):
        TrainConfig(cudnn_algorithms="fast").validated()
