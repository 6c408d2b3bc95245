"""Downstream tasks beyond pose (TGUL sections 6-7): temporal action detection and re-identification,
each a sub-network on the encoder's per-frame ROI features, trained in the fixed-feature or
fine-tune setting from random init or any pretraining checkpoint, and evaluated with the metrics
of ``rfworld.learning.metrics``.

- ``action``: per frame, a residual block per view, pooling, then two temporal convolutions give
  class scores; trained with cross-entropy on the primary person's labelled frames. Evaluation runs
  over whole sequences (clips tiled, overlaps averaged), turns per-frame probabilities into scored
  segments (runs of the top class) and reports mAP at temporal IoU 0.1 and 0.5 against the
  primary person's ground-truth segments.
- ``reid``: per frame as above, averaged over the clip, a linear embedding; trained as
  classification over the ``reid_train`` identities. Evaluation embeds every clip of the
  ``reid_query`` and ``reid_gallery`` sequences (one item per clip, the primary person, its
  sequence as session) and reports mAP, CMC-1 and CMC-5 (cosine distance).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import h5py
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.utils.data import DataLoader

from rfworld.datasets.reader import RadarClipDataset
from rfworld.datasets.schema import MANIFEST_NAME, read_manifest, read_split
from rfworld.errors import InputError
from rfworld.learning.checkpoint import load_checkpoint
from rfworld.learning.inputs import Normalizer, person_boxes
from rfworld.learning.metrics import Segment, detection_map, frames_to_segments, reid_scores
from rfworld.learning.model import (
    FEATURE_STRIDE,
    VIEWS,
    ModelConfig,
    RadarEncoder,
    ResBlock2d,
    crop_rois,
)

ACTION_THRESHOLDS = (0.1, 0.5)
REID_DIM = 128


class _FrameFeatures(nn.Module):
    """Per-frame ROI features of both views pooled to one vector: [B, T, 2 C]."""

    def __init__(self, cfg: ModelConfig, channels: int):
        super().__init__()
        self.cfg = cfg
        self.blocks = nn.ModuleDict({v: ResBlock2d(channels) for v in VIEWS})

    def forward(
        self, feats: dict[str, torch.Tensor], boxes: dict[str, torch.Tensor]
    ) -> torch.Tensor:
        b, t = boxes["horizontal"].shape[:2]
        parts = []
        for v in VIEWS:
            rois = crop_rois(feats[v], boxes[v], self.cfg.roi_size, 1.0 / FEATURE_STRIDE)
            parts.append(self.blocks[v](rois.flatten(0, 1)).mean(dim=(2, 3)).view(b, t, -1))
        return torch.cat(parts, -1)


class ActionModel(nn.Module):
    """Encoder + per-frame ROI features + temporal convolutions -> class logits [B, T, classes]."""

    def __init__(self, cfg: ModelConfig, num_classes: int):
        super().__init__()
        self.encoder = RadarEncoder(cfg)
        c = self.encoder.out_channels
        self.frames = _FrameFeatures(cfg, c)
        self.temporal = nn.Sequential(
            nn.Conv1d(2 * c, 2 * c, 5, padding=2),
            nn.ReLU(inplace=True),
            nn.Conv1d(2 * c, num_classes, 1),
        )

    def forward(self, x, boxes):
        f = self.frames(self.encoder(x), boxes)  # [B, T, 2C]
        return self.temporal(f.transpose(1, 2)).transpose(1, 2)


class ReidModel(nn.Module):
    """Encoder + clip-averaged ROI features -> embedding [B, D]; a classifier for training."""

    def __init__(self, cfg: ModelConfig, num_identities: int):
        super().__init__()
        self.encoder = RadarEncoder(cfg)
        c = self.encoder.out_channels
        self.frames = _FrameFeatures(cfg, c)
        self.embed = nn.Linear(2 * c, REID_DIM)
        self.classify = nn.Linear(REID_DIM, max(1, num_identities))

    def forward(self, x, boxes):
        return self.embed(self.frames(self.encoder(x), boxes).mean(1))


def load_init(init: str | None, cfg):
    """The pretraining checkpoint ``init`` (None: random init) and ``cfg`` with its width.

    Raises:
      InputError: not a pretraining checkpoint.
    """
    state = load_checkpoint(init) if init else None
    if state is not None and state.get("kind") != "pretrain":
        raise InputError(f"--init {init}: not a pretraining checkpoint")
    if state is not None and state["model_config"]["width"] != cfg.width:
        cfg = dataclasses.replace(cfg, width=int(state["model_config"]["width"]))
    return state, cfg


def prepare_encoder(model: nn.Module, init_state, setting: str) -> nn.Module:
    """Loads the pretrained encoder into ``model`` (if any) and freezes it for ``fixed``."""
    if init_state is not None:
        enc = {
            k[len("encoder.") :]: v
            for k, v in init_state["model"].items()
            if k.startswith("encoder.")
        }
        model.encoder.load_state_dict(enc)
    if setting == "fixed":
        for p in model.encoder.parameters():
            p.requires_grad_(False)
    return model


def train_task(
    task: str,
    data_dir: str | Path,
    out_dir: str | Path,
    cfg,
    init: str | None = None,
    setting: str = "fixed",
    device: str = "cpu",
    resume: bool = False,
    progress: bool = True,
) -> dict | None:
    """Trains ``action`` or ``reid`` (``pose`` lives in ``rfworld.learning.train``).

    Raises:
      InputError: unknown task or setting, bad init checkpoint, config, corpus or run directory.
    """
    from rfworld.learning.train import SETTINGS, _file_sha256, _fit

    if setting not in SETTINGS:
        raise InputError(f"--setting: unknown {setting!r}; choose one of: {', '.join(SETTINGS)}")
    init_state, cfg = load_init(init, cfg)
    manifest = read_manifest(data_dir)
    within = None
    if task == "action":
        classes = len(manifest["action_classes"])

        def build(grids, samples):
            return prepare_encoder(ActionModel(cfg.model_config(), classes), init_state, setting)

        def step_loss(model, x, batch, dev, gen):
            if setting == "fixed":
                model.encoder.eval()
            logits = model(x, person_boxes(batch, dev))
            labels = batch["actions"][:, :, 0].to(dev)
            return {
                "loss": F.cross_entropy(
                    logits.flatten(0, 1).float(), labels.flatten(), ignore_index=-1
                )
            }

        extra = {"num_classes": classes}
    elif task == "reid":
        within = read_split(data_dir, "reid_train")
        entries = {e["id"]: e for e in manifest["sequences"]}
        train_ids = sorted({entries[s]["subjects"][0] for s in within})
        index = {pid: k for k, pid in enumerate(train_ids)}

        def build(grids, samples):
            return prepare_encoder(
                ReidModel(cfg.model_config(), len(train_ids)), init_state, setting
            )

        def step_loss(model, x, batch, dev, gen):
            if setting == "fixed":
                model.encoder.eval()
            emb = model(x, person_boxes(batch, dev))
            target = torch.tensor([index[int(p)] for p in batch["person_ids"][:, 0]], device=dev)
            return {"loss": F.cross_entropy(model.classify(emb).float(), target)}

        extra = {"identities": train_ids}
    else:
        raise InputError(f"--task: unknown {task!r}; choose one of: pose, action, reid")
    extra = {
        **extra,
        "task": task,
        "setting": setting,
        "init": str(init) if init else "random",
        "init_method": init_state["name"] if init_state is not None else "random",
        "init_sha256": _file_sha256(Path(init)) if init else None,
    }
    return _fit(
        task, task, data_dir, out_dir, cfg, device, resume, progress,
        build=build, step_loss=step_loss, trainable=lambda m: m.parameters(), extra_state=extra,
        within=within,
        normalizer=init_state["normalizer"] if init_state is not None else None,
    )  # fmt: skip


def _restore(checkpoint, data_dir, device):
    from rfworld.learning.train import TrainConfig, _device

    state = load_checkpoint(checkpoint)
    dev = _device(device)
    known = {f.name for f in dataclasses.fields(TrainConfig)}
    cfg = TrainConfig(**{k: v for k, v in state["config"].items() if k in known})
    manifest = read_manifest(data_dir)
    return state, dev, cfg, manifest


def evaluate_action(checkpoint, data_dir, split="test", device="cpu", batch_size=8) -> dict:
    """Action detection mAP at temporal IoU 0.1 and 0.5 on a split (whole sequences)."""
    state, dev, cfg, manifest = _restore(checkpoint, data_dir, device)
    if state.get("kind") != "action":
        raise InputError(
            f"--checkpoint {checkpoint}: not an action checkpoint (train --task action)"
        )
    model = ActionModel(ModelConfig(**state["model_config"]), state["num_classes"]).to(dev)
    model.load_state_dict(state["model"])
    model.eval()
    norm = Normalizer(**state["normalizer"])
    from rfworld.learning.train import _dataset

    ds = _dataset(data_dir, split, cfg, max(1, cfg.clip_len // 2))
    entries = {e["id"]: e for e in manifest["sequences"]}
    sums = {s: np.zeros((entries[s]["frames"], state["num_classes"])) for s in ds.sequence_ids}
    counts = {s: np.zeros(entries[s]["frames"]) for s in ds.sequence_ids}
    truth: list[Segment] = []
    with torch.no_grad():
        for batch in DataLoader(ds, batch_size=batch_size):
            probs = torch.softmax(model(norm(batch, dev), person_boxes(batch, dev)).float(), -1)
            for row, seq, start in zip(
                probs.cpu().numpy(), batch["sequence"], batch["start"], strict=True
            ):
                sid = ds.sequence_ids[int(seq)]
                sl = slice(int(start), int(start) + cfg.clip_len)
                sums[sid][sl] += row
                counts[sid][sl] += 1
    detections: list[Segment] = []
    for sid in ds.sequence_ids:
        covered = counts[sid] > 0
        scores = sums[sid][covered] / counts[sid][covered][:, None]
        first = int(np.flatnonzero(covered)[0])
        detections += [
            dataclasses.replace(d, start=d.start + first, end=d.end + first)
            for d in frames_to_segments(sid, scores)
        ]
        last = first + int(covered.sum())
        with h5py.File(Path(data_dir) / entries[sid]["file"], "r") as f:
            for person, cls, a, b in f["labels/actions"][()].reshape(-1, 4):
                lo, hi = max(int(a), first), min(int(b), last)
                if person == 0 and lo < hi:
                    truth.append(Segment(sid, int(cls), lo, hi))
    result = {"task": "action", "split": split}
    for thr in ACTION_THRESHOLDS:
        m, aps = detection_map(detections, truth, state["num_classes"], thr)
        result[f"map_at_{thr:g}"] = m
        result[f"ap_per_class_at_{thr:g}"] = {
            c: a for c, a in zip(manifest["action_classes"], aps, strict=True) if not np.isnan(a)
        }
    result["detections"] = len(detections)
    result["ground_truth_segments"] = len(truth)
    return result


def evaluate_reid(checkpoint, data_dir, device="cpu", batch_size=8) -> dict:
    """Re-ID mAP, CMC-1 and CMC-5 on the saved query / gallery split."""
    from rfworld.learning.train import _dataset

    state, dev, cfg, manifest = _restore(checkpoint, data_dir, device)
    if state.get("kind") != "reid":
        raise InputError(f"--checkpoint {checkpoint}: not a re-ID checkpoint (train --task reid)")
    model = ReidModel(ModelConfig(**state["model_config"]), len(state["identities"])).to(dev)
    model.load_state_dict(state["model"])
    model.eval()
    norm = Normalizer(**state["normalizer"])
    feats = {}
    for part in ("reid_query", "reid_gallery"):
        ds: RadarClipDataset = _dataset(data_dir, part, cfg, cfg.clip_len)
        rows, ids, sessions = [], [], []
        with torch.no_grad():
            for batch in DataLoader(ds, batch_size=batch_size):
                rows += list(
                    model(norm(batch, dev), person_boxes(batch, dev)).float().cpu().numpy()
                )
                ids += [int(p) for p in batch["person_ids"][:, 0]]
                sessions += [ds.sequence_ids[int(k)] for k in batch["sequence"]]
        feats[part] = (np.array(rows), np.array(ids), np.array(sessions))
    q, g = feats["reid_query"], feats["reid_gallery"]
    score = reid_scores(q[0], q[1], q[2], g[0], g[1], g[2])
    return {
        "task": "reid",
        "split": "reid_query/reid_gallery",
        "map": score.mean_ap,
        "cmc_1": score.cmc[1],
        "cmc_5": score.cmc[5],
        "queries": score.queries,
        "queries_skipped": score.skipped,
        "gallery_items": int(len(g[0])),
    }


def evaluate_task(task, checkpoint, data_dir, split="test", device="cpu") -> dict:
    """Evaluates a task checkpoint; the result names the metric values, the training config and
    its hash, the checkpoint's hash and the corpus manifest's hash.

    Raises:
      InputError: unknown task, or a checkpoint of another task.
    """
    from rfworld.learning.train import _file_sha256, evaluate_pose

    if task == "pose":
        values = evaluate_pose(checkpoint, data_dir, split, device)
    elif task == "action":
        values = evaluate_action(checkpoint, data_dir, split, device)
    elif task == "reid":
        values = evaluate_reid(checkpoint, data_dir, device)
    else:
        raise InputError(f"--task: unknown {task!r}; choose one of: pose, action, reid")
    state = load_checkpoint(checkpoint)
    config = state["config"]
    return {
        "kind": "evaluation",
        "task": task,
        "metrics": values,
        "config": config,
        "config_sha256": hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest(),
        "checkpoint": str(checkpoint),
        "checkpoint_sha256": _file_sha256(Path(checkpoint)),
        "manifest_sha256": _file_sha256(Path(data_dir) / MANIFEST_NAME),
        "init_method": state.get(
            "init_method", "random" if state.get("init") in (None, "random") else "unknown"
        ),
        "setting": state.get("setting"),
        "train_split": config.get("split", "train"),
    }
