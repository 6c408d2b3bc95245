"""Temporal action detection: per frame and person, a residual block per view on the person's
ROI, pooling, then temporal convolutions (``ModelConfig.action_head``: two, or the dilated
stack) give class scores; trained with cross-entropy on every person's labelled, boxed frames.
Evaluation runs over whole sequences (clips tiled, overlaps averaged), per person, turns per-frame
probabilities into scored segments (runs of the top class, within the frames where the person is
present) and reports mAP at temporal IoU 0.1 and 0.5 against all people's ground-truth segments
(a detection can only match its own person's segments), beside the mAP of a detector that sees
no input (``floors.prior_action_map``)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import h5py
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rfworld.datasets.schema import manifest_grids, read_manifest, read_split
from rfworld.errors import InputError
from rfworld.learning.encoder_init import prepare_encoder
from rfworld.learning.features import frozen_features
from rfworld.learning.floors import prior_action_map
from rfworld.learning.inputs import TASK_PEOPLE, Normalizer, all_boxes, boxed
from rfworld.learning.loading import _dataset, in_order
from rfworld.learning.metrics import Segment, detection_map, frames_to_segments
from rfworld.learning.model import ACTION_HEADS, DilatedDecoder, ModelConfig, RadarEncoder
from rfworld.learning.tasks.common import (
    FrameFeatures,
    per_person_frames,
    restore,
    window_side_px,
)

ACTION_THRESHOLDS = (0.1, 0.5)


class ActionModel(nn.Module):
    """Encoder + per-frame ROI features + temporal convolutions -> class logits [B, T, classes]
    for boxes {view: [B, T, 4]}, or [B, T, P, classes] for P people (one encoder pass);
    ``grids`` (the views' ``GridSpec``) are needed for a fixed ROI window and for window crops
    (``ModelConfig.encoder_input``)."""

    def __init__(self, cfg: ModelConfig, num_classes: int, grids: dict | None = None):
        super().__init__()
        self.window_px = window_side_px(cfg, grids)
        self.encoder = RadarEncoder(cfg)
        c = self.encoder.out_channels
        self.frames = FrameFeatures(cfg, c, grids)
        f = FrameFeatures.size(cfg, c)
        if cfg.action_head not in ACTION_HEADS:
            raise ValueError(
                f"action_head: unknown {cfg.action_head!r}; choose one of: {', '.join(ACTION_HEADS)}"
            )
        if cfg.action_head == "temporal":
            self.temporal = DilatedDecoder(f, num_classes)
        else:
            self.temporal = nn.Sequential(
                nn.Conv1d(f, 2 * c, 5, padding=2),
                nn.ReLU(inplace=True),
                nn.Conv1d(2 * c, num_classes, 1),
            )
        self.num_classes = num_classes

    def forward(self, x, boxes, feats=None):
        t = boxes["horizontal"].shape[1]
        tail = (t, self.num_classes)

        def head(f, box):  # f [N, T, F]
            return self.temporal(f.transpose(1, 2)).transpose(1, 2)

        out = per_person_frames(self, x, boxes, feats, head, tail)
        return out if boxes["horizontal"].dim() == 3 else out.transpose(1, 2)


def action_hooks(manifest: dict, cfg, init_state, setting: str, cache) -> tuple:
    """(build, step_loss, extra state) of the action task: cross-entropy on every person's
    labelled, boxed frames."""
    classes = len(manifest["action_classes"])

    def build(grids, samples):
        return prepare_encoder(ActionModel(cfg.model_config(), classes, grids), init_state, setting)

    def step_loss(model, x, batch, dev, gen):
        feats = frozen_features(cache, model, x, batch)
        logits = model(x, all_boxes(batch, dev), feats)  # [B, T, P, classes]
        labels = torch.where(boxed(batch), batch["actions"], -1).to(dev)
        if not (labels >= 0).any():
            return {"loss": logits.float().sum() * 0.0}
        return {
            "loss": F.cross_entropy(logits.flatten(0, 2).float(), labels.flatten(), ignore_index=-1)
        }

    extra = {"num_classes": classes}
    return build, step_loss, extra


def evaluate_action(
    checkpoint, data_dir, split="test", device="cpu", batch_size=8, num_workers=0
) -> dict:
    """Action detection mAP at temporal IoU 0.1 and 0.5 on a split (whole sequences), read by
    ``num_workers`` processes (the figures do not depend on it)."""
    state, dev, cfg, manifest = restore(checkpoint, data_dir, device)
    if state.get("kind") != "action":
        raise InputError(
            f"checkpoint {checkpoint}: not an action checkpoint (its task: {state.get('kind')})",
            ("checkpoint",),
        )
    model = ActionModel(
        ModelConfig.from_dict(state["model_config"]), state["num_classes"], manifest_grids(manifest)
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
        for batch in in_order(ds, batch_size, num_workers, pin=dev.type == "cuda"):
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
