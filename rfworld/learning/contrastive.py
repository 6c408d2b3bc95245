"""Contrastive pretraining with the trajectory ROI (TGUL section 5.3): SimCLR, MoCo, BYOL and CPC.

Shared pieces. The encoder runs over the whole clip; each frame's features are cropped at the ROI
with ROI Align, after a crop-and-resize augmentation of the box (random scale and shift of the box,
never a crop of the whole input, which would cut the person out). The projection head (one residual
block, pooling, a linear layer) maps a frame's ROI features of both views to an embedding. A
positive pair is two augmentations of one clip at frames at most ``positive_window`` apart; the other
clips of the batch (and, for MoCo, the queue) are the negatives.

- ``info_nce``: cross-entropy of cosine similarities / temperature with the positive at index 0.
- SimCLR: the symmetric NT-Xent over 2N embeddings.
- MoCo: queries from the online network, keys from a momentum copy (EMA ``momentum``) and a queue
  of ``queue_size`` past keys; ``after_step`` (called after the optimiser step) updates the copy and
  enqueues the batch's keys.
- BYOL: online projector + predictor against an EMA target (tau from ``momentum`` to 1 on a cosine
  schedule over training); loss 2 - 2 cos, symmetrised; the target updates in ``after_step``.
- CPC: per-frame embeddings z_t, a GRU context c_t over z_1..z_t, and a linear prediction of
  z_{t+k} with k = ``cpc_horizon`` frames (1.5 s), scored by InfoNCE against the other clips' and
  times' embeddings. The encoder sees +-19 frames (9 blocks), so c_t reaches frame t + 19 and the
  target z_{t+k} starts at t + k - 19: k must exceed 38 (checked), and the context cannot see its
  target (tests/learning/test_contrastive.py checks it by autograd). Batch normalisation in training
  mode shares statistics over the whole clip; the check is in evaluation mode.

When several processes train together (DDP), the negatives of SimCLR, MoCo and CPC are gathered
from every rank with gradient (``gather_with_grad``).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from rfworld.errors import InputError
from rfworld.learning.method_base import PretrainingMethod
from rfworld.learning.model import (
    FEATURE_STRIDE,
    VIEWS,
    ModelConfig,
    RadarEncoder,
    ResBlock2d,
    crop_rois,
)


@dataclass(frozen=True)
class ContrastiveConfig:
    """Contrastive settings (units in the names).

    Attributes:
      temperature: InfoNCE temperature tau.
      projection_dim: embedding size.
      positive_window: most frames between the two frames of a positive pair (S).
      queue_size: MoCo queue length K.
      momentum: MoCo key-encoder EMA; BYOL's starting tau.
      cpc_horizon: frames ahead CPC predicts (1.5 s at the corpus frame rate).
      cpc_steps: context times drawn per clip for CPC's loss.
      box_scale: crop-and-resize scale range of the box is [1 - s, 1 + s].
      box_shift: shift of the box centre, at most this fraction of its size.
    """

    temperature: float = 0.1
    projection_dim: int = 128
    positive_window: int = 10
    queue_size: int = 1024
    momentum: float = 0.99
    cpc_horizon: int = 45
    cpc_steps: int = 8
    box_scale: float = 0.2
    box_shift: float = 0.1


def info_nce(query: torch.Tensor, keys: torch.Tensor, temperature: float) -> torch.Tensor:
    """Mean InfoNCE loss: query [N, D] against keys [N, K, D] (key 0 the positive), cosine
    similarity / temperature."""
    q = F.normalize(query, dim=-1)
    k = F.normalize(keys, dim=-1)
    logits = torch.einsum("nd,nkd->nk", q, k) / temperature
    return F.cross_entropy(logits, torch.zeros(len(q), dtype=torch.long, device=q.device))


def nt_xent(a: torch.Tensor, b: torch.Tensor, temperature: float) -> torch.Tensor:
    """SimCLR's loss over 2N embeddings: each of a [N, D] and b [N, D] has its pair as positive and
    the other 2N - 2 as negatives."""
    z = F.normalize(torch.cat([a, b]), dim=-1)
    n = len(a)
    sim = z @ z.t() / temperature
    sim = sim.masked_fill(torch.eye(2 * n, dtype=torch.bool, device=z.device), float("-inf"))
    target = torch.cat([torch.arange(n, 2 * n), torch.arange(0, n)]).to(z.device)
    return F.cross_entropy(sim, target)


def byol_loss(prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean of 2 - 2 cos(prediction, target) over rows."""
    return (2 - 2 * F.cosine_similarity(prediction, target.detach(), dim=-1)).mean()


