"""Training: the loop every run shares (``_fit``: loader, DDP, bf16, checkpoints, resume, logs),
its settings (``TrainConfig``) and TGUL pretraining (``train --method``); the tasks that use it
are in ``rfworld.learning.tasks``.

Every epoch writes a full-state checkpoint ``RUN/last.pt`` atomically; ``resume=True`` continues from
it. ``RUN/metrics.json`` holds per-epoch losses; ``RUN/log.jsonl`` one line per step.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import math
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from rfworld.datasets.atomic import atomic_write_json
from rfworld.datasets.schema import manifest_grids, read_manifest
from rfworld.errors import InputError
from rfworld.learning.augment import AUGMENTATIONS, mirror_clips
from rfworld.learning.checkpoint import load_checkpoint, rng_state, save_checkpoint, set_rng_state
from rfworld.learning.contrastive import ContrastiveConfig
from rfworld.learning.inputs import (
    STATIC_REMOVALS,
    Normalizer,
    person_boxes,
)
from rfworld.learning.loading import EpochSampler, RunBatches, _dataset, _loader, batch_stream
from rfworld.learning.masking import MASKING_STRATEGIES
from rfworld.learning.method_base import PretrainingMethod
from rfworld.learning.methods import METHODS, MaskConfig
from rfworld.learning.model import (
    ACTION_HEADS,
    CROP_NETS,
    ENCODER_INPUTS,
    POSE_HEADS,
    ModelConfig,
    to_channels_last,
)
from rfworld.learning.resident import HEATMAP_STORES
from rfworld.learning.run_log import run_record, tensorboard

SETTINGS = ("fixed", "finetune")
# TrainConfig fields added after runs were made, with the value that reproduces those runs.
_LEGACY_CONFIG = {
    "box_gate_m": 0.0,
    "pose_pool": 2,
    "pose_crop": 0,
    "pose_crop_net": "conv",
    "pose_head": "frame",
    "augment": "none",
    "lr_schedule": "constant",
    "roi_window_m": 0.0,
    "task_pool": 1,
    "room_adversary": 0.0,
    "reid_skeleton": 0.0,
    "encoder_input": "map",
    "action_head": "local",
    "static_removal": "none",
    "clip_jitter": 0,
}
BOX_SOURCES = ("tracker", "truth")
MEMORY_FORMATS = ("auto", "contiguous", "channels_last")
CUDNN_ALGORITHMS = ("heuristic", "search")
LR_SCHEDULES = ("constant", "cosine")
TASKS = ("pose", "action", "reid")
MAX_ROI_WINDOW_M = 8.0
"""[m] the largest fixed ROI window (a room's size)."""
MAX_AUX_WEIGHT = 10.0
"""The largest weight of a re-ID auxiliary loss (``TrainConfig.room_adversary``,
``TrainConfig.reid_skeleton``)."""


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
      clip_jitter: 0, or each training clip's start moves by up to this many frames either way,
        drawn anew each epoch (seeded; kept inside the sequence): the clips' boundaries, and so
        what context each frame has, change from epoch to epoch. Not with the fixed setting's
        feature cache (its features belong to fixed clips).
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
      pose_crop_net: ``conv`` or ``flat``: how the pose head reads its input crops
        (``ModelConfig.pose_crop_net``: a small convolutional network pooled to 2 x 2, or every
        crop value itself).
      pose_head: ``frame``, ``temporal`` or ``heatmap`` (``ModelConfig.pose_head``: keypoints
        from each frame's pooled features alone, from dilated temporal convolutions over the clip
        and its box track, or from per-view heatmaps at the input's resolution).
      roi_window_m: 0 (the heads read ROIs at the boxes), or the side [m] of the fixed square
        window around each box that the ROIs cover (``ModelConfig.roi_window_m``).
      task_pool: the action and re-ID heads' ROI bins per axis (``ModelConfig.task_pool``; 1 to
        the ROI's 6).
      encoder_input: ``map`` (the encoder reads each view's whole map) or ``window`` (each
        person's ``roi_window_m`` square of the maps at the input's resolution, following the
        box: ``ModelConfig.encoder_input``; every task; needs ``roi_window_m`` > 0, and for pose
        a frame or temporal head, not the heatmap head).
      action_head: action only: ``temporal`` or ``local`` (``ModelConfig.action_head``: the
        dilated stack of the temporal pose head over each person's frame features, 31 frames on
        each side, or a 5-frame convolution).
      room_adversary: re-ID only: 0, or the weight of a room discriminator on the embedding
        whose gradient reaches the network reversed (RF-ReID's environment discriminator), so the
        embedding carries the person and not the room the clip was recorded in.
      reid_skeleton: re-ID only: 0, or the weight of an auxiliary loss that regresses each
        person's 13 bone lengths from the embedding (RF-ReID's skeleton task, reduced to what
        stays fixed per person): the embedding must carry the body's build, which new people
        share in kind, not only what tells the training identities apart.
      static_removal: the network input's static scene (``inputs.STATIC_REMOVALS``): ``none``
        keeps it; ``clip`` takes each pixel's median amplitude over the clip off it (walls and
        furniture go, and a body that holds still most of the clip with them). Carried in the
        checkpoint's normalizer, so evaluation and fine-tuning read the same input.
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
      heatmap_store: ``files`` (the loader's workers read each clip's heatmaps from the
        corpus) or ``device`` (the training split's heatmaps are read once into the run's
        device memory, the card's on CUDA, and each batch's clips are cut there:
        ``rfworld.learning.resident``; the workers read labels only). The same maps bit for bit:
        a speed setting, and a run may resume with the other.
    """

    epochs: int = 50
    batch_size: int = 128
    lr: float = 1e-3
    weight_decay: float = 1e-5
    clip_len: int = 100
    stride: int = 0
    clip_jitter: int = 0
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
    pose_crop_net: str = "conv"
    pose_head: str = "frame"
    roi_window_m: float = 0.0
    task_pool: int = 1
    encoder_input: str = "map"
    action_head: str = "temporal"
    room_adversary: float = 0.0
    reid_skeleton: float = 0.0
    static_removal: str = "none"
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
    heatmap_store: str = "files"

    def validated(self) -> TrainConfig:
        for name in ("epochs", "batch_size", "clip_len", "width", "mask_segments", "mask_size"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise InputError(f"{name}: must be an integer >= 1 (got {v})", (name,))
        roi = ModelConfig().roi_size
        if not isinstance(self.pose_pool, int) or not 1 <= self.pose_pool <= roi:
            raise InputError(
                f"pose_pool: must be an integer from 1 to {roi} (got {self.pose_pool})",
                ("pose_pool",),
            )
        if not isinstance(self.task_pool, int) or not 1 <= self.task_pool <= roi:
            raise InputError(
                f"task_pool: must be an integer from 1 to {roi} (got {self.task_pool})",
                ("task_pool",),
            )
        if not 0 <= self.roi_window_m <= MAX_ROI_WINDOW_M:
            raise InputError(
                f"roi_window_m: must be from 0 to {MAX_ROI_WINDOW_M} [m] (got {self.roi_window_m})",
                ("roi_window_m",),
            )
        if not isinstance(self.pose_crop, int) or not 0 <= self.pose_crop <= 64:
            raise InputError(
                f"pose_crop: must be an integer from 0 to 64 (got {self.pose_crop})", ("pose_crop",)
            )
        if self.pose_head not in POSE_HEADS:
            raise InputError(
                f"pose_head: unknown {self.pose_head!r}; choose one of: {', '.join(POSE_HEADS)}",
                ("pose_head",),
            )
        for name, value, allowed in (
            ("pose_crop_net", self.pose_crop_net, CROP_NETS),
            ("augment", self.augment, AUGMENTATIONS),
            ("lr_schedule", self.lr_schedule, LR_SCHEDULES),
            ("encoder_input", self.encoder_input, ENCODER_INPUTS),
            ("action_head", self.action_head, ACTION_HEADS),
            ("static_removal", self.static_removal, STATIC_REMOVALS),
        ):
            if value not in allowed:
                raise InputError(
                    f"{name}: unknown {value!r}; choose one of: {', '.join(allowed)}", (name,)
                )
        if self.encoder_input == "window" and (
            self.roi_window_m <= 0 or self.pose_head == "heatmap"
        ):
            raise InputError(
                "encoder_input window: needs roi_window_m > 0 and a frame or temporal pose_head "
                f"(got roi_window_m {self.roi_window_m}, pose_head {self.pose_head!r})",
                ("encoder_input", "roi_window_m", "pose_head"),
            )
        if self.stride < 0 or self.num_workers < 0 or not self.box_gate_m >= 0:
            raise InputError(
                "stride, num_workers and box_gate_m must be >= 0",
                ("stride", "num_workers", "box_gate_m"),
            )
        if not isinstance(self.clip_jitter, int) or not 0 <= self.clip_jitter <= self.clip_len:
            raise InputError(
                f"clip_jitter: must be an integer from 0 to clip_len ({self.clip_len}) "
                f"[frames] (got {self.clip_jitter})",
                ("clip_jitter", "clip_len"),
            )
        for name in ("room_adversary", "reid_skeleton"):
            if not 0 <= getattr(self, name) <= MAX_AUX_WEIGHT:
                raise InputError(
                    f"{name}: must be from 0 to {MAX_AUX_WEIGHT} (got {getattr(self, name)})",
                    (name,),
                )
        if not (self.lr > 0 and self.weight_decay >= 0):
            raise InputError(
                f"lr must be > 0 and weight_decay >= 0 (got {self.lr}, {self.weight_decay})",
                ("lr", "weight_decay"),
            )
        for name in ("queue_size", "positive_window", "cpc_horizon"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise InputError(f"{name}: must be an integer >= 1", (name,))
        if not (self.temperature > 0 and 0 <= self.momentum < 1):
            raise InputError(
                "temperature must be > 0 and momentum in [0, 1)", ("temperature", "momentum")
            )
        if self.boxes not in BOX_SOURCES:
            raise InputError(
                f"boxes: unknown {self.boxes!r}; choose one of: {', '.join(BOX_SOURCES)}",
                ("boxes",),
            )
        if self.memory_format not in MEMORY_FORMATS:
            raise InputError(
                f"memory_format: unknown {self.memory_format!r}; choose one of: "
                f"{', '.join(MEMORY_FORMATS)}",
                ("memory_format",),
            )
        if self.cudnn_algorithms not in CUDNN_ALGORITHMS:
            raise InputError(
                f"cudnn_algorithms: unknown {self.cudnn_algorithms!r}; choose one of: "
                f"{', '.join(CUDNN_ALGORITHMS)}",
                ("cudnn_algorithms",),
            )
        if self.heatmap_store not in HEATMAP_STORES:
            raise InputError(
                f"heatmap_store: unknown {self.heatmap_store!r}; choose one of: "
                f"{', '.join(HEATMAP_STORES)}",
                ("heatmap_store",),
            )
        if self.mask_strategy not in MASKING_STRATEGIES:
            raise InputError(
                f"mask_strategy: unknown {self.mask_strategy!r}; choose one of: "
                f"{', '.join(MASKING_STRATEGIES)}",
                ("mask_strategy",),
            )
        return self

    def model_config(self) -> ModelConfig:
        return ModelConfig(
            width=self.width,
            pose_pool=self.pose_pool,
            pose_crop=self.pose_crop,
            pose_crop_net=self.pose_crop_net,
            pose_head=self.pose_head,
            roi_window_m=self.roi_window_m,
            task_pool=self.task_pool,
            encoder_input=self.encoder_input,
            action_head=self.action_head,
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
        raise InputError(f"out {out}: exists and is not a directory", ("out",))
    if out.is_dir() and any(out.iterdir()):
        if not (out / "last.pt").is_file():
            if not {p.name for p in out.iterdir()} <= set(RUN_FILES):
                raise InputError(
                    f"out {out}: directory is not empty and holds no rfworld run", ("out",)
                )
            for p in out.iterdir():  # an unfinished run without a checkpoint: start it again
                shutil.rmtree(p) if p.is_dir() else p.unlink()
            return False
        if not resume:
            raise InputError(
                f"out {out}: holds a run; pass resume to continue it or use a new directory",
                ("out", "resume"),
            )
        return True
    return False


def channels_last_on(memory_format: str, device: torch.device) -> bool:
    """Whether ``memory_format`` (a TrainConfig value) puts the 3D convolutions in NDHWC on
    ``device``: ``channels_last`` always, ``auto`` on CUDA only."""
    return memory_format == "channels_last" or (memory_format == "auto" and device.type == "cuda")


def _device(name: str) -> torch.device:
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise InputError(f"device {name}: CUDA is not available here; use cpu", ("device",))
    if not (name == "cpu" or name.startswith("cuda")):
        raise InputError(f"device {name}: choose cpu or cuda[:N]", ("device",))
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


def cosine_lr(peak: float, step: int, total_steps: int) -> float:
    """The learning rate of step ``step`` (0-based) of ``total_steps``: ``peak`` falling to 0 as
    half a cosine (``peak`` at step 0; steps past the end keep 0)."""
    frac = min(step / max(total_steps, 1), 1.0)
    return peak * 0.5 * (1.0 + math.cos(math.pi * frac))


def _refuse_other_settings(state: dict, cfg: TrainConfig, kind: str, name: str, out_dir) -> None:
    """Raises InputError unless the checkpoint ``state`` was made by this method or task with
    these settings. Settings added since a run was made read as what they did then; ones that do
    not change this kind of run are not compared."""
    ignored = {"epochs", "memory_format", "cudnn_algorithms", "num_workers", "heatmap_store"} | (
        {"box_gate_m", "pose_pool", "pose_crop", "pose_crop_net", "pose_head"}
        if kind != "pose"
        else {"task_pool"}
    )
    if kind not in TASKS:
        ignored |= {"roi_window_m", "task_pool"}
    if kind != "action":
        ignored |= {"action_head"}
    old = {**_LEGACY_CONFIG, **state["config"]}
    old = {k: v for k, v in old.items() if k not in ignored}
    new = {k: v for k, v in dataclasses.asdict(cfg).items() if k not in ignored}
    changed = sorted(k for k in new if old.get(k) != new[k])
    if changed or state.get("name") != name:
        what = ", ".join(changed) or "the method or task"
        raise InputError(
            f"resume: the run in {out_dir} was made with other {what}", ("resume", *changed)
        )


def _stepper(model: nn.Module, step_loss, place: _Dist, dev: torch.device) -> nn.Module:
    """The module a step calls: ``model``'s loss, under DistributedDataParallel across processes
    (batch norm synchronised on CUDA)."""
    from torch.nn.parallel import DistributedDataParallel

    stepper: nn.Module = _StepModule(model, step_loss)
    if place.world > 1:
        if dev.type == "cuda":
            stepper = nn.SyncBatchNorm.convert_sync_batchnorm(stepper)
        stepper = DistributedDataParallel(
            stepper,
            device_ids=[dev.index] if dev.type == "cuda" else None,
            find_unused_parameters=True,
        )
    return stepper


def _train_step(
    cfg, model, stepper, opt, x, batch, dev, gen, step: int, total_steps: int, autocast
):
    """One optimiser step on ``batch`` (inputs ``x``): the augmentation, the rate of the
    schedule, the loss under autocast, backward, the update and the method's own after-step
    (MoCo's queue and key EMA, BYOL's target EMA); returns the losses."""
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
    if isinstance(model, PretrainingMethod):
        model.after_step((step + 1) / max(1, total_steps))
    return losses


def _run_dataset(data_dir, cfg: TrainConfig, place: _Dist, progress, within, match, people):
    """The run's clips (``_dataset``); under several processes rank 0 builds them first (the
    tracker and its cache), the others after."""
    import torch.distributed as torch_dist

    if place.world > 1 and not place.main:
        torch_dist.barrier()
    ds = _dataset(
        data_dir, cfg.split, cfg, cfg.stride or cfg.clip_len, progress and place.main, within,
        match_people=match, max_people=people,
    )  # fmt: skip
    if place.world > 1 and place.main:
        torch_dist.barrier()
    return ds


def _normalizer(
    state: dict | None, given: dict | None, samples: list[dict], static_removal: str
) -> Normalizer:
    """The input statistics: a resumed run's, else ``given`` (a pretrained encoder's, with the
    static removal it was trained on), else fitted to ``samples`` after ``static_removal``."""
    if state is not None:
        return Normalizer(**state["normalizer"])
    if given is not None:
        return Normalizer(**given)
    return Normalizer.fit(samples, static_removal)


def _sampler(ds, place: _Dist, seed: int):
    """The epochs' clip order: this process's shard under several processes, else seeded."""
    from torch.utils.data.distributed import DistributedSampler

    if place.world > 1:
        return DistributedSampler(ds, place.world, place.rank, shuffle=True, seed=seed)
    return EpochSampler(len(ds), seed)


def _save_epoch(out: Path, state: dict, history: list[dict], validated: bool) -> None:
    """Writes ``last.pt``, and ``best.pt`` when this epoch's validation error is the run's best."""
    save_checkpoint(out / "last.pt", state)
    if validated and history[-1]["val_error"] <= min(h["val_error"] for h in history):
        save_checkpoint(out / "best.pt", state)


@dataclass(frozen=True)
class RunHooks:
    """What a run of :func:`_fit` trains.

    Attributes:
      build: ``build(grids, samples)``: the model, from the views' grids and a few clips.
      step_loss: ``step_loss(model, x, batch, dev, gen)``: the step's losses {name: tensor},
        ``"loss"`` the one minimised.
      trainable: ``trainable(model)``: the parameters to train (those that require gradients).
      extra_state: kept in every checkpoint.
      validate: None, or ``validate(model, normalizer, dev)``: the model's scores after each epoch
        ({"val_error": lower is better, ...}, kept in the epoch's history); the checkpoint of the
        best epoch so far is also written as ``RUN/best.pt``.
      run_stats: None, or ``run_stats()``: a dict added to the metrics under ``"run_stats"`` (e.g.
        a feature cache's counters).
      feature_cache: None, or the frozen encoder's ``FeatureCache`` that ``step_loss`` reads: once
        it holds the features of every training clip after an epoch, the later epochs read the
        clips without their heatmaps (the same batches in the same order; ``step_loss`` gets
        ``x = {}``).
    """

    build: Callable
    step_loss: Callable
    trainable: Callable = nn.Module.parameters
    extra_state: dict = dataclasses.field(default_factory=dict)
    validate: Callable | None = None
    run_stats: Callable | None = None
    feature_cache: object | None = None


def _fit(
    kind: str,
    name: str,
    data_dir: str | Path,
    out_dir: str | Path,
    cfg: TrainConfig,
    device: str,
    resume: bool,
    progress: bool,
    hooks: RunHooks,
    within: list[str] | None = None,
    normalizer: dict | None = None,
    max_people: int = 1,
) -> dict | None:
    """The shared epoch loop with checkpoints, logs, metrics and resume.

    ``hooks`` say what is trained (:class:`RunHooks`). The metrics (``RUN/metrics.json``) hold
    each epoch's losses and scores and its training and validation seconds in this process
    (``epoch_seconds``; held maps: ``loading.batch_stream``). ``normalizer`` is the input statistics to use
    instead of fitting them (a pretrained encoder's: frozen features are only meaningful on the
    inputs they were trained on).

    Under ``torchrun --nproc-per-node N`` every process trains on its shard of the clips (batch
    size per process), gradients are averaged by DistributedDataParallel (batch norm synchronised on
    CUDA), contrastive negatives are gathered across processes, and rank 0 alone writes; the other
    ranks return None. On CUDA the steps run under bf16 autocast. Logs: ``RUN/log.jsonl`` (one line
    per step, the losses averaged over the processes, so the global batch's) and TensorBoard
    scalars under ``RUN/tb`` when TensorBoard is installed.
    """
    import torch.distributed as torch_dist

    cfg = cfg.validated()
    _refuse_augmented_cache(cfg, hooks.feature_cache)
    dev, place = _run_device(device, cfg)
    resuming = (
        check_run_dir(out_dir, resume) if place.main else (Path(out_dir) / "last.pt").is_file()
    )
    manifest = read_manifest(data_dir)
    grids = manifest_grids(manifest)
    ds = _run_dataset(data_dir, cfg, place, progress, within, kind != "pretrain", max_people)
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)  # noqa: NPY002 - seeds code that uses the global RNG
    state = load_checkpoint(Path(out_dir) / "last.pt") if resuming else None
    if state is not None:
        _refuse_other_settings(state, cfg, kind, name, out_dir)
    samples = [ds[i] for i in range(min(len(ds), 8))]
    normalizer = _normalizer(state, normalizer, samples, cfg.static_removal)
    model, opt = _model_and_optimizer(hooks.build(grids, samples), hooks.trainable, cfg, dev)
    start_epoch, step, history = _restore(state, model, opt)
    stepper = _stepper(model, hooks.step_loss, place, dev)
    out = Path(out_dir)
    if place.main:
        out.mkdir(parents=True, exist_ok=True)
    gen = torch.Generator().manual_seed(cfg.seed + 7 + 1000 * place.rank)
    if state is not None and place.main:
        gen.set_state(state["mask_rng"])
    autocast = _autocast(dev)
    board = tensorboard(out) if place.main else None
    sampler = _sampler(ds, place, cfg.seed)
    run_batches = RunBatches(
        sampler, cfg.batch_size, start_epoch, cfg.epochs, cfg.clip_jitter, cfg.seed
    )
    batch_iter, held = batch_stream(ds, cfg, run_batches, dev, progress and place.main)
    per_epoch = run_batches.per_epoch
    total_steps = cfg.epochs * per_epoch
    t0 = time.perf_counter()
    clips_seen = 0
    epoch_seconds: list[dict] = []
    heatmap_free = False  # the loader has switched to items without heatmaps
    record = run_record(
        name, len(ds), cfg, per_epoch, start_epoch, progress, place, dev, out, board
    )
    bar = record.bar
    first_step = step
    for epoch in range(start_epoch, cfg.epochs):
        model.train()
        epoch_t0 = time.perf_counter()
        bar.set_description(f"{name} epoch {epoch + 1}/{cfg.epochs}")
        with record.epoch(epoch):
            for batch in itertools.islice(batch_iter, per_epoch):
                x = {} if heatmap_free else normalizer(batch, dev)
                losses = _train_step(
                    cfg, model, stepper, opt, x, batch, dev, gen, step, total_steps, autocast
                )
                step += 1
                clips_seen += len(batch["sequence"]) * place.world
                vals = _global_mean({k: v.detach() for k, v in losses.items()}, place.world)
                record.step(step, step - first_step, vals, opt.param_groups[0]["lr"])
        history.append({"epoch": epoch + 1, **record.means()})
        epoch_seconds.append({"epoch": epoch + 1, "train_s": time.perf_counter() - epoch_t0})
        if place.main:
            if hooks.validate is not None:
                val_t0 = time.perf_counter()
                history[-1].update(hooks.validate(model, normalizer, dev))
                epoch_seconds[-1]["val_s"] = time.perf_counter() - val_t0
            state = _checkpoint_state(kind, name, cfg, model, opt, epoch + 1, step, history, gen)
            state |= {"normalizer": normalizer.state(), "grids": manifest["grids"],
                      "world_size": place.world, **hooks.extra_state}  # fmt: skip
            _save_epoch(out, state, history, hooks.validate is not None)
        if place.world > 1:
            torch_dist.barrier()
        if (
            hooks.feature_cache is not None
            and not heatmap_free
            and len(hooks.feature_cache) >= len(ds)
        ):
            batch_iter, heatmap_free = _without_heatmaps(ds, cfg, sampler, epoch + 1, dev), True
    bar.close()
    elapsed = time.perf_counter() - t0
    if board is not None:
        board.close()
    if place.world > 1:
        torch_dist.destroy_process_group()
    if not place.main:
        return None
    metrics = {
        "kind": kind, "name": name, "config": dataclasses.asdict(cfg), "data": str(data_dir),
        "epochs": history, "final_loss": history[-1]["loss"] if history else None,
        "clips_per_s": clips_seen / elapsed if clips_seen else None, "device": str(dev),
        "world_size": place.world, "epoch_seconds": epoch_seconds, **held,
        **({"run_stats": hooks.run_stats()} if hooks.run_stats is not None else {}),
    }  # fmt: skip
    return _write_metrics(out, metrics, validated=hooks.validate is not None)


def _checkpoint_state(kind, name, cfg, model, opt, epoch, step, history, gen) -> dict:
    """The run's state after ``epoch`` epochs (``step`` steps): what a checkpoint resumes from."""
    return {
        "kind": kind, "name": name, "config": dataclasses.asdict(cfg),
        "model_config": cfg.model_config().to_dict(), "model": model.state_dict(),
        "optimizer": opt.state_dict(), "scheduler": None, "epoch": epoch, "step": step,
        "history": history, "rng": rng_state(), "mask_rng": gen.get_state(),
    }  # fmt: skip


def _write_metrics(out: Path, metrics: dict, validated: bool) -> dict:
    """``metrics`` (with the best epoch where epochs were validated) as ``out/metrics.json``."""
    if validated and metrics["epochs"]:
        metrics["best_epoch"] = min(metrics["epochs"], key=lambda h: h["val_error"])["epoch"]
    atomic_write_json(out / "metrics.json", metrics)
    return metrics


def _refuse_augmented_cache(cfg: TrainConfig, feature_cache) -> None:
    """Raises InputError for an augmentation (or clip jitter) under a frozen encoder's feature
    cache."""
    if cfg.augment != "none" and feature_cache is not None:
        raise InputError(
            f"augment {cfg.augment}: changes the encoder's inputs, whose features a frozen "
            "encoder's cache holds; use setting finetune or augment none",
            ("augment", "setting", "augment"),
        )
    if cfg.clip_jitter and feature_cache is not None:
        raise InputError(
            f"clip_jitter {cfg.clip_jitter}: moves the clips whose features a frozen encoder's "
            "cache holds; use setting finetune or clip_jitter 0",
            ("clip_jitter", "setting", "clip_jitter"),
        )


def _autocast(dev: torch.device):
    """The context a step runs in: bf16 autocast on CUDA, none elsewhere."""
    if dev.type == "cuda":
        return lambda: torch.autocast("cuda", dtype=torch.bfloat16)
    return contextlib.nullcontext


def _without_heatmaps(ds, cfg: TrainConfig, sampler, first_epoch: int, dev: torch.device):
    """An iterator over the batches of epochs ``first_epoch`` on, read without their heatmaps
    (a frozen encoder's cache holds every clip's features). Its own generator: a new iterator
    leaves the global RNG (training's) alone."""
    rest = RunBatches(sampler, cfg.batch_size, first_epoch, cfg.epochs)
    return iter(_loader(ds.without_heatmaps(), cfg, rest, dev.type == "cuda", torch.Generator()))


def _run_device(device: str, cfg: TrainConfig) -> tuple[torch.device, _Dist]:
    """The run's device (under torchrun, this process's card) and its place among the
    processes; cuDNN's algorithm search as ``cfg`` asks."""
    dev = _device(device)
    place = _distributed(dev)
    if dev.type == "cuda" and place.world > 1:
        dev = torch.device("cuda", place.local_rank)
    if dev.type == "cuda":
        torch.backends.cudnn.benchmark = cfg.cudnn_algorithms == "search"
    return dev, place


def _model_and_optimizer(model: nn.Module, trainable, cfg: TrainConfig, dev: torch.device):
    """``model`` on ``dev`` (channels-last where ``cfg`` asks) and Adam over its trainable
    parameters that require gradients."""
    model = model.to(dev)
    if channels_last_on(cfg.memory_format, dev):
        to_channels_last(model)
    params = [p for p in trainable(model) if p.requires_grad]
    return model, torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay)


def _restore(state: dict | None, model: nn.Module, opt) -> tuple[int, int, list[dict]]:
    """(first epoch, step, history) of a run: a checkpoint's ``state`` loaded into the model, the
    optimiser and the global RNGs, or a fresh start."""
    if state is None:
        return 0, 0, []
    model.load_state_dict(state["model"])
    opt.load_state_dict(state["optimizer"])
    set_rng_state(state["rng"])
    return state["epoch"], state["step"], list(state["history"])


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
        raise InputError(
            f"method: unknown {method!r}; choose one of: {', '.join(METHODS)}", ("method",)
        )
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
        RunHooks(
            build=lambda grids, samples: METHODS[method](
                cfg.validated().model_config(), mask, cfg.contrastive_config()
            ),
            step_loss=step_loss,
        ),
    )
