"""Training: the loop every run shares (``_fit``: loader, DDP, bf16, checkpoints, resume, logs)
and TGUL pretraining (``train --method``); a run's settings (``TrainConfig``) are in
``rfworld.learning.train_config``, the tasks that use the loop in ``rfworld.learning.tasks``.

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
from rfworld.learning.augment import mirror_clips
from rfworld.learning.checkpoint import load_checkpoint, rng_state, save_checkpoint, set_rng_state
from rfworld.learning.inputs import (
    Normalizer,
    person_boxes,
)
from rfworld.learning.loading import EpochSampler, RunBatches, _dataset, _loader, batch_stream
from rfworld.learning.method_base import PretrainingMethod
from rfworld.learning.methods import METHODS, MaskConfig
from rfworld.learning.model import (
    to_channels_last,
)
from rfworld.learning.run_log import run_record, tensorboard
from rfworld.learning.train_config import LEGACY_CONFIG, TASKS, TrainConfig

SETTINGS = ("fixed", "finetune")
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
    old = {**LEGACY_CONFIG, **state["config"]}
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
    (``epoch_seconds``; held maps: ``loading.batch_stream``). ``normalizer`` is the input
    statistics to use instead of fitting them (a pretrained encoder's: frozen features are only
    meaningful on the inputs they were trained on).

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
