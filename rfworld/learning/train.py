"""Training: TGUL pretraining (``train --method``) and the pose task (``train --task pose``), and
the pose evaluation (``evaluate --task pose``).

Every epoch writes a full-state checkpoint ``RUN/last.pt`` atomically; ``resume=True`` continues from
it. ``RUN/metrics.json`` holds per-epoch losses; ``RUN/log.jsonl`` one line per step.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader
from tqdm import tqdm

from rfworld.datasets.atomic import atomic_write_json
from rfworld.datasets.reader import RadarClipDataset, person_keypoints
from rfworld.datasets.schema import KEYPOINT_NAMES, GridSpec, read_manifest, read_split
from rfworld.errors import InputError
from rfworld.learning.augment import AUGMENTATIONS, mirror_clips
from rfworld.learning.checkpoint import load_checkpoint, rng_state, save_checkpoint, set_rng_state
from rfworld.learning.contrastive import ContrastiveConfig
from rfworld.learning.features import FeatureCache, frozen_features
from rfworld.learning.floors import heading_pose_error_mm, heading_rad, track_heading_rad
from rfworld.learning.inputs import (
    TASK_PEOPLE,
    Normalizer,
    all_boxes,
    box_anchor_m,
    boxed,
    has_box,
    person_boxes,
)
from rfworld.learning.masking import MASKING_STRATEGIES
from rfworld.learning.methods import METHODS, MaskConfig
from rfworld.learning.metrics import ROOT_JOINTS, PoseError, mean_pose_error_mm, pose_error
from rfworld.learning.model import (
    FEATURE_STRIDE,
    POSE_HEADS,
    VIEWS,
    ModelConfig,
    RadarEncoder,
    box_track,
    crop_rois,
    per_person,
    pose_head,
    to_channels_last,
)
from rfworld.learning.tracker import ensure_tracks

SETTINGS = ("fixed", "finetune")
# TrainConfig fields added after runs were made, with the value that reproduces those runs.
_LEGACY_CONFIG = {
    "box_gate_m": 0.0,
    "pose_pool": 2,
    "pose_crop": 0,
    "pose_head": "frame",
    "augment": "none",
    "lr_schedule": "constant",
}
BOX_SOURCES = ("tracker", "truth")
MEMORY_FORMATS = ("auto", "contiguous", "channels_last")
CUDNN_ALGORITHMS = ("heuristic", "search")
LR_SCHEDULES = ("constant", "cosine")
TASKS = ("pose", "action", "reid")


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation and data settings (paper defaults: 50 epochs, batch 128, Adam 1e-3, wd 1e-5).

    Attributes:
      epochs: passes over the training split.
      batch_size: clips per step.
      lr: Adam learning rate (the peak of a schedule).
      lr_schedule: ``constant``, or ``cosine``: the rate falls from ``lr`` to 0 over the run's
        steps as half a cosine (set from the step count at every step, so a resumed run follows
        the same curve; a resume with more epochs stretches the rest of it).
      weight_decay: Adam weight decay.
      clip_len: frames per clip T.
      stride: frames between clip starts (0: clip_len).
      width: channels of the network's first stage.
      mask_strategy: inpainting masking strategy.
      mask_segments: masked segments per clip (random_segments).
      mask_size: frames per masked segment.
      seed: seed of initialisation, shuffling and masks.
      num_workers: DataLoader worker processes.
      boxes: ROI source, ``tracker`` (the unsupervised trajectory ROI, cached next to the corpus)
        or ``truth`` (the ground-truth boxes).
      box_gate_m: pose training only: person-frames whose box centre lies farther than this [m]
        from the person's pelvis are left out of the loss (a tracker box on someone else, or left
        behind, shows the head nothing to place); 0 keeps them all. Evaluation scores every frame.
      pose_pool: the pose head's ROI bins per axis after pooling (``ModelConfig.pose_pool``; 1 to
        the ROI's 6).
      pose_crop: 0, or the side [pixels] of the crop of each view's input heatmap the pose head
        also reads (``ModelConfig.pose_crop``; the encoder then runs at every step of the fixed
        setting too, since the head needs the heatmaps).
      pose_head: ``frame``, ``temporal`` or ``heatmap`` (``ModelConfig.pose_head``: keypoints
        from each frame's pooled features alone, from dilated temporal convolutions over the clip
        and its box track, or from per-view heatmaps at the input's resolution).
      augment: ``none``, or ``mirror``: each training clip mirrored left-right with probability
        one half, maps, boxes and labels together (exact for the radar's symmetric arrays;
        ``rfworld.learning.augment``). Needs the heatmaps at every step: not with the fixed
        setting's feature cache.
      temperature, queue_size, momentum, positive_window, cpc_horizon: contrastive settings
        (``rfworld.learning.contrastive.ContrastiveConfig``; the horizon in frames).
      split: the split trained on (``train``; ``train_10pct`` etc. for labelled fractions or
        pretraining on a subset; the re-ID task keeps only its ``reid_train`` identities).
      memory_format: ``contiguous`` (PyTorch's usual layout), ``channels_last`` (the 3D
        convolutions in NDHWC layout: the same arithmetic, other GPU kernels) or ``auto``
        (channels_last on CUDA, where it ran the encoder 3.1x faster on an H100, its batch norms
        no longer the slowest kernels; contiguous on the CPU). A speed setting: a run may resume
        with another.
      cudnn_algorithms: ``heuristic`` (cuDNN picks each convolution's algorithm from its
        heuristics) or ``search`` (``torch.backends.cudnn.benchmark``: each shape's algorithms are
        timed once and the fastest kept; clips have one shape, so the search pays once). A speed
        setting on CUDA, ignored on CPU; a run may resume with the other.
    """

    epochs: int = 50
    batch_size: int = 128
    lr: float = 1e-3
    weight_decay: float = 1e-5
    clip_len: int = 100
    stride: int = 0
    width: int = 16
    mask_strategy: str = "random_segments"
    mask_segments: int = 5
    mask_size: int = 5
    seed: int = 0
    num_workers: int = 0
    boxes: str = "tracker"
    box_gate_m: float = 0.75
    pose_pool: int = 2
    pose_crop: int = 0
    pose_head: str = "frame"
    augment: str = "none"
    lr_schedule: str = "constant"
    temperature: float = 0.1
    queue_size: int = 1024
    momentum: float = 0.99
    positive_window: int = 10
    cpc_horizon: int = 45
    split: str = "train"
    memory_format: str = "auto"
    cudnn_algorithms: str = "heuristic"

    def validated(self) -> TrainConfig:
        for name in ("epochs", "batch_size", "clip_len", "width", "mask_segments", "mask_size"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise InputError(f"--{name.replace('_', '-')}: must be an integer >= 1 (got {v})")
        roi = ModelConfig().roi_size
        if not isinstance(self.pose_pool, int) or not 1 <= self.pose_pool <= roi:
            raise InputError(
                f"--pose-pool: must be an integer from 1 to {roi} (got {self.pose_pool})"
            )
        if not isinstance(self.pose_crop, int) or not 0 <= self.pose_crop <= 64:
            raise InputError(f"--pose-crop: must be an integer from 0 to 64 (got {self.pose_crop})")
        if self.pose_head not in POSE_HEADS:
            raise InputError(
                f"--pose-head: unknown {self.pose_head!r}; choose one of: {', '.join(POSE_HEADS)}"
            )
        for name, value, allowed in (
            ("augment", self.augment, AUGMENTATIONS),
            ("lr_schedule", self.lr_schedule, LR_SCHEDULES),
        ):
            if value not in allowed:
                raise InputError(
                    f"--{name.replace('_', '-')}: unknown {value!r}; choose one of: "
                    f"{', '.join(allowed)}"
                )
        if self.stride < 0 or self.num_workers < 0 or not self.box_gate_m >= 0:
            raise InputError("--stride, --num-workers and --box-gate-m must be >= 0")
        if not (self.lr > 0 and self.weight_decay >= 0):
            raise InputError(
                f"--lr must be > 0 and --weight-decay >= 0 (got {self.lr}, {self.weight_decay})"
            )
        for name in ("queue_size", "positive_window", "cpc_horizon"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise InputError(f"--{name.replace('_', '-')}: must be an integer >= 1")
        if not (self.temperature > 0 and 0 <= self.momentum < 1):
            raise InputError("--temperature must be > 0 and --momentum in [0, 1)")
        if self.boxes not in BOX_SOURCES:
            raise InputError(
                f"--boxes: unknown {self.boxes!r}; choose one of: {', '.join(BOX_SOURCES)}"
            )
        if self.memory_format not in MEMORY_FORMATS:
            raise InputError(
                f"--memory-format: unknown {self.memory_format!r}; choose one of: "
                f"{', '.join(MEMORY_FORMATS)}"
            )
        if self.cudnn_algorithms not in CUDNN_ALGORITHMS:
            raise InputError(
                f"--cudnn-algorithms: unknown {self.cudnn_algorithms!r}; choose one of: "
                f"{', '.join(CUDNN_ALGORITHMS)}"
            )
        if self.mask_strategy not in MASKING_STRATEGIES:
            raise InputError(
                f"--mask-strategy: unknown {self.mask_strategy!r}; choose one of: "
                f"{', '.join(MASKING_STRATEGIES)}"
            )
        return self

    def model_config(self) -> ModelConfig:
        return ModelConfig(
            width=self.width,
            pose_pool=self.pose_pool,
            pose_crop=self.pose_crop,
            pose_head=self.pose_head,
        )

    def contrastive_config(self) -> ContrastiveConfig:
        return ContrastiveConfig(
            temperature=self.temperature,
            queue_size=self.queue_size,
            momentum=self.momentum,
            positive_window=self.positive_window,
            cpc_horizon=self.cpc_horizon,
        )


RUN_FILES = ("log.jsonl", "tb", "metrics.json", "best.pt", "eval.json")
"""What a run writes beside ``last.pt`` (a run stopped before its first checkpoint leaves some)."""


def check_run_dir(out_dir: str | Path, resume: bool) -> bool:
    """Checks ``out_dir`` for a run; returns True when a checkpoint there should be resumed.

    A run stopped before its first checkpoint left only ``RUN_FILES``: they are cleared and the
    run starts again (with or without ``resume``).

    Raises:
      InputError: a non-empty directory that is not a run (or a run without ``--resume``).
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a directory")
    if out.is_dir() and any(out.iterdir()):
        if not (out / "last.pt").is_file():
            if not {p.name for p in out.iterdir()} <= set(RUN_FILES):
                raise InputError(f"--out {out}: directory is not empty and holds no rfworld run")
            for p in out.iterdir():  # an unfinished run without a checkpoint: start it again
                shutil.rmtree(p) if p.is_dir() else p.unlink()
            return False
        if not resume:
            raise InputError(
                f"--out {out}: holds a run; pass --resume to continue it or use a new directory"
            )
        return True
    return False


def channels_last_on(memory_format: str, device: torch.device) -> bool:
    """Whether ``memory_format`` (a TrainConfig value) puts the 3D convolutions in NDHWC on
    ``device``: ``channels_last`` always, ``auto`` on CUDA only."""
    return memory_format == "channels_last" or (memory_format == "auto" and device.type == "cuda")


def _device(name: str) -> torch.device:
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise InputError(f"--device {name}: CUDA is not available here; use cpu")
    if not (name == "cpu" or name.startswith("cuda")):
        raise InputError(f"--device {name}: choose cpu or cuda[:N]")
    return torch.device(name)


def _global_mean(values: dict[str, torch.Tensor], world: int) -> dict[str, float]:
    """The step's losses over the global batch: each process's mean over its own clips, averaged
    over the ``world`` processes (equal shards, as DistributedDataParallel averages their
    gradients), so that the logged curve of N processes is that of one with N times the batch."""
    if world == 1:
        return {k: float(v) for k, v in values.items()}
    import torch.distributed as dist

    stacked = torch.stack([v.float().reshape(()) for v in values.values()])
    dist.all_reduce(stacked)  # the same keys in the same order on every rank
    return {k: float(v) / world for k, v in zip(values, stacked.cpu(), strict=True)}


class EpochSampler(torch.utils.data.Sampler):
    """A seeded permutation per epoch (``set_epoch``, as ``DistributedSampler``): every epoch's
    order depends on the seed and epoch only, so a resumed run sees the same batches."""

    def __init__(self, size: int, seed: int):
        self.size, self.seed, self.epoch = size, seed, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __iter__(self):
        g = torch.Generator().manual_seed(self.seed * 1000 + self.epoch)
        return iter(torch.randperm(self.size, generator=g).tolist())

    def __len__(self) -> int:
        return self.size


class RunBatches(torch.utils.data.Sampler):
    """The batches of epochs ``start`` to ``stop`` - 1 back to back, each epoch's order from
    ``sampler.set_epoch`` (an :class:`EpochSampler` or ``DistributedSampler``) cut into batches of
    ``batch_size`` (the last one short), so that one loader iterator serves the whole run and its
    workers load the next epoch's first batches while the current epoch ends."""

    def __init__(self, sampler, batch_size: int, start: int, stop: int):
        self.sampler, self.batch_size, self.start, self.stop = sampler, batch_size, start, stop
        self.per_epoch = math.ceil(len(sampler) / batch_size)

    def __iter__(self):
        for epoch in range(self.start, self.stop):
            self.sampler.set_epoch(epoch)
            order = list(self.sampler)
            for i in range(0, len(order), self.batch_size):
                yield order[i : i + self.batch_size]

    def __len__(self) -> int:
        return (self.stop - self.start) * self.per_epoch


def _loader(
    ds: RadarClipDataset,
    cfg: TrainConfig,
    batches: RunBatches,
    pin: bool,
    generator: torch.Generator | None = None,
) -> DataLoader:
    """One loader, iterated once, for the whole run (no stall at epoch starts: the workers keep
    prefetching across them); batches are page-locked for a GPU (``pin``) so copies run
    asynchronously. ``generator`` seeds the workers (None: the global RNG)."""
    workers = cfg.num_workers
    return DataLoader(
        ds,
        batch_sampler=batches,
        num_workers=workers,
        pin_memory=pin,
        prefetch_factor=4 if workers > 0 else None,
        generator=generator,
    )


def _dataset(
    data_dir: str | Path,
    split: str,
    cfg: TrainConfig,
    stride: int,
    progress: bool = False,
    within: list[str] | None = None,
    match_people: bool = True,
    max_people: int = 1,
) -> RadarClipDataset:
    """A split's clips (only its sequences in ``within``, when given) with the configured ROI
    source (tracking and caching what is missing); tracker boxes matched to the labelled people
    (``match_people``, for supervised tasks) or in the tracker's own slot order (pretraining)."""
    ids = read_split(data_dir, split)
    if within is not None:
        ids = [i for i in ids if i in set(within)]
        if not ids:
            raise InputError(f"split {split!r} has no sequence of the task's training split")
    # Checks the clips first: a bad clip length fails before any tracking is done or cached.
    ds = RadarClipDataset(
        data_dir, split, cfg.clip_len, stride, max_people=max_people, sequence_ids=ids
    )
    if cfg.boxes == "truth":
        return ds
    boxes_dir = ensure_tracks(data_dir, ids, progress=progress)
    return RadarClipDataset(
        data_dir,
        split,
        cfg.clip_len,
        stride,
        max_people=max_people,
        sequence_ids=ids,
        boxes_dir=boxes_dir,
        match_people=match_people,
    )


def _file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class PoseModel(nn.Module):
    """Encoder + per-frame ROI Align at the person's boxes + pose head; keypoints [m] radar frame."""

    def __init__(self, cfg: ModelConfig, grids: dict[str, GridSpec]):
        super().__init__()
        self.cfg = cfg
        self.grids = grids
        self.encoder = RadarEncoder(cfg)
        self.head = pose_head(cfg, self.encoder.out_channels, grids)

    def forward(
        self, x: dict[str, torch.Tensor], boxes: dict[str, torch.Tensor], feats: dict | None = None
    ) -> torch.Tensor:
        """x {view: [B, T, H, W]}, boxes {view: [B, T, 4]} -> [B, T, 14, 3] keypoints [m], or
        boxes {view: [B, T, P, 4]} (P people, one encoder pass) -> [B, T, P, 14, 3]. ``feats``:
        the encoder's output for x when already known (a frozen encoder's, cached)."""
        feats = self.encoder(x) if feats is None else feats
        if self.cfg.pose_head == "heatmap":
            return self._heatmap_keypoints(x, feats, boxes)

        def one(box):
            b, t = box["horizontal"].shape[:2]
            rois = {
                v: crop_rois(feats[v], box[v], self.cfg.roi_size, 1.0 / FEATURE_STRIDE).flatten(
                    0, 1
                )
                for v in VIEWS
            }
            anchor = box_anchor_m(box, self.grids)
            crops = None
            if self.cfg.pose_crop > 0:
                n = self.cfg.pose_crop
                crops = {v: crop_rois(x[v][:, None], box[v], n, 1.0).flatten(0, 1) for v in VIEWS}
            offsets = self.head(rois, box_track(anchor, has_box(box)), crops).view(b, t, -1, 3)
            return anchor[:, :, None, :] + offsets

        return one(boxes) if boxes["horizontal"].dim() == 3 else per_person(boxes, one)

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


class _StepModule(nn.Module):
    """Routes a training step through ``forward`` so DistributedDataParallel syncs its gradients."""

    def __init__(self, model: nn.Module, step_loss):
        super().__init__()
        self.model = model
        self.step_loss = step_loss

    def forward(self, x, batch, dev, gen):
        return self.step_loss(self.model, x, batch, dev, gen)


@dataclass(frozen=True)
class _Dist:
    """This process's place in a torchrun job (rank 0 of 1 without one)."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        return self.rank == 0


def _distributed(dev: torch.device) -> _Dist:
    """Joins the torchrun job described by the environment (gloo on CPU, NCCL on CUDA)."""
    import os

    import torch.distributed as dist

    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return _Dist()
    if not dist.is_initialized():
        dist.init_process_group("nccl" if dev.type == "cuda" else "gloo")
    return _Dist(dist.get_rank(), dist.get_world_size(), int(os.environ.get("LOCAL_RANK", "0")))


def _tensorboard(out: Path):
    """A SummaryWriter under ``RUN/tb``, or None where TensorBoard is not installed."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(str(out / "tb"))


COST_WARMUP_STEPS = 1
"""Steps a CPU run takes before its time per step is measured (the first pays for start-up)."""

COST_TIMED_STEPS = 2
"""Steps over which a CPU run's time per step is measured for its cost warning."""

CPU_WARN_S = 1800.0
"""[s] a CPU run expected to take longer than this is told so, with a small setting to try."""

CPU_TRY_FLAGS = "--epochs 2 --batch-size 8 --width 8 --clip-len 30"
"""A setting that trains in minutes on a 2-core CPU (README, "Trying it on a CPU")."""


def cpu_cost_warning(seconds_per_step: float, steps_left: int) -> str | None:
    """The warning for a CPU run whose remaining ``steps_left`` steps at ``seconds_per_step``
    [s] take longer than ``CPU_WARN_S``; None when they do not."""
    total_s = seconds_per_step * steps_left
    if total_s <= CPU_WARN_S:
        return None
    return (
        f"warning: about {total_s / 3600:.1f} h for the {steps_left} steps left at "
        f"{seconds_per_step:.2f} s a step on the CPU; to try things first: {CPU_TRY_FLAGS} "
        "(README: Trying it on a CPU)"
    )


def cosine_lr(peak: float, step: int, total_steps: int) -> float:
    """The learning rate of step ``step`` (0-based) of ``total_steps``: ``peak`` falling to 0 as
    half a cosine (``peak`` at step 0; steps past the end keep 0)."""
    frac = min(step / max(total_steps, 1), 1.0)
    return peak * 0.5 * (1.0 + math.cos(math.pi * frac))


def _fit(
    kind: str,
    name: str,
    data_dir: str | Path,
    out_dir: str | Path,
    cfg: TrainConfig,
    device: str,
    resume: bool,
    progress: bool,
    build,
    step_loss,
    trainable,
    extra_state: dict,
    within: list[str] | None = None,
    normalizer: dict | None = None,
    max_people: int = 1,
    validate=None,
    run_stats=None,
    feature_cache=None,
) -> dict | None:
    """The shared epoch loop with checkpoints, logs, metrics and resume.

    ``validate(model, normalizer, device)``, when given, scores the model after each epoch
    ({"val_error": lower is better, ...}, kept in the epoch's history); the checkpoint of the best
    epoch so far is also written as ``RUN/best.pt``.

    ``feature_cache``, a frozen encoder's :class:`FeatureCache` that ``step_loss`` reads: once it
    holds the features of every training clip after an epoch, the later epochs read the clips
    without their heatmaps (the same batches in the same order; ``step_loss`` gets ``x = {}``).

    ``run_stats()``, when given, returns a dict added to the metrics under ``"run_stats"`` (e.g. a
    feature cache's counters). The metrics also hold each epoch's training and validation seconds
    in this process (``epoch_seconds``).

    ``normalizer`` is the input statistics to use instead of fitting them (a pretrained encoder's:
    frozen features are only meaningful on the inputs they were trained on).

    Under ``torchrun --nproc-per-node N`` every process trains on its shard of the clips (batch
    size per process), gradients are averaged by DistributedDataParallel (batch norm synchronised on
    CUDA), contrastive negatives are gathered across processes, and rank 0 alone writes; the other
    ranks return None. On CUDA the steps run under bf16 autocast. Logs: ``RUN/log.jsonl`` (one line
    per step, the losses averaged over the processes, so the global batch's) and TensorBoard
    scalars under ``RUN/tb`` when TensorBoard is installed.
    """
    import contextlib

    import torch.distributed as torch_dist
    from torch.nn.parallel import DistributedDataParallel
    from torch.utils.data.distributed import DistributedSampler

    cfg = cfg.validated()
    if cfg.augment != "none" and feature_cache is not None:
        raise InputError(
            f"--augment {cfg.augment}: changes the encoder's inputs, which the fixed setting "
            "caches as features; use --setting finetune or --augment none"
        )
    dev = _device(device)
    place = _distributed(dev)
    if dev.type == "cuda" and place.world > 1:
        dev = torch.device("cuda", place.local_rank)
    if dev.type == "cuda":
        torch.backends.cudnn.benchmark = cfg.cudnn_algorithms == "search"
    resuming = (
        check_run_dir(out_dir, resume) if place.main else (Path(out_dir) / "last.pt").is_file()
    )
    manifest = read_manifest(data_dir)
    grids = {k: GridSpec.from_dict(v) for k, v in manifest["grids"].items()}
    if place.world > 1 and not place.main:
        torch_dist.barrier()  # rank 0 tracks and caches first
    ds = _dataset(
        data_dir,
        cfg.split,
        cfg,
        cfg.stride or cfg.clip_len,
        progress and place.main,
        within,
        match_people=kind != "pretrain",
        max_people=max_people,
    )
    if place.world > 1 and place.main:
        torch_dist.barrier()
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)  # noqa: NPY002 - seeds code that uses the global RNG
    state = load_checkpoint(Path(out_dir) / "last.pt") if resuming else None
    if state is not None:
        # Settings added since a run was made read as what they did then; ones that do not
        # change this kind of run are not compared.
        ignored = {"epochs", "memory_format", "cudnn_algorithms", "num_workers"} | (
            {"box_gate_m", "pose_pool", "pose_crop", "pose_head"} if kind != "pose" else set()
        )
        old = {**_LEGACY_CONFIG, **state["config"]}
        old = {k: v for k, v in old.items() if k not in ignored}
        new = {k: v for k, v in dataclasses.asdict(cfg).items() if k not in ignored}
        changed = sorted(k for k in new if old.get(k) != new[k])
        if changed or state.get("name") != name:
            what = ", ".join(f"--{k.replace('_', '-')}" for k in changed) or "the method or task"
            raise InputError(f"--resume: the run in {out_dir} was made with other {what}")
    samples = [ds[i] for i in range(min(len(ds), 8))]
    if state is not None:
        normalizer = Normalizer(**state["normalizer"])
    elif normalizer is not None:
        normalizer = Normalizer(**normalizer)
    else:
        normalizer = Normalizer.fit(samples)
    model = build(grids, samples).to(dev)
    if channels_last_on(cfg.memory_format, dev):
        to_channels_last(model)
    params = [p for p in trainable(model) if p.requires_grad]
    opt = torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    history: list[dict] = []
    start_epoch, step = 0, 0
    if state is not None:
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        start_epoch, step, history = state["epoch"], state["step"], list(state["history"])
        set_rng_state(state["rng"])
    stepper: nn.Module = _StepModule(model, step_loss)
    if place.world > 1:
        if dev.type == "cuda":
            stepper = nn.SyncBatchNorm.convert_sync_batchnorm(stepper)
        stepper = DistributedDataParallel(
            stepper,
            device_ids=[dev.index] if dev.type == "cuda" else None,
            find_unused_parameters=True,
        )
    out = Path(out_dir)
    if place.main:
        out.mkdir(parents=True, exist_ok=True)
    gen = torch.Generator().manual_seed(cfg.seed + 7 + 1000 * place.rank)
    if state is not None and place.main:
        gen.set_state(state["mask_rng"])
    autocast = (
        (lambda: torch.autocast("cuda", dtype=torch.bfloat16))
        if dev.type == "cuda"
        else contextlib.nullcontext
    )
    board = _tensorboard(out) if place.main else None
    sampler = (
        DistributedSampler(ds, place.world, place.rank, shuffle=True, seed=cfg.seed)
        if place.world > 1
        else EpochSampler(len(ds), cfg.seed)
    )
    run_batches = RunBatches(sampler, cfg.batch_size, start_epoch, cfg.epochs)
    batch_iter = iter(_loader(ds, cfg, run_batches, pin=dev.type == "cuda"))
    per_epoch = run_batches.per_epoch
    total_steps = cfg.epochs * per_epoch
    t0 = time.perf_counter()
    clips_seen = 0
    epoch_seconds: list[dict] = []
    heatmap_free = False  # the loader has switched to items without heatmaps
    show = progress and place.main
    steps_left = (cfg.epochs - start_epoch) * per_epoch
    if show:
        print(
            f"{name}: {len(ds)} clips of {cfg.clip_len} frames, batch {cfg.batch_size}: "
            f"{per_epoch} steps an epoch, {steps_left} for epochs {start_epoch + 1}-{cfg.epochs}",
            file=sys.stderr,
        )
    # One bar for the whole run: its rate and ETA are the run's, not an epoch's.
    bar = tqdm(total=steps_left, desc=name, unit="step", disable=not show)
    cost_check, first_step, timed_from = show and dev.type == "cpu", step, 0.0
    for epoch in range(start_epoch, cfg.epochs):
        model.train()
        epoch_t0 = time.perf_counter()
        sums: dict[str, float] = {}
        batches = 0
        bar.set_description(f"{name} epoch {epoch + 1}/{cfg.epochs}")
        # Line-buffered: a killed run keeps every step it logged, and the log can be followed.
        log = open(out / "log.jsonl", "a", buffering=1) if place.main else None  # noqa: SIM115
        try:
            for batch in itertools.islice(batch_iter, per_epoch):
                x = {} if heatmap_free else normalizer(batch, dev)
                if cfg.augment == "mirror":
                    flip = torch.rand(len(batch["keypoints"]), generator=gen) < 0.5
                    x, batch = mirror_clips(x, batch, flip)
                if cfg.lr_schedule == "cosine":
                    for group in opt.param_groups:
                        group["lr"] = cosine_lr(cfg.lr, step, total_steps)
                with autocast():
                    losses = stepper(x, batch, dev, gen)
                opt.zero_grad(set_to_none=True)
                losses["loss"].float().backward()
                opt.step()
                if hasattr(model, "after_step"):  # MoCo queue and key EMA, BYOL target EMA
                    model.after_step((step + 1) / max(1, total_steps))
                step += 1
                batches += 1
                clips_seen += len(batch["sequence"]) * place.world
                vals = _global_mean({k: v.detach() for k, v in losses.items()}, place.world)
                for k, v in vals.items():
                    sums[k] = sums.get(k, 0.0) + v
                if log is not None:
                    elapsed_s = round(time.perf_counter() - t0, 4)
                    line = {"epoch": epoch, "step": step, "elapsed_s": elapsed_s, **vals}
                    line["lr"] = opt.param_groups[0]["lr"]
                    log.write(json.dumps(line) + "\n")
                if board is not None:
                    for k, v in vals.items():
                        board.add_scalar(f"{name}/{k}", v, step)
                bar.update(1)
                bar.set_postfix(loss=f"{vals['loss']:.4f}")
                done = step - first_step
                if cost_check and done == COST_WARMUP_STEPS:
                    timed_from = time.perf_counter()
                elif cost_check and done == COST_WARMUP_STEPS + COST_TIMED_STEPS:
                    per_step = (time.perf_counter() - timed_from) / COST_TIMED_STEPS
                    note = cpu_cost_warning(per_step, steps_left - done)
                    if note:
                        tqdm.write(note, file=sys.stderr)
                    cost_check = False
        finally:
            if log is not None:
                log.close()
        history.append({"epoch": epoch + 1, **{k: v / batches for k, v in sums.items()}})
        epoch_seconds.append({"epoch": epoch + 1, "train_s": time.perf_counter() - epoch_t0})
        if place.main:
            if validate is not None:
                val_t0 = time.perf_counter()
                history[-1].update(validate(model, normalizer, dev))
                epoch_seconds[-1]["val_s"] = time.perf_counter() - val_t0
            state = {
                "kind": kind,
                "name": name,
                "config": dataclasses.asdict(cfg),
                "model_config": cfg.model_config().to_dict(),
                "model": model.state_dict(),
                "optimizer": opt.state_dict(),
                "scheduler": None,
                "epoch": epoch + 1,
                "step": step,
                "history": history,
                "rng": rng_state(),
                "mask_rng": gen.get_state(),
                "normalizer": normalizer.state(),
                "grids": manifest["grids"],
                "world_size": place.world,
                **extra_state,
            }
            save_checkpoint(out / "last.pt", state)
            if validate is not None and history[-1]["val_error"] <= min(
                h["val_error"] for h in history
            ):
                save_checkpoint(out / "best.pt", state)
        if place.world > 1:
            torch_dist.barrier()
        if feature_cache is not None and not heatmap_free and len(feature_cache) >= len(ds):
            # Its own generator: a new iterator leaves the global RNG (training's) alone.
            rest = RunBatches(sampler, cfg.batch_size, epoch + 1, cfg.epochs)
            light = _loader(ds.without_heatmaps(), cfg, rest, dev.type == "cuda", torch.Generator())
            batch_iter, heatmap_free = iter(light), True
    bar.close()
    elapsed = time.perf_counter() - t0
    if board is not None:
        board.close()
    if place.world > 1:
        torch_dist.destroy_process_group()
    if not place.main:
        return None
    metrics = {
        "kind": kind,
        "name": name,
        "config": dataclasses.asdict(cfg),
        "data": str(data_dir),
        "epochs": history,
        "final_loss": history[-1]["loss"] if history else None,
        "clips_per_s": clips_seen / elapsed if clips_seen else None,
        "device": str(dev),
        "world_size": place.world,
        "epoch_seconds": epoch_seconds,
    }
    if run_stats is not None:
        metrics["run_stats"] = run_stats()
    if validate is not None and history:
        metrics["best_epoch"] = min(history, key=lambda h: h["val_error"])["epoch"]
    atomic_write_json(out / "metrics.json", metrics)
    return metrics


def pretrain(
    method: str,
    data_dir: str | Path,
    out_dir: str | Path,
    cfg: TrainConfig,
    device: str = "cpu",
    resume: bool = False,
    progress: bool = True,
) -> dict:
    """Runs a pretraining method; returns the metrics written to ``RUN/metrics.json``.

    Raises:
      InputError: unknown method, bad config, corpus or run directory.
    """
    if method not in METHODS:
        raise InputError(f"--method: unknown {method!r}; choose one of: {', '.join(METHODS)}")
    mask = MaskConfig(cfg.mask_strategy, cfg.mask_segments, cfg.mask_size)

    def step_loss(model, x, batch, dev, gen):
        return model.loss(x, person_boxes(batch, dev), gen)

    return _fit(
        "pretrain",
        method,
        data_dir,
        out_dir,
        cfg,
        device,
        resume,
        progress,
        build=lambda grids, samples: METHODS[method](
            cfg.validated().model_config(), mask, cfg.contrastive_config()
        ),
        step_loss=step_loss,
        trainable=lambda m: m.parameters(),
        extra_state={},
    )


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
        raise InputError(f"--setting: unknown {setting!r}; choose one of: {', '.join(SETTINGS)}")
    from rfworld.learning.tasks import load_init, prepare_encoder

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
        "init": str(init) if init else "random",
        "init_method": init_state["name"] if init_state is not None else "random",
        "init_sha256": _file_sha256(Path(init)) if init else None,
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
        build=build,
        step_loss=step_loss,
        trainable=lambda m: m.parameters(),
        extra_state=extra,
        normalizer=init_state["normalizer"] if init_state is not None else None,
        max_people=TASK_PEOPLE,
        validate=_pose_validation(data_dir, cfg, val_cache),
        run_stats=lambda: {
            "feature_cache": cache.stats() if cache is not None else None,
            "val_feature_cache": val_cache.stats() if val_cache is not None else None,
        },
        feature_cache=cache,
    )