def gather_with_grad(x: torch.Tensor) -> torch.Tensor:
    """All ranks' rows of ``x`` concatenated (gradient flows back to each rank's own rows); ``x``
    itself when not running distributed."""
    import torch.distributed as dist

    if not (dist.is_available() and dist.is_initialized()) or dist.get_world_size() == 1:
        return x
    from torch.distributed.nn.functional import all_gather

    return torch.cat(all_gather(x))


def augment_boxes(
    boxes: torch.Tensor, cfg: ContrastiveConfig, gen: torch.Generator
) -> torch.Tensor:
    """Crop-and-resize augmentation of boxes [..., 4] (x0, y0, x1, y1): one random scale and shift
    per clip (leading dimension), the same over its frames."""
    b = boxes.shape[0]
    shape = (b,) + (1,) * (boxes.dim() - 2)
    scale = 1 + cfg.box_scale * (2 * torch.rand(shape, generator=gen) - 1)
    shift = cfg.box_shift * (2 * torch.rand(shape + (2,), generator=gen) - 1)
    scale, shift = scale.to(boxes.device), shift.to(boxes.device)
    centre = (boxes[..., :2] + boxes[..., 2:]) / 2
    size = (boxes[..., 2:] - boxes[..., :2]).clamp_min(1.0)
    centre = centre + shift * size
    half = size * scale[..., None] / 2
    return torch.cat([centre - half, centre + half], dim=-1)


class ProjectionHead(nn.Module):
    """One residual block per view over ROI features [N, C, r, r], pooled, concatenated, linear."""

    def __init__(self, in_channels: int, dim: int):
        super().__init__()
        self.blocks = nn.ModuleDict({v: ResBlock2d(in_channels) for v in VIEWS})
        self.out = nn.Linear(2 * in_channels, dim)

    def forward(self, rois: dict[str, torch.Tensor]) -> torch.Tensor:
        parts = [self.blocks[v](rois[v]).mean(dim=(2, 3)) for v in VIEWS]
        return self.out(torch.cat(parts, 1))


