"""Re-identification: each frame's ROI features of both views (``common.FrameFeatures``, as the
action head reads them), averaged over the clip's boxed frames, a linear embedding; trained as
classification over the ``reid_train`` identities, optionally against a room discriminator whose
gradient reaches the embedding reversed (``TrainConfig.room_adversary``) and with each person's
13 bone lengths regressed from the embedding (``TrainConfig.reid_skeleton``). Evaluation embeds
every person of every clip of the ``reid_query`` and ``reid_gallery`` sequences (one item per
clip and person present, its sequence as session) and reports mAP, CMC-1 and CMC-5 (cosine
distance), beside random embeddings' (``floors.reid_chance``), how often the nearest other
person was recorded in the query's room, beside chance (an embedding that carries the room), and
the same scores on bone lengths: the labels' (what body measurements alone separate) and, with a
bone head, its estimates (Euclidean, in units of the gallery's spread); all of it again for whole
tracks (``track``: each person's clips of a sequence averaged)."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rfworld.datasets.reader import RadarClipDataset
from rfworld.datasets.schema import SKELETON_EDGES, manifest_grids, read_split
from rfworld.errors import InputError
from rfworld.learning.encoder_init import prepare_encoder
from rfworld.learning.features import frozen_features
from rfworld.learning.floors import reid_chance
from rfworld.learning.inputs import TASK_PEOPLE, Normalizer, all_boxes, boxed, has_box
from rfworld.learning.loading import _dataset, in_order
from rfworld.learning.metrics import ReidScore, nearest_same_group_share, reid_scores
from rfworld.learning.model import ModelConfig, RadarEncoder
from rfworld.learning.tasks.common import (
    FrameFeatures,
    per_person_frames,
    restore,
    window_side_px,
)

REID_DIM = 128
BONES = tuple(edge for edge in SKELETON_EDGES if edge != (8, 11))
"""Keypoint pairs whose distances are the 13 bone lengths of the 14-keypoint skeleton (its drawn
edges less the hip-to-hip line)."""
SKELETON_BETA_CM = 1.0
"""[cm] where the bone-length loss turns from squared to absolute (smooth L1)."""


def bone_lengths_m(keypoints: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
    """[B, P, 13] each person's bone lengths [m] (``BONES``) averaged over the frames they are
    present in (zeros for a person present in none), from keypoints [B, T, P, 14, 3] [m] and
    present [B, T, P]."""
    a, b = (torch.tensor(side) for side in zip(*BONES, strict=True))
    length = (keypoints[..., a, :] - keypoints[..., b, :]).norm(dim=-1)  # [B, T, P, 13]
    w = present.to(length.dtype)[..., None]
    return (length * w).sum(1) / w.sum(1).clamp(min=1.0)


class ReverseGradient(torch.autograd.Function):
    """The identity forward; the gradient times -1 backward (a domain-adversarial layer)."""

    @staticmethod
    def forward(ctx, x):
        return x.view_as(x)

    @staticmethod
    def backward(ctx, grad):
        return -grad


class ReidModel(nn.Module):
    """Encoder + ROI features averaged over the clip's boxed frames (all frames if none) ->
    embedding [B, D] for boxes {view: [B, T, 4]}, or [B, P, D] for P people; a classifier for
    training, with ``num_rooms`` > 0 a room discriminator (``room_logits``), with ``skeleton``
    a linear map from the embedding to the 13 bone lengths [cm] (``bones``). ``grids`` (the
    views' ``GridSpec``) are needed for a fixed ROI window."""

    def __init__(
        self,
        cfg: ModelConfig,
        num_identities: int,
        grids: dict | None = None,
        num_rooms: int = 0,
        skeleton: bool = False,
    ):
        super().__init__()
        self.window_px = window_side_px(cfg, grids)
        self.encoder = RadarEncoder(cfg)
        c = self.encoder.out_channels
        self.frames = FrameFeatures(cfg, c, grids)
        self.embed = nn.Linear(FrameFeatures.size(cfg, c), REID_DIM)
        self.classify = nn.Linear(REID_DIM, max(1, num_identities))
        self.room = (
            nn.Sequential(
                nn.Linear(REID_DIM, REID_DIM), nn.ReLU(inplace=True), nn.Linear(REID_DIM, num_rooms)
            )
            if num_rooms > 0
            else None
        )
        self.bones = nn.Linear(REID_DIM, len(BONES)) if skeleton else None

    def room_logits(self, emb: torch.Tensor) -> torch.Tensor:
        """[N, rooms] the room discriminator's logits of embeddings [N, D], its gradient into the
        embeddings reversed: the discriminator learns the room, the network learns to hide it."""
        return self.room(ReverseGradient.apply(emb))

    def forward(self, x, boxes, feats=None):
        def head(f, box):  # f [N, T, F]
            w = has_box(box).float()
            w = torch.where(w.sum(1, keepdim=True) > 0, w, torch.ones_like(w))
            return self.embed((f * w[..., None]).sum(1) / w.sum(1)[:, None])

        return per_person_frames(self, x, boxes, feats, head, (REID_DIM,))


def reid_hooks(data_dir, manifest: dict, cfg, init_state, setting: str, cache) -> tuple:
    """(build, step_loss, extra state, the training sequences) of the re-ID task: classification
    over the ``reid_train`` identities (with the room adversary's and the bone lengths' losses
    where their weights are > 0)."""
    within = read_split(data_dir, "reid_train")
    entries = {e["id"]: e for e in manifest["sequences"]}
    train_ids = sorted({entries[s]["subjects"][0] for s in within})
    index = {pid: k for k, pid in enumerate(train_ids)}

    rooms = 1 + max(int(e.get("room_index", -1)) for e in manifest["sequences"])
    adversary = cfg.room_adversary if rooms > 1 else 0.0
    skeleton = cfg.reid_skeleton

    def build(grids, samples):
        model = ReidModel(
            cfg.model_config(), len(train_ids), grids, rooms if adversary else 0, skeleton > 0
        )
        return prepare_encoder(model, init_state, setting)

    def step_loss(model, x, batch, dev, gen):
        feats = frozen_features(cache, model, x, batch)
        emb = model(x, all_boxes(batch, dev), feats)  # [B, P, D]
        ids = batch["person_ids"]
        keep = boxed(batch).any(1) & torch.tensor(
            [[int(p) in index for p in row] for row in ids.tolist()], dtype=torch.bool
        )
        if not keep.any():
            return {"loss": emb.float().sum() * 0.0}
        target = torch.tensor([index[int(p)] for p in ids[keep]], device=dev)
        kept = emb[keep.to(dev)]
        identity = F.cross_entropy(model.classify(kept).float(), target)
        parts = {"identity": identity}
        if adversary:
            room = batch["room"][:, None].expand_as(keep)[keep].to(dev)
            parts["room"] = F.cross_entropy(model.room_logits(kept).float(), room)
        if skeleton:
            bones_cm = 100.0 * bone_lengths_m(batch["keypoints"], batch["present"])[keep]
            parts["bones"] = F.smooth_l1_loss(
                model.bones(kept).float(), bones_cm.to(dev), beta=SKELETON_BETA_CM
            )
        if len(parts) == 1:
            return {"loss": identity}
        weight = {"identity": 1.0, "room": adversary, "bones": skeleton}
        return {"loss": sum(weight[k] * v for k, v in parts.items()), **parts}

    extra = {"identities": train_ids, "rooms": rooms if adversary else 0, "skeleton": skeleton > 0}
    return build, step_loss, extra, within


def evaluate_reid(checkpoint, data_dir, device="cpu", batch_size=8, num_workers=0) -> dict:
    """Re-ID mAP, CMC-1 and CMC-5 on the saved query / gallery split."""
    state, dev, cfg, manifest = restore(checkpoint, data_dir, device)
    if state.get("kind") != "reid":
        raise InputError(
            f"checkpoint {checkpoint}: not a re-ID checkpoint (its task: {state.get('kind')})",
            ("checkpoint",),
        )
    model = ReidModel(
        ModelConfig.from_dict(state["model_config"]),
        len(state["identities"]),
        manifest_grids(manifest),
        state.get("rooms", 0),  # the room discriminator's rooms (0: none, or an older run)
        state.get("skeleton", False),
    ).to(dev)
    model.load_state_dict(state["model"])
    model.eval()
    norm = Normalizer(**state["normalizer"])
    feats, bones = {}, {}
    for part in ("reid_query", "reid_gallery"):
        ds: RadarClipDataset = _dataset(data_dir, part, cfg, cfg.clip_len, max_people=TASK_PEOPLE)
        rows, ids, sessions, measured = [], [], [], []
        with torch.no_grad():
            for batch in in_order(ds, batch_size, num_workers, pin=dev.type == "cuda"):
                emb_t = model(norm(batch, dev), all_boxes(batch, dev))
                emb = emb_t.float().cpu().numpy()
                # [B, P, 13] estimated and true bone lengths [cm]
                est = model.bones(emb_t).float().cpu().numpy() if model.bones else None
                true = 100.0 * bone_lengths_m(batch["keypoints"], batch["present"]).numpy()
                here = batch["present"].any(1).numpy() & (batch["person_ids"].numpy() >= 0)
                for b, k in zip(*np.nonzero(here), strict=True):  # every person in the clip
                    rows.append(emb[b, k])
                    ids.append(int(batch["person_ids"][b, k]))
                    sessions.append(ds.sequence_ids[int(batch["sequence"][b])])
                    measured.append((true[b, k], est[b, k] if est is not None else true[b, k]))
        feats[part] = (np.array(rows), np.array(ids), np.array(sessions))
        bones[part] = np.array(measured).reshape(len(measured), 2, len(BONES))
    q, g = feats["reid_query"], feats["reid_gallery"]
    ranked, score = _ranking(q, g)
    room_of = {e["id"]: e.get("room_index", -1) for e in manifest["sequences"]}
    rooms = {k: np.array([room_of[s] for s in v[2]], dtype=int) for k, v in (("q", q), ("g", g))}
    room = nearest_same_group_share(q[0], q[1], rooms["q"], g[0], g[1], rooms["g"])
    return (
        {
            "task": "reid",
            "split": "reid_query/reid_gallery",
            **ranked,
            "queries_skipped": score.skipped,
            # how often the nearest other person was recorded in the query's room, against chance
            "nearest_same_room_share": room.share,
            "same_room_chance": room.chance,
        }
        | _bone_matching(q, g, bones["reid_query"], bones["reid_gallery"], model.bones is not None)
        | {"track": _track_scores(q, g, bones["reid_query"], bones["reid_gallery"], model.bones)}
    )


def _ranking(q: tuple, g: tuple) -> tuple[dict, ReidScore]:
    """mAP and CMC of query items against gallery items (embeddings, ids, sessions), beside
    random embeddings', and the scores themselves (``metrics.reid_scores``)."""
    score = reid_scores(q[0], q[1], q[2], g[0], g[1], g[2])
    chance = reid_chance(q[1], q[2], g[1], g[2])
    return {
        "map": score.mean_ap,
        "cmc_1": score.cmc[1],
        "cmc_5": score.cmc[5],
        "chance_map": chance.mean_ap,
        "chance_cmc_1": chance.cmc_1,
        "queries": score.queries,
        "gallery_items": int(len(g[0])),
    }, score


def _tracks(items: tuple, bones: np.ndarray) -> tuple[tuple, np.ndarray]:
    """Clip items (embeddings [N, D], ids [N], sessions [N]) and their bone lengths [N, 2, 13]
    averaged per person and session: one item per track, its embedding the mean of the clips'
    unit embeddings."""
    emb, ids, sessions = items
    unit = emb / np.maximum(np.linalg.norm(emb, axis=1, keepdims=True), 1e-12)
    keys = sorted({(str(s), int(i)) for s, i in zip(sessions, ids, strict=True)})
    rows = [np.flatnonzero((sessions == s) & (ids == i)) for s, i in keys]
    return (
        np.array([unit[r].mean(0) for r in rows]).reshape(len(rows), emb.shape[1]),
        np.array([i for _, i in keys], dtype=int),
        np.array([s for s, _ in keys]),
    ), np.array([bones[r].mean(0) for r in rows]).reshape(len(rows), *bones.shape[1:])


def _track_scores(q, g, q_bones, g_bones, bone_head) -> dict:
    """Re-ID of whole tracks (each person's clips of a sequence averaged, as a tracker would
    hand them over), beside random embeddings, and on the tracks' bone lengths."""
    (qt, qb), (gt, gb) = _tracks(q, q_bones), _tracks(g, g_bones)
    return _ranking(qt, gt)[0] | _bone_matching(qt, gt, qb, gb, bone_head is not None)


def _bone_matching(q, g, q_bones, g_bones, estimated: bool) -> dict:
    """Re-ID on bone lengths [cm] (items [N, 2 (true, estimated), 13]), Euclidean in units of the
    gallery's spread: on the labels' lengths always (what the bodies' measurements alone separate),
    on the bone head's estimates where the model has one, with their mean absolute error."""

    def score(which: int) -> dict:
        mu, sd = g_bones[:, which].mean(0), g_bones[:, which].std(0) + 1e-9
        qa, ga = (q_bones[:, which] - mu) / sd, (g_bones[:, which] - mu) / sd
        s = reid_scores(qa, q[1], q[2], ga, g[1], g[2], distance="euclidean")
        return {"cmc_1": s.cmc[1], "cmc_5": s.cmc[5], "map": s.mean_ap}

    out = {"true_bones": score(0)}
    both = np.concatenate([q_bones, g_bones])
    out["bone_spread_cm"] = float(both[:, 0].std(0).mean())  # across people, mean over bones
    if estimated:
        out["bones"] = score(1)
        out["bone_error_cm"] = float(np.abs(both[:, 1] - both[:, 0]).mean())
    return out
