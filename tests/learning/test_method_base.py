"""Every pretraining method is a ``PretrainingMethod``: an encoder the tasks start from, a loss,
and the after-step hook the trainer calls."""

import pytest
import torch

from rfworld.learning.contrastive import ContrastiveConfig
from rfworld.learning.method_base import PretrainingMethod
from rfworld.learning.methods import METHODS, MaskConfig
from rfworld.learning.model import ModelConfig, RadarEncoder


def test_every_method_is_a_pretraining_method_with_an_encoder():
    cfg = ModelConfig(width=4, encoder_blocks=3, decoder_blocks=1)
    for name, make in METHODS.items():
        method = make(cfg, MaskConfig(), ContrastiveConfig())
        assert isinstance(method, PretrainingMethod), name
        assert isinstance(method.encoder, RadarEncoder), name
    inpaint = METHODS["inpaint_tgul"](cfg, MaskConfig(), ContrastiveConfig())
    before = [p.clone() for p in inpaint.parameters()]
    inpaint.after_step(0.5)  # a method without its own hook: nothing by default
    assert all(torch.equal(a, b) for a, b in zip(before, inpaint.parameters(), strict=True))
    with pytest.raises(TypeError, match="abstract"):  # a method must define its loss
        PretrainingMethod()