class _Embedder(nn.Module):
    """Encoder + per-frame ROI crops + projection: clip -> [B, T, D] embeddings."""

    def __init__(self, cfg: ModelConfig, ccfg: ContrastiveConfig):
        super().__init__()
        self.cfg = cfg
        self.encoder = RadarEncoder(cfg)
        self.head = ProjectionHead(self.encoder.out_channels, ccfg.projection_dim)

    def features(self, x: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return self.encoder(x)

    def embed(self, feats: dict[str, torch.Tensor], boxes: dict[str, torch.Tensor]) -> torch.Tensor:
        b, t = boxes["horizontal"].shape[:2]
        r = self.cfg.roi_size
        rois = {
            v: crop_rois(feats[v], boxes[v], r, 1.0 / FEATURE_STRIDE).flatten(0, 1) for v in VIEWS
        }
        return self.head(rois).view(b, t, -1)


def _frame_pairs(
    b: int, t: int, window: int, gen: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per clip, a frame t1 and a frame t2 with |t1 - t2| <= window, both inside [0, t)."""
    t1 = torch.randint(0, t, (b,), generator=gen)
    off = torch.randint(-window, window + 1, (b,), generator=gen)
    return t1, (t1 + off).clamp(0, t - 1)


def _pick(z: torch.Tensor, frames: torch.Tensor) -> torch.Tensor:
    return z[torch.arange(len(z), device=z.device), frames.to(z.device)]


class SimCLRTGUL(PretrainingMethod):
    """SimCLR over ROI embeddings: two box augmentations, frames within the window."""

    def __init__(self, cfg: ModelConfig, ccfg: ContrastiveConfig):
        super().__init__()
        self.ccfg = ccfg
        self.net = _Embedder(cfg, ccfg)
        self.encoder = self.net.encoder

    def loss(self, x, boxes, gen):
        b, t = boxes["horizontal"].shape[:2]
        feats = self.net.features(x)
        za = self.net.embed(feats, {v: augment_boxes(boxes[v], self.ccfg, gen) for v in VIEWS})
        zb = self.net.embed(feats, {v: augment_boxes(boxes[v], self.ccfg, gen) for v in VIEWS})
        t1, t2 = _frame_pairs(b, t, self.ccfg.positive_window, gen)
        a, c = gather_with_grad(_pick(za, t1)), gather_with_grad(_pick(zb, t2))
        loss = nt_xent(a, c, self.ccfg.temperature)
        # Negatives per query, all processes' clips counted: 2 N_total - 2.
        return {"loss": loss, "negatives": torch.tensor(float(2 * len(a) - 2))}


class MoCoTGUL(PretrainingMethod):
    """MoCo v2 style: momentum key network and a queue of keys."""

    def __init__(self, cfg: ModelConfig, ccfg: ContrastiveConfig):
        super().__init__()
        self.ccfg = ccfg
        self.net = _Embedder(cfg, ccfg)
        self.encoder = self.net.encoder
        self.key_net = copy.deepcopy(self.net)
        for p in self.key_net.parameters():
            p.requires_grad_(False)
        self.register_buffer(
            "queue", F.normalize(torch.randn(ccfg.queue_size, ccfg.projection_dim), dim=1)
        )
        self.register_buffer("queue_ptr", torch.zeros((), dtype=torch.long))
        self._pending: torch.Tensor | None = None

    def loss(self, x, boxes, gen):
        b, t = boxes["horizontal"].shape[:2]
        t1, t2 = _frame_pairs(b, t, self.ccfg.positive_window, gen)
        q = _pick(
            self.net.embed(
                self.net.features(x), {v: augment_boxes(boxes[v], self.ccfg, gen) for v in VIEWS}
            ),
            t1,
        )
        with torch.no_grad():
            kb = {v: augment_boxes(boxes[v], self.ccfg, gen) for v in VIEWS}
            k = _pick(self.key_net.embed(self.key_net.features(x), kb), t2)
            k = F.normalize(k, dim=-1)
        negatives = self.queue.clone().detach()[None].expand(b, -1, -1)
        loss = info_nce(q, torch.cat([k[:, None], negatives], dim=1), self.ccfg.temperature)
        self._pending = gather_with_grad(k).detach()
        return {"loss": loss}

    @torch.no_grad()
    def after_step(self, progress: float) -> None:
        """After the optimiser step: EMA of the key network, then the batch's keys enqueued."""
        m = self.ccfg.momentum
        for pk, pq in zip(self.key_net.parameters(), self.net.parameters(), strict=True):
            pk.mul_(m).add_(pq.detach(), alpha=1 - m)
        for bk, bq in zip(self.key_net.buffers(), self.net.buffers(), strict=True):
            bk.copy_(bq)
        if self._pending is not None:
            k = self._pending
            n = len(k)
            size = len(self.queue)
            ptr = int(self.queue_ptr)
            idx = (torch.arange(n, device=k.device) + ptr) % size
            self.queue[idx] = k[-size:] if n > size else k
            self.queue_ptr.fill_((ptr + n) % size)
            self._pending = None


class BYOLTGUL(PretrainingMethod):
    """BYOL: online projector + predictor against an EMA target network."""

    def __init__(self, cfg: ModelConfig, ccfg: ContrastiveConfig):
        super().__init__()
        self.ccfg = ccfg
        self.net = _Embedder(cfg, ccfg)
        self.encoder = self.net.encoder
        d = ccfg.projection_dim
        self.predictor = nn.Sequential(
            nn.Linear(d, 2 * d), nn.BatchNorm1d(2 * d), nn.ReLU(), nn.Linear(2 * d, d)
        )
        self.target = copy.deepcopy(self.net)
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.register_buffer("tau", torch.tensor(ccfg.momentum))

    def loss(self, x, boxes, gen):
        b, t = boxes["horizontal"].shape[:2]
        t1, t2 = _frame_pairs(b, t, self.ccfg.positive_window, gen)
        ba = {v: augment_boxes(boxes[v], self.ccfg, gen) for v in VIEWS}
        bb = {v: augment_boxes(boxes[v], self.ccfg, gen) for v in VIEWS}
        feats = self.net.features(x)
        pa = self.predictor(_pick(self.net.embed(feats, ba), t1))
        pb = self.predictor(_pick(self.net.embed(feats, bb), t2))
        with torch.no_grad():
            tf = self.target.features(x)
            ta, tb = _pick(self.target.embed(tf, ba), t1), _pick(self.target.embed(tf, bb), t2)
        return {"loss": byol_loss(pa, tb) + byol_loss(pb, ta)}

    @torch.no_grad()
    def after_step(self, progress: float) -> None:
        """After the optimiser step: target <- tau target + (1 - tau) online, then tau follows
        1 - (1 - tau0) (cos(pi progress) + 1) / 2 toward 1 (``progress`` in [0, 1])."""
        tau = float(self.tau)
        for pt, po in zip(self.target.parameters(), self.net.parameters(), strict=True):
            pt.mul_(tau).add_(po.detach(), alpha=1 - tau)
        for bt, bo in zip(self.target.buffers(), self.net.buffers(), strict=True):
            bt.copy_(bo)
        tau0 = self.ccfg.momentum
        self.tau.fill_(1 - (1 - tau0) * (math.cos(math.pi * min(progress, 1.0)) + 1) / 2)


class CPCTGUL(PretrainingMethod):
    """CPC: a GRU context over per-frame ROI embeddings predicts the embedding ``cpc_horizon``
    frames ahead."""

    def __init__(self, cfg: ModelConfig, ccfg: ContrastiveConfig):
        super().__init__()
        self.ccfg = ccfg
        self.net = _Embedder(cfg, ccfg)
        self.encoder = self.net.encoder
        if ccfg.cpc_horizon <= 2 * cfg.temporal_reach:
            raise InputError(
                f"cpc_horizon {ccfg.cpc_horizon}: must exceed twice the encoder's temporal reach "
                f"({2 * cfg.temporal_reach} frames), or the context sees its target",
                ("cpc_horizon",),
            )
        d = ccfg.projection_dim
        self.gru = nn.GRU(d, d, batch_first=True)
        self.predict = nn.Linear(d, d)

    def context(self, x, boxes) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-frame embeddings z [B, T, D] and causal contexts c [B, T, D] (c_t sees z_1..z_t)."""
        z = self.net.embed(self.net.features(x), boxes)
        c, _ = self.gru(z)
        return z, c

    def loss(self, x, boxes, gen):
        k = self.ccfg.cpc_horizon
        t = boxes["horizontal"].shape[1]
        if t <= k:
            raise ValueError(f"CPC needs clips longer than its {k}-frame horizon (got {t} frames)")
        z, c = self.context(x, boxes)
        b = len(z)
        steps = torch.randint(0, t - k, (b, self.ccfg.cpc_steps), generator=gen).to(z.device)
        rows = torch.arange(b, device=z.device)[:, None]
        pred = self.predict(c[rows, steps]).flatten(0, 1)  # [B S, D]
        target = z[rows, steps + k].flatten(0, 1)
        everyone = gather_with_grad(target)
        # Positive: the same clip k frames later; negatives: every other (clip, time) gathered.
        n = len(pred)
        logits = (
            F.normalize(pred, dim=-1) @ F.normalize(everyone, dim=-1).t() / self.ccfg.temperature
        )
        import torch.distributed as dist

        offset = dist.get_rank() * n if dist.is_available() and dist.is_initialized() else 0
        labels = torch.arange(n, device=pred.device) + offset
        return {"loss": F.cross_entropy(logits, labels)}


CONTRASTIVE = {
    "simclr_tgul": SimCLRTGUL,
    "moco_tgul": MoCoTGUL,
    "byol_tgul": BYOLTGUL,
    "cpc_tgul": CPCTGUL,
}
