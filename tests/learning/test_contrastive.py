"""Contrastive and whole-map methods: losses by hand, EMA and queue after the optimiser step, CPC
causality, and every method training on the tiny corpus."""

import math

import pytest
import torch

from rfworld.errors import InputError
from rfworld.learning.contrastive import (
    BYOLTGUL,
    CPCTGUL,
    ContrastiveConfig,
    MoCoTGUL,
    byol_loss,
    info_nce,
    nt_xent,
)
from rfworld.learning.masking import frame_mask
from rfworld.learning.methods import METHODS, MaskConfig
from rfworld.learning.model import ModelConfig
from rfworld.learning.train import TrainConfig, pretrain

SMALL = ModelConfig(width=4)


def test_info_nce_by_hand():
    q = torch.tensor([[1.0, 0.0]])
    keys = torch.tensor([[[2.0, 0.0], [0.0, 3.0]]])  # cosine 1 and 0
    assert info_nce(q, keys, 1.0).item() == pytest.approx(math.log(1 + math.exp(-1)))
    assert info_nce(q, keys, 0.5).item() == pytest.approx(math.log(1 + math.exp(-2)))


def test_nt_xent_by_hand():
    a = torch.tensor([[1.0, 0.0], [0.0, 1.0]])
    # Each row: its pair at cosine 1, the two others at cosine 0 -> log(1 + 2 / e).
    assert nt_xent(a, a.clone(), 1.0).item() == pytest.approx(math.log(1 + 2 / math.e))


def test_byol_loss_by_hand():
    p = torch.tensor([[1.0, 0.0], [1.0, 1.0]])
    t = torch.tensor([[0.0, 5.0], [2.0, 2.0]])
    assert byol_loss(p, t).item() == pytest.approx((2.0 + 0.0) / 2)


def test_masking_strategies_place_the_frames_they_claim():
    g = torch.Generator().manual_seed(3)
    m = frame_mask("random_frames", 400, 100, g, probability=0.25)
    assert abs(m.float().mean().item() - 0.25) < 0.01
    one = frame_mask("random_segments", 1, 100, torch.Generator().manual_seed(5), 1, 7)
    on = one[0].nonzero().flatten()
    assert len(on) == 7 and (on[-1] - on[0]).item() == 6
    assert not frame_mask("none", 2, 10, g).any()


