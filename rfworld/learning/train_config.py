"""A run's settings (``TrainConfig``): optimisation, data, model and method settings, checked
in one place (``TrainConfig.validated``, errors naming the fields), and the settings' allowed
values."""

from __future__ import annotations

from dataclasses import dataclass

from rfworld.errors import InputError
from rfworld.learning.augment import AUGMENTATIONS
from rfworld.learning.contrastive import ContrastiveConfig
from rfworld.learning.inputs import STATIC_REMOVALS
from rfworld.learning.masking import MASKING_STRATEGIES
from rfworld.learning.model import (
    ACTION_HEADS,
    CROP_NETS,
    ENCODER_INPUTS,
    POSE_HEADS,
    ModelConfig,
)
from rfworld.learning.resident import HEATMAP_STORES

# TrainConfig fields added after runs were made, with the value that reproduces those runs.
LEGACY_CONFIG = {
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


CHOICES = {
    "pose_head": POSE_HEADS,
    "pose_crop_net": CROP_NETS,
    "augment": AUGMENTATIONS,
    "lr_schedule": LR_SCHEDULES,
    "encoder_input": ENCODER_INPUTS,
    "action_head": ACTION_HEADS,
    "static_removal": STATIC_REMOVALS,
    "boxes": BOX_SOURCES,
    "memory_format": MEMORY_FORMATS,
    "cudnn_algorithms": CUDNN_ALGORITHMS,
    "heatmap_store": HEATMAP_STORES,
    "mask_strategy": MASKING_STRATEGIES,
}
"""The ``TrainConfig`` fields that take one of a few names, with the names allowed."""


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
        ``rfworld.learning.resident``; the workers read labels only; under torchrun each process
        holds the whole split). The same maps bit for bit: a speed setting, and a run may resume
        with the other.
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
        for name, allowed in CHOICES.items():
            value = getattr(self, name)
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
