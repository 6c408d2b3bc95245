"""The pose task (``train --task pose``, ``evaluate --task pose``): the model (encoder, per-frame
ROI Align at each person's boxes, a pose head), its loss, its training with per-epoch validation
and its evaluation beside the trivial floors."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import torch
from torch import nn

from rfworld.datasets.reader import person_keypoints
from rfworld.datasets.schema import (
    KEYPOINT_NAMES,
    VIEWS,
    GridSpec,
    manifest_grids,
    read_manifest,
    read_split,
)
from rfworld.datasets.sequence import file_sha256
from rfworld.errors import InputError
from rfworld.learning.augment import mirror_clips, mirror_keypoints
from rfworld.learning.checkpoint import load_checkpoint
from rfworld.learning.encoder_init import init_record, load_init, prepare_encoder
from rfworld.learning.features import FeatureCache, frozen_features
from rfworld.learning.floors import (
    axis_known_pose_error_mm,
    heading_agreement,
    heading_pose_error_mm,
    heading_rad,
    track_heading_rad,
)
from rfworld.learning.inputs import (
    TASK_PEOPLE,
    Normalizer,
    all_boxes,
    box_anchor_m,
    boxed,
    has_box,
)
from rfworld.learning.loading import _dataset, in_order
from rfworld.learning.metrics import ROOT_JOINTS, PoseError, mean_pose_error_mm, pose_error
from rfworld.learning.model import (
    FEATURE_STRIDE,
    ModelConfig,
    RadarEncoder,
    box_track,
    crop_rois,
    encode_windows,
    pack_people,
    per_person,
    pose_head,
    roi_boxes,
)
from rfworld.learning.tasks.common import window_side_px
from rfworld.learning.train import SETTINGS, RunHooks, TrainConfig, _device, _fit


class PoseModel(nn.Module):
    """Encoder + per-frame ROI Align at the person's boxes + pose head; keypoints [m] radar frame.

    With ``ModelConfig.encoder_input`` ``window`` the encoder reads each person's window crops
    instead of the whole maps (the people of a batch packed into one pass), and the head reads
    all of its features.

    Raises:
      ValueError: an unknown encoder input, or a window input without a window or with the
        heatmap head (which reads the whole maps).
    """

    def __init__(self, cfg: ModelConfig, grids: dict[str, GridSpec]):
        super().__init__()
        self.cfg = cfg
        self.grids = grids
        self.window_px = window_side_px(cfg, grids)
        if self.window_px and cfg.pose_head == "heatmap":
            raise ValueError("encoder_input window: not with the heatmap head")
        self.encoder = RadarEncoder(cfg)
        self.head = pose_head(cfg, self.encoder.out_channels, grids)

    def forward(
        self, x: dict[str, torch.Tensor], boxes: dict[str, torch.Tensor], feats: dict | None = None
    ) -> torch.Tensor:
        """x {view: [B, T, H, W]}, boxes {view: [B, T, 4]} -> [B, T, 14, 3] keypoints [m], or
        boxes {view: [B, T, P, 4]} (P people, one encoder pass) -> [B, T, P, 14, 3]. ``feats``:
        the encoder's output for x when already known (a frozen encoder's, cached)."""
        if self.window_px:
            return self._window_keypoints(x, boxes)
        feats = self.encoder(x) if feats is None else feats
        if self.cfg.pose_head == "heatmap":
            return self._heatmap_keypoints(x, feats, boxes)

        def one(box):
            at = roi_boxes(box, self.grids, self.cfg.roi_window_m)
            rois = {
                v: crop_rois(feats[v], at[v], self.cfg.roi_size, 1.0 / FEATURE_STRIDE)
                for v in VIEWS
            }
            return self._decode(x, box, at, rois)

        return one(boxes) if boxes["horizontal"].dim() == 3 else per_person(boxes, one)

    def _decode(self, x, box, at, rois) -> torch.Tensor:
        """[B, T, 14, 3] keypoints [m] of one person from their ROI features {view: [B, T, C, r,
        r]}, their boxes {view: [B, T, 4]}, the ROIs ``at`` {view: [B, T, 4]} and the maps x."""
        b, t = box["horizontal"].shape[:2]
        anchor = box_anchor_m(box, self.grids)
        crops = None
        if self.cfg.pose_crop > 0:
            n = self.cfg.pose_crop
            crops = {v: crop_rois(x[v][:, None], at[v], n, 1.0).flatten(0, 1) for v in VIEWS}
        rois = {v: r.flatten(0, 1) for v, r in rois.items()}
        offsets = self.head(rois, box_track(anchor, has_box(box)), crops).view(b, t, -1, 3)
        return anchor[:, :, None, :] + offsets

    def _window_keypoints(self, x, boxes) -> torch.Tensor:
        """``forward`` with the encoder on window crops: the people with a box somewhere in their
        clip are packed into one batch and encoded once; the others' keypoints are 0."""
        single = boxes["horizontal"].dim() == 3
        if single:
            boxes = {v: b[:, :, None] for v, b in boxes.items()}
        t = boxes["horizontal"].shape[1]
        tail = (t, self.head.num_keypoints, 3)
        out = pack_people(x, boxes, self._window_person_keypoints, tail).transpose(1, 2)
        return out[:, :, 0] if single else out

    def _window_person_keypoints(self, maps, box) -> torch.Tensor:
        """[N, T, 14, 3] keypoints [m] of N people from their clips' maps {view: [N, T, H, W]}
        and their boxes {view: [N, T, 4]}, the encoder on their window crops."""
        feats, whole, at = encode_windows(
            self.encoder, maps, box, self.grids, self.cfg.roi_window_m, self.window_px
        )
        rois = {
            v: crop_rois(feats[v], whole[v], self.cfg.roi_size, 1.0 / FEATURE_STRIDE) for v in VIEWS
        }
        return self._decode(maps, box, at, rois)

    def _heatmap_keypoints(self, x, feats, boxes) -> torch.Tensor:
        """The heatmap head's keypoints (``forward``'s shapes): every frame's maps and features
        flattened to [B * T, ...] once, then one head pass per person."""
        b, t = x["horizontal"].shape[:2]
        maps = {v: x[v].reshape(b * t, 1, *x[v].shape[2:]) for v in VIEWS}
        flat = {v: feats[v].transpose(1, 2).flatten(0, 1) for v in VIEWS}

        def one(box):
            return self.head(maps, flat, {v: box[v].reshape(b * t, 4) for v in VIEWS}).view(
                b, t, -1, 3
            )

        return one(boxes) if boxes["horizontal"].dim() == 3 else per_person(boxes, one)