def _batch(b=3, t=50, h=16, w=12, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = {
        "horizontal": torch.randn(b, t, h, w, generator=g),
        "vertical": torch.randn(b, t, h, w // 2, generator=g),
    }
    box = torch.tensor([3.0, 4.0, 9.0, 12.0])
    boxes = {
        "horizontal": box.expand(b, t, 4).clone(),
        "vertical": torch.tensor([1.0, 4.0, 5.0, 12.0]).expand(b, t, 4).clone(),
    }
    return x, boxes


def _step(model, x, boxes, seed=0):
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-2)
    loss = model.loss(x, boxes, torch.Generator().manual_seed(seed))["loss"]
    opt.zero_grad()
    loss.backward()
    opt.step()
    return opt


def test_moco_updates_keys_and_queue_after_the_optimiser_step():
    ccfg = ContrastiveConfig(queue_size=8, momentum=0.9, projection_dim=16)
    model = MoCoTGUL(SMALL, ccfg)
    x, boxes = _batch()
    queue0 = model.queue.clone()
    key0 = [p.clone() for p in model.key_net.parameters()]
    _step(model, x, boxes)
    # The optimiser step alone leaves the key network and the queue as they were.
    assert torch.equal(model.queue, queue0)
    assert all(torch.equal(a, b) for a, b in zip(key0, model.key_net.parameters(), strict=True))
    pending = model._pending.clone()
    model.after_step(0.1)
    online = list(model.net.parameters())
    for old, new, q in zip(key0, model.key_net.parameters(), online, strict=True):
        torch.testing.assert_close(new, 0.9 * old + 0.1 * q)
    torch.testing.assert_close(model.queue[:3], pending)
    torch.testing.assert_close(model.queue[3:], queue0[3:])
    assert int(model.queue_ptr) == 3


def test_byol_target_follows_the_online_network_after_the_step():
    model = BYOLTGUL(SMALL, ContrastiveConfig(momentum=0.96, projection_dim=16))
    x, boxes = _batch()
    target0 = [p.clone() for p in model.target.parameters()]
    _step(model, x, boxes)
    assert all(torch.equal(a, b) for a, b in zip(target0, model.target.parameters(), strict=True))
    model.after_step(0.5)
    for old, new, q in zip(target0, model.target.parameters(), model.net.parameters(), strict=True):
        torch.testing.assert_close(new, 0.96 * old + 0.04 * q)
    # tau follows the cosine schedule: halfway, 1 - 0.04 / 2.
    assert float(model.tau) == pytest.approx(1 - 0.04 * (math.cos(math.pi * 0.5) + 1) / 2)


def test_cpc_context_cannot_see_its_target():
    cfg = ModelConfig(width=4)
    k = 2 * cfg.temporal_reach + 1
    model = CPCTGUL(cfg, ContrastiveConfig(cpc_horizon=k, projection_dim=8)).eval()
    x, boxes = _batch(b=1, t=k + 20)
    x = {v: a.requires_grad_(True) for v, a in x.items()}
    z, c = model.context(x, boxes)
    t = 10
    (gc,) = torch.autograd.grad(c[0, t].sum(), [x["horizontal"]], retain_graph=True)
    (gz,) = torch.autograd.grad(z[0, t + k].sum(), [x["horizontal"]])
    seen_by_context = gc[0].abs().flatten(1).sum(1).nonzero().flatten()
    seen_by_target = gz[0].abs().flatten(1).sum(1).nonzero().flatten()
    assert seen_by_context.max().item() == t + cfg.temporal_reach
    assert seen_by_target.min().item() == t + k - cfg.temporal_reach
    assert seen_by_context.max() < seen_by_target.min()
    with pytest.raises(InputError, match="temporal reach"):
        CPCTGUL(cfg, ContrastiveConfig(cpc_horizon=2 * cfg.temporal_reach))


@pytest.mark.parametrize("name", sorted(METHODS))
def test_every_method_lowers_its_loss_on_a_fixed_batch(name):
    torch.manual_seed(0)
    ccfg = ContrastiveConfig(projection_dim=16, queue_size=16, cpc_horizon=39)
    model = METHODS[name](SMALL, MaskConfig("random_segments", 2, 3), ccfg)
    x, boxes = _batch(b=4, t=48)
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-3)
    losses = []
    for _ in range(12):
        loss = model.loss(x, boxes, torch.Generator().manual_seed(1))[
            "loss"
        ]  # same masks and crops
        opt.zero_grad()
        loss.backward()
        opt.step()
        if hasattr(model, "after_step"):
            model.after_step(0.0)
        losses.append(loss.item())
    # MoCo's first steps compare against the random initial queue; once the queue holds this
    # batch's own (stale) keys, the loss jumps, then falls: compare from there.
    start = ccfg.queue_size // 4 if name == "moco_tgul" else 0
    assert losses[-1] < losses[start], losses


@pytest.mark.parametrize("name", sorted(METHODS))
def test_every_method_trains_an_epoch_on_the_tiny_corpus(name, tiny_corpus, tmp_path):
    cfg = TrainConfig(
        epochs=1, batch_size=3, clip_len=45, width=4, mask_segments=2, mask_size=3,
        queue_size=8, cpc_horizon=39,
    )  # fmt: skip
    metrics = pretrain(name, tiny_corpus, tmp_path / name, cfg, progress=False)
    assert len(metrics["epochs"]) == 1 and math.isfinite(metrics["final_loss"])
    state = torch.load(tmp_path / name / "last.pt", weights_only=True)
    assert state["name"] == name and any(k.startswith("encoder.") for k in state["model"])
