"""Downstream tasks beyond pose (TGUL sections 6-7): temporal action detection and re-identification,
each a sub-network on the encoder's per-frame ROI features, trained in the fixed-feature or
fine-tune setting from random init or any pretraining checkpoint, and evaluated with the metrics
of ``rfworld.learning.metrics``.

- ``action``: per frame and person, a residual block per view on the person's ROI, pooling, then
  two temporal convolutions give class scores; trained with cross-entropy on every person's
  labelled, boxed frames. Evaluation runs over whole sequences (clips tiled, overlaps averaged),
  per person, turns per-frame probabilities into scored segments (runs of the top class, within
  the frames where the person is present) and reports mAP at temporal IoU 0.1 and 0.5 against all
  people's ground-truth segments (a detection can only match its own person's segments), beside
  the mAP of a detector that sees no input (``floors.prior_action_map``).
- ``reid``: per frame as above, averaged over the clip's boxed frames, a linear embedding; trained
  as classification over the ``reid_train`` identities. Evaluation embeds every person of every clip
  of the ``reid_query`` and ``reid_gallery`` sequences (one item per clip and person present, its
  sequence as session) and reports mAP, CMC-1 and CMC-5 (cosine distance), beside random
  embeddings' (``floors.reid_chance``).

Boxes are the ground truth or the tracker's, matched to the people (``rfworld.datasets.reader``).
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
from rfworld.datasets.schema import MANIFEST_NAME, manifest_grids, read_manifest, read_split
from rfworld.datasets.sequence import file_sha256
from rfworld.errors import InputError
from rfworld.learning.checkpoint import load_checkpoint
from rfworld.learning.encoder_init import init_record, load_init, prepare_encoder
from rfworld.learning.features import FeatureCache, frozen_features
from rfworld.learning.floors import prior_action_map, reid_chance
from rfworld.learning.inputs import TASK_PEOPLE, Normalizer, all_boxes, boxed, has_box
from rfworld.learning.loading import _dataset
from rfworld.learning.metrics import Segment, detection_map, frames_to_segments, reid_scores
from rfworld.learning.model import (
    FEATURE_STRIDE,
    VIEWS,
    ModelConfig,
    RadarEncoder,
    ResBlock2d,
    crop_rois,
    per_person,
    roi_boxes,
)
from rfworld.learning.pose import evaluate_pose
from rfworld.learning.train import SETTINGS, TrainConfig, _device, _fit

ACTION_THRESHOLDS = (0.1, 0.5)
REID_DIM = 128


class _FrameFeatures(nn.Module):
    """Per-frame ROI features of both views (``ModelConfig.roi_window_m``: at the boxes or in a
    fixed window around them), pooled to ``task_pool`` x ``task_pool`` bins per view and
    flattened: [B, T, F] with F = ``size(cfg, C)``."""

    def __init__(self, cfg: ModelConfig, channels: int, grids: dict | None = None):
        super().__init__()
        self.cfg, self.grids = cfg, grids
        self.blocks = nn.ModuleDict({v: ResBlock2d(channels) for v in VIEWS})
        self.pool = nn.AdaptiveAvgPool2d(cfg.task_pool)
        roi_boxes({}, grids, cfg.roi_window_m)  # a window without grids fails here, not later

    @staticmethod
    def size(cfg: ModelConfig, channels: int) -> int:
        return 2 * channels * cfg.task_pool**2

    def forward(
        self, feats: dict[str, torch.Tensor], boxes: dict[str, torch.Tensor]
    ) -> torch.Tensor:
        b, t = boxes["horizontal"].shape[:2]
        at = roi_boxes(boxes, self.grids, self.cfg.roi_window_m)
        parts = []
        for v in VIEWS:
            rois = crop_rois(feats[v], at[v], self.cfg.roi_size, 1.0 / FEATURE_STRIDE)
            parts.append(self.pool(self.blocks[v](rois.flatten(0, 1))).view(b, t, -1))
        return torch.cat(parts, -1)


class ActionModel(nn.Module):
    """Encoder + per-frame ROI features + temporal convolutions -> class logits [B, T, classes]
    for boxes {view: [B, T, 4]}, or [B, T, P, classes] for P people (one encoder pass);
    ``grids`` (the views' ``GridSpec``) are needed for a fixed ROI window."""

    def __init__(self, cfg: ModelConfig, num_classes: int, grids: dict | None = None):
        super().__init__()
        self.encoder = RadarEncoder(cfg)
        c = self.encoder.out_channels
        self.frames = _FrameFeatures(cfg, c, grids)
        f = _FrameFeatures.size(cfg, c)
        self.temporal = nn.Sequential(
            nn.Conv1d(f, 2 * c, 5, padding=2),
            nn.ReLU(inplace=True),
            nn.Conv1d(2 * c, num_classes, 1),
        )

    def forward(self, x, boxes, feats=None):
        feats = self.encoder(x) if feats is None else feats

        def one(box):
            f = self.frames(feats, box)  # [B, T, F]
            return self.temporal(f.transpose(1, 2)).transpose(1, 2)

        return one(boxes) if boxes["horizontal"].dim() == 3 else per_person(boxes, one)


class ReidModel(nn.Module):
    """Encoder + ROI features averaged over the clip's boxed frames (all frames if none) ->
    embedding [B, D] for boxes {view: [B, T, 4]}, or [B, P, D] for P people; a classifier for
    training. ``grids`` (the views' ``GridSpec``) are needed for a fixed ROI window."""

    def __init__(self, cfg: ModelConfig, num_identities: int, grids: dict | None = None):
        super().__init__()
        self.encoder = RadarEncoder(cfg)
        c = self.encoder.out_channels
        self.frames = _FrameFeatures(cfg, c, grids)
        self.embed = nn.Linear(_FrameFeatures.size(cfg, c), REID_DIM)
        self.classify = nn.Linear(REID_DIM, max(1, num_identities))

    def forward(self, x, boxes, feats=None):
        feats = self.encoder(x) if feats is None else feats

        def one(box):
            f = self.frames(feats, box)  # [B, T, F]
            w = has_box(box).float()
            w = torch.where(w.sum(1, keepdim=True) > 0, w, torch.ones_like(w))
            return self.embed((f * w[..., None]).sum(1) / w.sum(1)[:, None])

        return one(boxes) if boxes["horizontal"].dim() == 3 else per_person(boxes, one)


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
    """Trains ``action`` or ``reid`` (``pose`` lives in ``rfworld.learning.pose``).

    Raises:
      InputError: unknown task or setting, bad init checkpoint, config, corpus or run directory.
    """
    if setting not in SETTINGS:
        raise InputError(f"--setting: unknown {setting!r}; choose one of: {', '.join(SETTINGS)}")
    init_state, cfg = load_init(init, cfg)
    manifest = read_manifest(data_dir)
    within = None
    cache = FeatureCache() if setting == "fixed" else None
    if task == "action":
        classes = len(manifest["action_classes"])

        def build(grids, samples):
            return prepare_encoder(
                ActionModel(cfg.model_config(), classes, grids), init_state, setting
            )

        def step_loss(model, x, batch, dev, gen):
            feats = frozen_features(cache, model, x, batch)
            logits = model(x, all_boxes(batch, dev), feats)  # [B, T, P, classes]
            labels = torch.where(boxed(batch), batch["actions"], -1).to(dev)
            if not (labels >= 0).any():
                return {"loss": logits.float().sum() * 0.0}
            return {
                "loss": F.cross_entropy(
                    logits.flatten(0, 2).float(), labels.flatten(), ignore_index=-1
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
                ReidModel(cfg.model_config(), len(train_ids), grids), init_state, setting
            )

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
            return {"loss": F.cross_entropy(model.classify(emb[keep.to(dev)]).float(), target)}

        extra = {"identities": train_ids}
    else:
        raise InputError(f"--task: unknown {task!r}; choose one of: pose, action, reid")
    extra = {
        **extra,
        "task": task,
        "setting": setting,
        **init_record(init, init_state),
    }
    return _fit(
        task, task, data_dir, out_dir, cfg, device, resume, progress,
        build=build, step_loss=step_loss, trainable=lambda m: m.parameters(), extra_state=extra,
        within=within,
        normalizer=init_state["normalizer"] if init_state is not None else None,
        max_people=TASK_PEOPLE,
        run_stats=lambda: {"feature_cache": cache.stats() if cache is not None else None},
        feature_cache=cache,
    )  # fmt: skip


def _restore(checkpoint, data_dir, device):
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
    model = ActionModel(
        ModelConfig(**state["model_config"]), state["num_classes"], manifest_grids(manifest)
    ).to(dev)
    model.load_state_dict(state["model"])
    model.eval()
    norm = Normalizer(**state["normalizer"])
    ds = _dataset(data_dir, split, cfg, max(1, cfg.clip_len // 2), max_people=TASK_PEOPLE)
    entries = {e["id"]: e for e in manifest["sequences"]}
    shape = {s: (entries[s]["frames"], TASK_PEOPLE) for s in ds.sequence_ids}
    sums = {s: np.zeros((*shape[s], state["num_classes"])) for s in ds.sequence_ids}
    counts = {s: np.zeros(shape[s]) for s in ds.sequence_ids}
    present = {s: np.zeros(shape[s], bool) for s in ds.sequence_ids}
    with torch.no_grad():
        for batch in DataLoader(ds, batch_size=batch_size):
            probs = torch.softmax(model(norm(batch, dev), all_boxes(batch, dev)).float(), -1)
            for row, here, seq, start in zip(
                probs.cpu().numpy(),
                batch["present"].numpy(),
                batch["sequence"],
                batch["start"],
                strict=True,
            ):
                sid = ds.sequence_ids[int(seq)]
                sl = slice(int(start), int(start) + cfg.clip_len)
                sums[sid][sl] += row
                counts[sid][sl] += 1
                present[sid][sl] |= here
    detections: list[Segment] = []
    truth: list[Segment] = []
    spans: list[tuple[str, int, int]] = []  # every scored person-track, for the prior baseline
    for sid in ds.sequence_ids:
        scored = (counts[sid] > 0) & present[sid]  # [frames, people]
        with h5py.File(Path(data_dir) / entries[sid]["file"], "r") as f:
            labelled = f["labels/actions"][()].reshape(-1, 4)
        for person in range(TASK_PEOPLE):
            video = f"{sid}#{person}"  # a detection matches its own person's segments only
            frames = np.flatnonzero(scored[:, person])
            for run in np.split(frames, np.flatnonzero(np.diff(frames) > 1) + 1):
                if len(run) == 0:
                    continue
                first, last = int(run[0]), int(run[-1]) + 1
                spans.append((video, first, last))
                mean = sums[sid][first:last, person] / counts[sid][first:last, person][:, None]
                detections += [
                    dataclasses.replace(d, start=d.start + first, end=d.end + first)
                    for d in frames_to_segments(video, mean)
                ]
            for who, cls, a, b in labelled:
                if who != person:
                    continue
                inside = frames[(frames >= a) & (frames < b)]
                if len(inside):  # the labelled part that was scored
                    truth.append(Segment(video, int(cls), int(inside[0]), int(inside[-1]) + 1))
    result = {"task": "action", "split": split}
    frames, segments = _class_counts(
        data_dir, read_split(data_dir, cfg.split), state["num_classes"]
    )
    prior = prior_action_map(frames, segments, spans, truth, ACTION_THRESHOLDS)
    for thr in ACTION_THRESHOLDS:
        m, aps = detection_map(detections, truth, state["num_classes"], thr)
        result[f"map_at_{thr:g}"] = m
        result[f"prior_map_at_{thr:g}"] = prior[thr]
        result[f"ap_per_class_at_{thr:g}"] = {
            c: a for c, a in zip(manifest["action_classes"], aps, strict=True) if not np.isnan(a)
        }
    result["detections"] = len(detections)
    result["ground_truth_segments"] = len(truth)
    return result


def _class_counts(data_dir, sequence_ids: list[str], num_classes: int):
    """[C] labelled frames and [C] segments per class of the first ``TASK_PEOPLE`` people of the
    sequences (labels only)."""
    entries = {e["id"]: e for e in read_manifest(data_dir)["sequences"]}
    frames, segments = np.zeros(num_classes), np.zeros(num_classes)
    for sid in sequence_ids:
        with h5py.File(Path(data_dir) / entries[sid]["file"], "r") as f:
            labelled = f["labels/actions"][()].reshape(-1, 4)
        for who, cls, a, b in labelled:
            if who < TASK_PEOPLE:
                frames[cls] += b - a
                segments[cls] += 1
    return frames, segments


def evaluate_reid(checkpoint, data_dir, device="cpu", batch_size=8) -> dict:
    """Re-ID mAP, CMC-1 and CMC-5 on the saved query / gallery split."""
    state, dev, cfg, manifest = _restore(checkpoint, data_dir, device)
    if state.get("kind") != "reid":
        raise InputError(f"--checkpoint {checkpoint}: not a re-ID checkpoint (train --task reid)")
    model = ReidModel(
        ModelConfig(**state["model_config"]), len(state["identities"]), manifest_grids(manifest)
    ).to(dev)
    model.load_state_dict(state["model"])
    model.eval()
    norm = Normalizer(**state["normalizer"])
    feats = {}
    for part in ("reid_query", "reid_gallery"):
        ds: RadarClipDataset = _dataset(data_dir, part, cfg, cfg.clip_len, max_people=TASK_PEOPLE)
        rows, ids, sessions = [], [], []
        with torch.no_grad():
            for batch in DataLoader(ds, batch_size=batch_size):
                emb = model(norm(batch, dev), all_boxes(batch, dev)).float().cpu().numpy()
                here = batch["present"].any(1).numpy() & (batch["person_ids"].numpy() >= 0)
                for b, k in zip(*np.nonzero(here), strict=True):  # every person in the clip
                    rows.append(emb[b, k])
                    ids.append(int(batch["person_ids"][b, k]))
                    sessions.append(ds.sequence_ids[int(batch["sequence"][b])])
        feats[part] = (np.array(rows), np.array(ids), np.array(sessions))
    q, g = feats["reid_query"], feats["reid_gallery"]
    score = reid_scores(q[0], q[1], q[2], g[0], g[1], g[2])
    chance = reid_chance(q[1], q[2], g[1], g[2])
    return {
        "task": "reid",
        "split": "reid_query/reid_gallery",
        "map": score.mean_ap,
        "cmc_1": score.cmc[1],
        "cmc_5": score.cmc[5],
        "chance_map": chance.mean_ap,
        "chance_cmc_1": chance.cmc_1,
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
        "checkpoint_sha256": file_sha256(checkpoint),
        "manifest_sha256": file_sha256(Path(data_dir) / MANIFEST_NAME),
        "init_method": state.get(
            "init_method", "random" if state.get("init") in (None, "random") else "unknown"
        ),
        "init": state.get("init"),
        "init_sha256": state.get("init_sha256"),
        "setting": state.get("setting"),
        "train_split": config.get("split", "train"),
    }