ON_PERSON_M = TrainConfig.box_gate_m
"""[m] a box anchor this close to the true root counts as on the person (evaluation's subset when
the run trained without a gate): the default gate."""


def _within_gate(anchor_m: torch.Tensor, keypoints: torch.Tensor, gate_m: float) -> torch.Tensor:
    """[...] bool: the box anchor [..., 3] [m] lies within ``gate_m`` [m] of the root of the
    keypoints [..., 14, 3] (every frame when ``gate_m`` is 0)."""
    if gate_m <= 0:
        return torch.ones(anchor_m.shape[:-1], dtype=torch.bool, device=anchor_m.device)
    root = keypoints[..., list(ROOT_JOINTS), :].mean(-2)
    return torch.linalg.norm(anchor_m - root, dim=-1) <= gate_m


def mean_keypoint_offset(
    clips: list[dict], grids: dict[str, GridSpec], gate_m: float = 0.0
) -> torch.Tensor:
    """[14, 3] mean offset [m] of the keypoints from their box anchor over boxed person-frames
    (with ``gate_m`` > 0, only those whose anchor lies within that of the root [m])."""
    offsets = []
    for c in clips:
        anchor = box_anchor_m({v: c[f"boxes_{v}"] for v in VIEWS}, grids)  # [T, P, 3]
        keep = boxed({k: c[k][None] for k in ("present", "boxes_horizontal", "boxes_vertical")})[0]
        keep &= _within_gate(anchor, c["keypoints"], gate_m)
        offsets.append((c["keypoints"] - anchor[..., None, :])[keep])
    offsets = torch.cat(offsets) if offsets else torch.zeros(0, 14, 3)
    return offsets.mean(0) if len(offsets) else torch.zeros(14, 3)


def _keypoint_loss(
    pred: torch.Tensor, batch: dict, dev, anchor_m: torch.Tensor | None = None, gate_m: float = 0.0
) -> torch.Tensor:
    """Pose loss [m] over person-frames that are present and boxed; pred and the labels
    [B, T, P, 14, 3]: the root's distance plus the mean root-relative keypoint distance.

    Split so that the body's shape is learned even while its place is uncertain: with the plain
    mean keypoint distance a box that is off by more than the body's size pulls every keypoint the
    same way, and the head learns little beyond the mean pose. With ``gate_m`` > 0, person-frames
    whose box anchor (``anchor_m`` [B, T, P, 3] [m]) is farther than that from the true root are
    left out too.
    """
    true = batch["keypoints"].to(dev)
    roots = list(ROOT_JOINTS)
    pred_root = pred[..., roots, :].mean(-2, keepdim=True)
    true_root = true[..., roots, :].mean(-2, keepdim=True)
    valid = boxed(batch).to(dev)
    if gate_m > 0:
        valid &= _within_gate(anchor_m.to(dev), true, gate_m)
    valid = valid.float()
    place = torch.linalg.norm(pred_root - true_root, dim=-1)[..., 0]
    shape = torch.linalg.norm((pred - pred_root) - (true - true_root), dim=-1).mean(-1)
    return ((place + shape) * valid).sum() / valid.sum().clamp_min(1.0)