def _pose_batches(model, ds, normalizer, dev, batch_size: int = 8, cache=None, labels=None):
    """(batch, boxes, keypoints [B, T, P, 14, 3] [m]) for the clips of ``ds`` in order, the
    model in eval mode and without gradients; ``cache`` a FeatureCache for a frozen encoder.
    ``labels``: the batches without their heatmaps, to use instead of reading ``ds`` when
    ``cache`` holds every clip's features."""
    model.eval()
    # Its own generator: creating the loader's iterator leaves the global RNG (training's) alone.
    loader = DataLoader(ds, batch_size=batch_size, generator=torch.Generator())
    with torch.no_grad():
        for batch in labels if labels is not None else loader:
            x = {} if labels is not None else normalizer(batch, dev)
            boxes = all_boxes(batch, dev)
            yield batch, boxes, model(x, boxes, frozen_features(cache, model, x, batch))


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
        for batch, _, pred in _pose_batches(model, ds, normalizer, dev, cache=cache, labels=labels):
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


def evaluate_pose(
    checkpoint: str | Path,
    data_dir: str | Path,
    split: str = "test",
    device: str = "cpu",
    batch_size: int = 8,
) -> dict:
    """Mean keypoint error [mm] of a pose checkpoint on a split.

    Raises:
      InputError: not a pose checkpoint, or a bad corpus or split.
    """
    state = load_checkpoint(checkpoint)
    if state.get("kind") != "pose":
        raise InputError(f"--checkpoint {checkpoint}: not a pose checkpoint (train --task pose)")
    dev = _device(device)
    cfg = TrainConfig(**state["config"])
    manifest = read_manifest(data_dir)
    grids = {k: GridSpec.from_dict(v) for k, v in manifest["grids"].items()}
    ds = _dataset(data_dir, split, cfg, cfg.clip_len, max_people=TASK_PEOPLE)
    model = PoseModel(ModelConfig(**state["model_config"]), grids).to(dev)
    model.load_state_dict(state["model"])
    model.eval()
    normalizer = Normalizer(**state["normalizer"])
    start = state.get("start_offset_m")
    gate_m = cfg.box_gate_m if cfg.box_gate_m > 0 else ON_PERSON_M
    preds, starts, trues, valid, with_box, on_person = [], [], [], [], [], []
    headings = sequence_headings(data_dir, ds.sequence_ids, TASK_PEOPLE)
    known, tracked = [], []
    for batch, boxes, pred in _pose_batches(model, ds, normalizer, dev, batch_size):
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
    known, tracked = np.concatenate(known)[present], np.concatenate(tracked)[present]
    floors = {
        "heading_known_root_relative_error_mm": heading_pose_error_mm(
            train_keypoints, trues[present], known
        ),
        "track_heading_root_relative_error_mm": heading_pose_error_mm(
            train_keypoints, trues[present], tracked
        ),
        "track_heading_frames": int(np.isfinite(tracked).sum()),
    }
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
        "checkpoint_sha256": _file_sha256(Path(checkpoint)),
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
    }