def train_pose(
    data_dir: str | Path,
    out_dir: str | Path,
    cfg: TrainConfig,
    init: str | None = None,
    setting: str = "fixed",
    device: str = "cpu",
    resume: bool = False,
    progress: bool = True,
) -> dict:
    """Trains the pose task from random init or a pretraining checkpoint (``init``).

    ``setting="fixed"`` trains only the pose head on a frozen encoder; ``"finetune"`` trains all.

    Raises:
      InputError: bad setting, init checkpoint, config, corpus or run directory.
    """
    if setting not in SETTINGS:
        raise InputError(
            f"setting: unknown {setting!r}; choose one of: {', '.join(SETTINGS)}", ("setting",)
        )
    init_state, cfg = load_init(init, cfg)
    extra: dict = {}

    def build(grids, samples):
        model = PoseModel(cfg.model_config(), grids)
        offset = mean_keypoint_offset(samples, grids, cfg.box_gate_m)
        model.head.init_mean_offset(offset)
        # Kept in the checkpoint: evaluation scores this starting point as a baseline.
        extra["start_offset_m"] = offset.tolist()
        return prepare_encoder(model, init_state, setting)

    # A head that reads the input maps needs them at every step: no feature cache.
    cached = setting == "fixed" and not cfg.model_config().pose_reads_input
    cache = FeatureCache() if cached else None
    val_cache = FeatureCache() if cached else None

    def step_loss(model, x, batch, dev, gen):
        boxes = all_boxes(batch, dev)
        pred = model(x, boxes, frozen_features(cache, model, x, batch))
        anchor = box_anchor_m(boxes, model.grids) if cfg.box_gate_m > 0 else None
        return {"loss": _keypoint_loss(pred, batch, dev, anchor, cfg.box_gate_m)}

    extra |= {
        "task": "pose",
        "setting": setting,
        **init_record(init, init_state),
    }
    return _fit(
        "pose",
        "pose",
        data_dir,
        out_dir,
        cfg,
        device,
        resume,
        progress,
        RunHooks(
            build=build,
            step_loss=step_loss,
            extra_state=extra,
            validate=_pose_validation(data_dir, cfg, val_cache),
            run_stats=lambda: {
                "feature_cache": cache.stats() if cache is not None else None,
                "val_feature_cache": val_cache.stats() if val_cache is not None else None,
            },
            feature_cache=cache,
        ),
        normalizer=init_state["normalizer"] if init_state is not None else None,
        max_people=TASK_PEOPLE,
    )


def mirror_averaged(model, x: dict, batch: dict, pred: torch.Tensor) -> torch.Tensor:
    """The flip test: ``pred`` [B, T, P, 14, 3] [m] (the model's keypoints for maps x and the
    batch's boxes) averaged with the model's keypoints for the mirrored clips
    (``augment.mirror_clips``) mirrored back, as pose estimators average an image and its
    mirror image."""
    flip = torch.ones(len(batch["keypoints"]), dtype=torch.bool)
    xm, bm = mirror_clips(x, batch, flip)
    back = mirror_keypoints(model(xm, all_boxes(bm, pred.device)))
    return (pred + back.to(pred.dtype)) / 2


def _pose_batches(
    model,
    ds,
    normalizer,
    dev,
    batch_size: int = 8,
    cache=None,
    labels=None,
    num_workers: int = 0,
    flip_test: bool = False,
):
    """(batch, boxes, keypoints [B, T, P, 14, 3] [m]) for the clips of ``ds`` in order (read by
    ``num_workers`` processes), the model in eval mode and without gradients; ``cache`` a
    FeatureCache for a frozen encoder. ``labels``: the batches without their heatmaps, to use
    instead of reading ``ds`` when ``cache`` holds every clip's features. ``flip_test``: the
    keypoints averaged with those of the mirrored clips (``mirror_averaged``)."""
    model.eval()
    loader = in_order(ds, batch_size, num_workers, pin=dev.type == "cuda")
    with torch.no_grad():
        for batch in labels if labels is not None else loader:
            x = {} if labels is not None else normalizer(batch, dev)
            boxes = all_boxes(batch, dev)
            pred = model(x, boxes, frozen_features(cache, model, x, batch))
            yield batch, boxes, mirror_averaged(model, x, batch, pred) if flip_test else pred


def _pose_validation(data_dir, cfg: TrainConfig, cache: FeatureCache | None):
    """``validate`` for :func:`_fit`: the mean keypoint error [mm] over the present person-frames
    of the ``val`` split (``val_error``), scored as ``evaluate`` scores a split; ``cache`` holds
    a frozen encoder's features of the split (None: the encoder runs each time). Once the cache
    holds every clip, later validations read no heatmaps: the first one's batches are kept
    without them."""
    ds = None
    labels = None

    def validate(model, normalizer, dev) -> dict:
        nonlocal ds, labels
        if ds is None:
            ds = _dataset(data_dir, "val", cfg, cfg.clip_len, max_people=TASK_PEOPLE)
        preds, trues, present, seen = [], [], [], []
        batches = _pose_batches(
            model, ds, normalizer, dev, cache=cache, labels=labels, num_workers=cfg.num_workers
        )
        for batch, _, pred in batches:
            preds.append(pred.float().cpu().numpy().reshape(-1, 14, 3))
            trues.append(batch["keypoints"].numpy().reshape(-1, 14, 3))
            present.append(batch["present"].numpy().reshape(-1))
            if labels is None:
                seen.append({k: v for k, v in batch.items() if k not in VIEWS})
        if labels is None and cache is not None and all(cache.holds(b) for b in seen):
            labels = seen
        err = pose_error(np.concatenate(preds), np.concatenate(trues), np.concatenate(present))
        return {"val_error": err.mean_mm}

    return validate


def sequence_headings(
    data_dir: str | Path, sequence_ids: list[str], max_people: int
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per sequence, the [T, max_people] facing yaw [rad] of each person (NaN where absent) and
    the heading a track alone shows (``floors.track_heading_rad``, past frames only); labels only."""
    files = {e["id"]: e for e in read_manifest(data_dir)["sequences"]}
    out = {}
    for sid in sequence_ids:
        with h5py.File(Path(data_dir) / files[sid]["file"], "r") as f:
            k = f["labels/keypoints"][:, :max_people]
            here = f["labels/present"][:, :max_people]
        t, p = here.shape
        true_h = np.full((t, max_people), np.nan)
        track_h = np.full((t, max_people), np.nan)
        true_h[:, :p] = np.where(here, heading_rad(k.reshape(-1, 14, 3)).reshape(t, p), np.nan)
        track_h[:, :p] = track_heading_rad(k, here, float(files[sid]["fps"]))
        out[sid] = (true_h, track_h)
    return out


def _heading_figures(
    train_keypoints: np.ndarray,
    true: np.ndarray,
    pred: np.ndarray,
    known: np.ndarray,
    tracked: np.ndarray,
) -> dict:
    """The root-relative error [mm] of the mean training pose turned to the true heading, to the
    track's heading and knowing only the heading's axis (floors that know which way people
    face), and which way the predicted bodies face against the truth (front taken for back
    shows as predictions more than 150 deg off), for person-frames true, pred [N, 14, 3] [m]
    with headings known, tracked [N] [rad] (NaN: none)."""
    agree = heading_agreement(pred, true)
    return {
        "heading_known_root_relative_error_mm": heading_pose_error_mm(train_keypoints, true, known),
        "track_heading_root_relative_error_mm": heading_pose_error_mm(
            train_keypoints, true, tracked
        ),
        "track_heading_frames": int(np.isfinite(tracked).sum()),
        "axis_known_root_relative_error_mm": axis_known_pose_error_mm(train_keypoints, true, known),
        "heading_median_error_deg": agree.median_error_deg,
        "heading_within_30deg_share": agree.within_30deg_share,
        "heading_reversed_share": agree.reversed_share,
    }


def evaluate_pose(
    checkpoint: str | Path,
    data_dir: str | Path,
    split: str = "test",
    device: str = "cpu",
    batch_size: int = 8,
    num_workers: int = 0,
    flip_test: bool = False,
) -> dict:
    """Mean keypoint error [mm] of a pose checkpoint on a split (read by ``num_workers``
    processes; the figures do not depend on it); with ``flip_test`` each clip's keypoints are
    the mean of the model's on the clip and on its mirror image (``mirror_averaged``).

    Raises:
      InputError: not a pose checkpoint, or a bad corpus or split.
    """
    state = load_checkpoint(checkpoint)
    if state.get("kind") != "pose":
        raise InputError(
            f"checkpoint {checkpoint}: not a pose checkpoint (its task: {state.get('kind')})",
            ("checkpoint",),
        )
    dev = _device(device)
    cfg = TrainConfig(**state["config"])
    manifest = read_manifest(data_dir)
    grids = manifest_grids(manifest)
    ds = _dataset(data_dir, split, cfg, cfg.clip_len, max_people=TASK_PEOPLE)
    model = PoseModel(ModelConfig.from_dict(state["model_config"]), grids).to(dev)
    model.load_state_dict(state["model"])
    model.eval()
    normalizer = Normalizer(**state["normalizer"])
    start = state.get("start_offset_m")
    gate_m = cfg.box_gate_m if cfg.box_gate_m > 0 else ON_PERSON_M
    preds, starts, trues, valid, with_box, on_person = [], [], [], [], [], []
    headings = sequence_headings(data_dir, ds.sequence_ids, TASK_PEOPLE)
    known, tracked = [], []
    for batch, boxes, pred in _pose_batches(
        model, ds, normalizer, dev, batch_size, num_workers=num_workers, flip_test=flip_test
    ):
        preds.append(pred.cpu().numpy().reshape(-1, 14, 3))
        for seq, first in zip(batch["sequence"].tolist(), batch["start"].tolist(), strict=True):
            true_h, track_h = headings[ds.sequence_ids[seq]]
            frames = slice(first, first + cfg.clip_len)
            known.append(true_h[frames].reshape(-1))
            tracked.append(track_h[frames].reshape(-1))
        anchor = box_anchor_m(boxes, grids).cpu()  # [B, T, P, 3]
        if start is not None:  # the head's starting point: the mean offsets at each box
            starts.append((anchor[..., None, :] + torch.tensor(start)).numpy().reshape(-1, 14, 3))
        trues.append(batch["keypoints"].numpy().reshape(-1, 14, 3))
        valid.append(batch["present"].numpy().reshape(-1))
        box = boxed(batch)
        with_box.append(box.numpy().reshape(-1))
        on_person.append(
            (_within_gate(anchor, batch["keypoints"], gate_m) & box).numpy().reshape(-1)
        )
    # Every present person-frame is scored, also those without a box (a tracker miss).
    present, with_box = np.concatenate(valid), np.concatenate(with_box)
    on_person = np.concatenate(on_person) & present
    trues, preds = np.concatenate(trues), np.concatenate(preds)
    err: PoseError = pose_error(preds, trues, present)
    trained_on = read_split(data_dir, cfg.split)
    train_keypoints = person_keypoints(data_dir, trained_on, TASK_PEOPLE)
    floor = mean_pose_error_mm(train_keypoints, trues[present])
    floors = _heading_figures(
        train_keypoints,
        trues[present],
        preds[present],
        np.concatenate(known)[present],
        np.concatenate(tracked)[present],
    )
    baseline = {}
    if start is not None:
        starts = np.concatenate(starts)
        base: PoseError = pose_error(starts, trues, present)
        baseline = {
            "box_mean_pose_error_mm": base.mean_mm,
            "box_mean_pose_root_error_mm": base.root_mm,
        }
    # The person-frames whose box is on the person: where features can place the body at all.
    subset = {"on_person_gate_m": gate_m, "on_person_frames": int(on_person.sum())}
    if on_person.any():
        near_err: PoseError = pose_error(preds, trues, on_person)
        subset |= {
            "on_person_error_mm": near_err.mean_mm,
            "on_person_root_error_mm": near_err.root_mm,
            "on_person_root_relative_error_mm": near_err.root_relative_mm,
        }
        if start is not None:
            subset["on_person_box_mean_pose_error_mm"] = pose_error(
                starts, trues, on_person
            ).mean_mm
    return {
        "task": "pose",
        "split": split,
        "checkpoint": str(checkpoint),
        "checkpoint_sha256": file_sha256(checkpoint),
        "mean_error_mm": err.mean_mm,
        "root_relative_error_mm": err.root_relative_mm,
        "root_error_mm": err.root_mm,
        "mean_pose_root_relative_error_mm": floor,
        **floors,
        **baseline,
        **subset,
        "per_joint_error_mm": dict(zip(KEYPOINT_NAMES, err.per_joint_mm, strict=True)),
        "frames_scored": err.count,
        "person_frames_without_box": int((present & ~with_box).sum()),
        "init": state.get("init"),
        "setting": state.get("setting"),
        "flip_test": flip_test,
    }
