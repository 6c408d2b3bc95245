"""The RF feature network (spatio-temporal residual encoder over both views), ROI cropping, the
inpainting decoder and the pose head (TGUL, Li et al. WACV 2022, sections 4-5; RF-Pose 3D lineage).

Shapes: B clips, T frames, C channels; horizontal maps [B, T, Dh, A], vertical [B, T, Dv, E].
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from torch import nn

from rfworld.datasets.schema import VIEWS, GridSpec
from rfworld.learning.heatmap_head import HeatmapPoseHead
from rfworld.learning.inputs import has_box, window_boxes
from rfworld.learning.roi_align import roi_align


@dataclass(frozen=True)
class ModelConfig:
    """Network sizes.

    Attributes:
      width: channels of the first stage; later stages double up to ``4 * width``.
      encoder_blocks: residual blocks in each view's encoder (the paper: 9).
      decoder_blocks: residual blocks in the decoder (the paper: 3).
      roi_size: ROI Align output bins per axis on the feature maps.
      target_size: ROI size [pixels] of the reconstructed input crop.
      pose_pool: bins per axis the pose head keeps of each view's ROI features (average pooling
        of the ``roi_size`` bins; ``roi_size`` keeps them all: where in its box the body is).
      pose_crop: 0, or the pose head also reads an N x N crop of each view's input heatmap at the
        box (ROI Align on the normalised input, before the encoder's 4x downsampling: a person
        spans only a few input pixels, about one feature pixel on lowres), through a small
        convolutional network per view; with ``roi_window_m`` the crop covers the window.
      pose_crop_net: how the pose head reads the input crops: ``conv`` (``InputCropNet``: two
        convolutions pooled to 2 x 2 per view) or ``flat`` (``FlatCrop``: every crop value
        itself, standardised; the input at full resolution, nothing pooled away).
      pose_head: ``frame`` (each frame's keypoints from its own ROI features), ``temporal``
        (dilated temporal convolutions over the whole clip's ROI features and the box track, so
        a frame's keypoints can use seconds of context: which way the person walked, what the
        limbs did; see ``TemporalPoseHead``) or ``heatmap`` (per-view keypoint heatmaps at the
        input's resolution read out by soft-argmax; ``rfworld.learning.heatmap_head``).
      roi_window_m: 0 (each ROI is the person's box, resampled to ``roi_size`` bins: the body's
        size and shape normalised away), or the side [m] of a square window centred on the box
        in each view that every ROI covers instead (a fixed metric scale: the body's height,
        width and place in the window stay visible to the heads).
      task_pool: ROI bins per axis the action and re-ID heads keep of each view's features (1:
        the mean over the ROI; more keep where in it the features lie: standing or lying).
      action_head: the action model's temporal decoder over each person's frame features:
        ``temporal`` (the pose head's residual stack of dilated convolutions,
        ``TEMPORAL_DILATIONS``: 31 frames on each side beyond the encoder's own reach) or
        ``local`` (a 5-frame convolution: about 0.1 s beyond the encoder's own reach; what
        models saved before the field existed have, ``from_dict``).
      encoder_input: what each task model's encoder reads: ``map`` (each view's whole map; the
        heads crop its features at the boxes, as TGUL does) or ``window`` (each person's
        ``roi_window_m`` square of each view's map, resampled at the input's finest pixel
        (``window_pixels``) and following the box frame by frame: the encoder sees only the
        person, centred, for a fraction of the cost; needs ``roi_window_m`` > 0).
    """

    width: int = 16
    encoder_blocks: int = 9
    decoder_blocks: int = 3
    roi_size: int = 6
    target_size: int = 12
    pose_pool: int = 2
    pose_crop: int = 0
    pose_crop_net: str = "conv"
    pose_head: str = "frame"
    roi_window_m: float = 0.0
    task_pool: int = 1
    encoder_input: str = "map"
    action_head: str = "temporal"

    @property
    def temporal_reach(self) -> int:
        """Frames on each side that one output frame of the encoder sees: the stem's 3-frame
        convolution (1) and two 3-frame convolutions per residual block (2 each)."""
        return 1 + 2 * self.encoder_blocks

    @property
    def pose_reads_input(self) -> bool:
        """Whether the pose head reads the input heatmaps besides the encoder's features."""
        return self.pose_crop > 0 or self.pose_head == "heatmap" or self.encoder_input == "window"

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, saved: dict) -> ModelConfig:
        """The config ``to_dict`` wrote, fields it lacks read as what models had before them."""
        return cls(**{**_SAVED_BEFORE, **saved})


_SAVED_BEFORE = {"action_head": "local"}
"""ModelConfig fields added after models were saved, with the value those models have."""


class ResBlock3d(nn.Module):
    """Two 3x3x3 convolutions with batch norm and a skip; ``stride`` downsamples space only."""

    def __init__(self, cin: int, cout: int, spatial_stride: int = 1):
        super().__init__()
        st = (1, spatial_stride, spatial_stride)
        self.body = nn.Sequential(
            nn.Conv3d(cin, cout, 3, stride=st, padding=1, bias=False),
            nn.BatchNorm3d(cout),
            nn.ReLU(inplace=True),
            nn.Conv3d(cout, cout, 3, padding=1, bias=False),
            nn.BatchNorm3d(cout),
        )
        self.skip = (
            nn.Identity()
            if cin == cout and spatial_stride == 1
            else nn.Sequential(nn.Conv3d(cin, cout, 1, stride=st, bias=False), nn.BatchNorm3d(cout))
        )
        self.act = nn.ReLU(inplace=True)

    def forward(self, x):
        return self.act(self.body(x) + self.skip(x))


class ResBlock2d(nn.Module):
    """Two 3x3 convolutions with batch norm and a skip."""

    def __init__(self, channels: int):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(channels, channels, 3, padding=1, bias=False),
            nn.BatchNorm2d(channels),
            nn.ReLU(inplace=True),
            nn.Conv2d(channels, channels, 3, padding=1, bias=False),
            nn.BatchNorm2d(channels),
        )
        self.act = nn.ReLU(inplace=True)

    def forward(self, x):
        return self.act(self.body(x) + x)


FEATURE_STRIDE = 4
"""Input pixels per feature pixel (two stride-2 stages)."""

ENCODER_INPUTS = ("map", "window")


def window_pixels(grids: dict[str, GridSpec], window_m: float) -> int:
    """Side [pixels] of the crops that sample a ``window_m`` [m] square at the finest pixel of
    any view's grid, rounded up to a multiple of ``FEATURE_STRIDE``.

    Raises:
      ValueError: a window of 0 or less.
    """
    if not window_m > 0:
        raise ValueError(f"a window crop needs a window side > 0 [m] (got {window_m})")
    finest = min(min(g.pixel_size_m()) for g in grids.values())
    return FEATURE_STRIDE * math.ceil(window_m / finest / FEATURE_STRIDE - 1e-9)


class ViewEncoder(nn.Module):
    """Residual 3D-conv stack over one view: [B, T, H, W] -> [B, C, T, H/4, W/4].

    Blocks at one third and two thirds of the depth halve the spatial size and double the width;
    time keeps full resolution (an output frame sees ``ModelConfig.temporal_reach`` frames on each
    side).
    """

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        n = cfg.encoder_blocks
        down = {n // 3, 2 * n // 3}
        layers: list[nn.Module] = []
        c = cfg.width
        self.stem = nn.Sequential(
            nn.Conv3d(1, c, 3, padding=1, bias=False), nn.BatchNorm3d(c), nn.ReLU(inplace=True)
        )
        for i in range(n):
            if i in down:
                layers.append(ResBlock3d(c, 2 * c, spatial_stride=2))
                c *= 2
            else:
                layers.append(ResBlock3d(c, c))
        self.blocks = nn.Sequential(*layers)
        self.out_channels = c

    def forward(self, x):
        return self.blocks(self.stem(x[:, None]))


def to_channels_last(model: nn.Module) -> nn.Module:
    """``model`` (in place) with its 3D-convolution weights and every view encoder's activations
    in channels-last (NDHWC) layout: the stem's output is converted, the later layers keep it.
    The same arithmetic in another memory order (for faster convolution kernels on GPUs)."""
    for m in model.modules():
        if isinstance(m, nn.Conv3d):
            m.to(memory_format=torch.channels_last_3d)
        if isinstance(m, ViewEncoder):
            m.stem.register_forward_hook(
                lambda _m, _i, out: out.contiguous(memory_format=torch.channels_last_3d)
            )
    return model


class RadarEncoder(nn.Module):
    """Both views' encoders; returns {view: [B, C, T, h, w]}."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.views = nn.ModuleDict({v: ViewEncoder(cfg) for v in VIEWS})
        self.out_channels = self.views["horizontal"].out_channels

    def forward(self, inputs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {v: self.views[v](inputs[v]) for v in VIEWS}


def crop_rois(
    features: torch.Tensor, boxes: torch.Tensor, size: int, spatial_scale: float
) -> torch.Tensor:
    """Per-frame ROI Align: features [B, C, T, h, w], boxes [B, T, 4] -> [B, T, C, size, size]."""
    b, c, t, h, w = features.shape
    flat = features.permute(0, 2, 1, 3, 4).reshape(b * t, c, h, w)
    out = roi_align(flat, boxes.reshape(b * t, 4), (size, size), spatial_scale)
    return out.reshape(b, t, c, size, size)


def check_window_grids(grids: dict | None, window_m: float) -> None:
    """Raises ValueError for a fixed ROI window (``window_m`` > 0) without the views' grids."""
    if window_m > 0 and grids is None:
        raise ValueError("a fixed ROI window needs the views' grids")


def roi_boxes(
    boxes: dict[str, torch.Tensor], grids: dict[str, GridSpec] | None, window_m: float
) -> dict[str, torch.Tensor]:
    """The ROIs {view: [..., 4]} [pixels] the heads read at boxes {view: [..., 4]}: the boxes
    themselves (``window_m`` 0) or the ``window_m`` squares [m] centred on them.

    Raises:
      ValueError: a window without the views' grids.
    """
    if window_m <= 0:
        return boxes
    check_window_grids(grids, window_m)
    return {v: window_boxes(b, grids[v], window_m) for v, b in boxes.items()}


def encode_windows(
    encoder: nn.Module,
    maps: dict[str, torch.Tensor],
    boxes: dict[str, torch.Tensor],
    grids: dict[str, GridSpec],
    window_m: float,
    window_px: int,
) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor], dict[str, torch.Tensor]]:
    """The encoder on each person's windows: maps {view: [N, T, H, W]} and boxes {view: [N, T,
    4]} [pixels] of N person-clips -> (features {view: [N, C, T, h, w]} of the ``window_px``
    crops of the ``window_m`` [m] squares around the boxes, the ROIs {view: [N, T, 4]} [crop
    pixels] that cover each whole crop, the windows {view: [N, T, 4]} [map pixels])."""
    at = roi_boxes(boxes, grids, window_m)
    crops = {v: crop_rois(maps[v][:, None], at[v], window_px, 1.0)[:, :, 0] for v in VIEWS}
    whole = at["horizontal"].new_tensor([0.0, 0.0, window_px, window_px])
    return encoder(crops), {v: whole.expand(at[v].shape) for v in VIEWS}, at


def pack_people(
    x: dict[str, torch.Tensor], boxes: dict[str, torch.Tensor], person_clips, tail: tuple
) -> torch.Tensor:
    """``person_clips(maps {view: [N, T, H, W]}, boxes {view: [N, T, 4]}) -> [N, *tail]`` run
    once over the N person-clips of maps x {view: [B, T, H, W]} and boxes {view: [B, T, P, 4]}
    that have a box in some frame (the people of a batch packed into one encoder pass); returns
    [B, P, *tail], zeros for the person-clips without a box."""
    b, t, p = boxes["horizontal"].shape[:3]
    flat = {v: bx.transpose(1, 2).reshape(b * p, t, 4) for v, bx in boxes.items()}
    rows = has_box(flat).any(1).nonzero()[:, 0]
    if not len(rows):  # nobody in the batch: no encoder pass
        return x["horizontal"].new_zeros((b, p, *tail))
    maps = {v: x[v][rows // p] for v in VIEWS}
    out = person_clips(maps, {v: f[rows] for v, f in flat.items()})
    return out.new_zeros((b * p, *out.shape[1:])).index_copy(0, rows, out).view(b, p, *tail)


def per_person(boxes: dict[str, torch.Tensor], one_person, axis: int | None = None) -> torch.Tensor:
    """Runs ``one_person({view: [B, T, 4]})`` for every person of boxes {view: [B, T, P, 4]} and
    stacks the results on a new person axis: ``axis``, or by default 2 for per-frame results
    [B, T, ...], else 1."""
    people = boxes["horizontal"].shape[2]
    out = [one_person({v: b[:, :, k] for v, b in boxes.items()}) for k in range(people)]
    return torch.stack(out, axis if axis is not None else 2 if out[0].dim() >= 3 else 1)


class RoiDecoder(nn.Module):
    """Spatial deconvolution decoder: ROI features [N, C, r, r] -> ROI of the input [N, 1, 2r, 2r]."""

    def __init__(self, cfg: ModelConfig, in_channels: int):
        super().__init__()
        c = in_channels
        self.blocks = nn.Sequential(*[ResBlock2d(c) for _ in range(cfg.decoder_blocks)])
        self.up = nn.Sequential(
            nn.ConvTranspose2d(c, c // 2, 4, stride=2, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(c // 2, 1, 3, padding=1),
        )

    def forward(self, x):
        return self.up(self.blocks(x))


class PoseHead(nn.Module):
    """Task sub-network: both views' ROI features of a frame -> 14 keypoint offsets [m] from the
    box anchor, via one residual block per view, pooling and an MLP."""

    def __init__(self, cfg: ModelConfig, in_channels: int, num_keypoints: int = 14):
        super().__init__()
        self.num_keypoints = num_keypoints
        self.per_view = nn.ModuleDict({v: ResBlock2d(in_channels) for v in VIEWS})
        self.crops = nn.ModuleDict({v: crop_net(cfg) for v in VIEWS}) if cfg.pose_crop > 0 else None
        feat = self.frame_features(cfg, in_channels)
        self.mlp = nn.Sequential(
            nn.Linear(feat, 256), nn.ReLU(inplace=True), nn.Linear(256, num_keypoints * 3)
        )
        self.pool = nn.AdaptiveAvgPool2d(cfg.pose_pool)

    @property
    def output_layer(self) -> nn.Linear:
        """The last layer, whose outputs are the 14 x 3 offsets."""
        return self.mlp[-1]

    def init_mean_offset(self, offset_m: torch.Tensor) -> None:
        """Starts the head at the mean pose: output weights 0, bias = mean offset [14, 3] [m]."""
        with torch.no_grad():
            self.output_layer.weight.zero_()
            self.output_layer.bias.copy_(offset_m.reshape(-1))

    def frame_features(self, cfg: ModelConfig, in_channels: int) -> int:
        """Length of one frame's feature vector: pooled ROI features and input crops' codes."""
        crops = 2 * crop_features(cfg) if cfg.pose_crop > 0 else 0
        return 2 * in_channels * cfg.pose_pool**2 + crops

    def per_frame(self, rois: dict[str, torch.Tensor], crops: dict | None) -> torch.Tensor:
        """[B * T, F] features of each frame: rois {view: [B * T, C, r, r]}, crops {view:
        [B * T, 1, N, N]} (or None when the head reads none)."""
        parts = [self.pool(self.per_view[v](rois[v])).flatten(1) for v in VIEWS]
        if self.crops is not None:
            if crops is None:
                raise ValueError("this pose head reads input crops: pass them")
            parts += [self.crops[v](crops[v]) for v in VIEWS]
        return torch.cat(parts, 1)

    def decode(self, frames: torch.Tensor, track_m: torch.Tensor | None) -> torch.Tensor:
        """[B * T, F] frame features -> [B * T, 14 * 3] offsets [m] (``track_m`` unused)."""
        return self.mlp(frames)

    def forward(
        self,
        rois: dict[str, torch.Tensor],
        track_m: torch.Tensor | None = None,
        crops: dict[str, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """rois {view: [B * T, C, r, r]}, the box track [B, T, 7] (``box_track``) and the input
        crops (with ``pose_crop``) -> [B * T, 14, 3] offsets [m]."""
        frames = self.per_frame(rois, crops)
        return self.decode(frames, track_m).reshape(-1, self.num_keypoints, 3)


class InputCropNet(nn.Module):
    """A view's input crop [N, 1, n, n] -> [N, 128]: two 3x3 convolutions (the second of stride
    2) and average pooling to 2 x 2."""

    OUT_FEATURES = 128

    def __init__(self, channels: int = 32):
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(1, channels // 2, 3, padding=1, bias=False),
            nn.BatchNorm2d(channels // 2),
            nn.ReLU(inplace=True),
            nn.Conv2d(channels // 2, channels, 3, stride=2, padding=1, bias=False),
            nn.BatchNorm2d(channels),
            nn.ReLU(inplace=True),
            nn.AdaptiveAvgPool2d(2),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).flatten(1)


class FlatCrop(nn.Module):
    """A view's input crop [N, 1, n, n] -> [N, n * n]: the crop's values, each standardised by a
    batch norm (what a linear probe of the maps reads: no pooling, no learned filters)."""

    def __init__(self, side: int):
        super().__init__()
        self.norm = nn.BatchNorm1d(side * side)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.norm(x.flatten(1))


CROP_NETS = ("conv", "flat")


def crop_net(cfg: ModelConfig) -> nn.Module:
    """The per-view network that reads the pose head's input crop (``cfg.pose_crop_net``).

    Raises:
      ValueError: an unknown crop network.
    """
    if cfg.pose_crop_net not in CROP_NETS:
        raise ValueError(
            f"pose_crop_net: unknown {cfg.pose_crop_net!r}; choose one of: {', '.join(CROP_NETS)}"
        )
    return FlatCrop(cfg.pose_crop) if cfg.pose_crop_net == "flat" else InputCropNet()


def crop_features(cfg: ModelConfig) -> int:
    """Length of one view's crop code (``crop_net``'s output)."""
    return cfg.pose_crop**2 if cfg.pose_crop_net == "flat" else InputCropNet.OUT_FEATURES


POSE_HEADS = ("frame", "temporal", "heatmap")
ACTION_HEADS = ("local", "temporal")

TEMPORAL_DILATIONS = (1, 2, 4, 8, 16)
"""Dilations of the temporal head's 3-tap convolutions: 1 + 2 + 4 + 8 + 16 = 31 frames of
context on each side of a frame (about 1 s at 30 frames/s; 63 frames in all), on top of the
encoder's own reach (``ModelConfig.temporal_reach``, 19 frames a side at the default depth)."""


def dilated_stack(hidden: int) -> nn.ModuleList:
    """The residual layers of a dilated temporal decoder: one 3-tap convolution, batch norm and
    ReLU of ``hidden`` channels per dilation of ``TEMPORAL_DILATIONS`` (run by
    ``run_dilated``)."""
    return nn.ModuleList(
        nn.Sequential(
            nn.Conv1d(hidden, hidden, 3, padding=d, dilation=d),
            nn.BatchNorm1d(hidden),
            nn.ReLU(inplace=True),
        )
        for d in TEMPORAL_DILATIONS
    )


def run_dilated(layers: nn.ModuleList, h: torch.Tensor) -> torch.Tensor:
    """[N, hidden, T] through ``dilated_stack``'s layers, each added to its input."""
    for layer in layers:
        h = h + layer(h)
    return h


class DilatedDecoder(nn.Module):
    """[N, features, T] -> [N, outputs, T]: a 1 x 1 convolution to ``hidden`` channels, the
    residual dilated stack (``dilated_stack``) and a 1 x 1 convolution out. Not causal: a frame
    sees ``sum(TEMPORAL_DILATIONS)`` frames on each side."""

    def __init__(self, features: int, outputs: int, hidden: int = 256):
        super().__init__()
        self.inp = nn.Conv1d(features, hidden, 1)
        self.temporal = dilated_stack(hidden)
        self.out = nn.Conv1d(hidden, outputs, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(run_dilated(self.temporal, self.inp(x)))


class TemporalPoseHead(PoseHead):
    """Task sub-network over a clip: each frame's pooled ROI features of both views and the box
    track (the box anchor relative to the clip's mean anchor [m], its frame-to-frame step [m] and
    whether the frame has a box) -> a residual stack of dilated temporal convolutions -> 14
    keypoint offsets [m] per frame. Not causal: a frame sees the clip before and after it."""

    TRACK_FEATURES = 7

    def __init__(self, cfg: ModelConfig, in_channels: int, num_keypoints: int = 14, hidden=256):
        super().__init__(cfg, in_channels, num_keypoints)
        del self.mlp  # the frame head's; this head decodes through time instead
        feat = self.frame_features(cfg, in_channels) + self.TRACK_FEATURES
        self.inp = nn.Conv1d(feat, hidden, 1)
        self.temporal = dilated_stack(hidden)
        self.out = nn.Linear(hidden, num_keypoints * 3)

    @property
    def output_layer(self) -> nn.Linear:
        return self.out

    def decode(self, frames: torch.Tensor, track_m: torch.Tensor | None) -> torch.Tensor:
        """[B * T, F] frame features and the track [B, T, 7] -> [B * T, 14 * 3] offsets [m]."""
        if track_m is None:
            raise ValueError("the temporal pose head needs the box track [B, T, 7]")
        b, t = track_m.shape[:2]
        x = torch.cat([frames.view(b, t, -1), track_m.to(frames.dtype)], -1)
        h = run_dilated(self.temporal, self.inp(x.transpose(1, 2)))
        return self.out(h.transpose(1, 2)).reshape(b * t, -1)


def box_track(anchor_m: torch.Tensor, boxed: torch.Tensor) -> torch.Tensor:
    """[B, T, 7] track features of box anchors [B, T, 3] [m] with ``boxed`` [B, T] bool: the
    anchor minus the clip's mean anchor over boxed frames [m], the step from the previous boxed
    frame [m] (0 at the first and where either frame has no box), and the box flag; 0 without
    a box."""
    w = boxed.to(anchor_m.dtype)[..., None]
    mean = (anchor_m * w).sum(1, keepdim=True) / w.sum(1, keepdim=True).clamp_min(1.0)
    rel = (anchor_m - mean) * w
    step = torch.zeros_like(rel)
    step[:, 1:] = (rel[:, 1:] - rel[:, :-1]) * w[:, 1:] * w[:, :-1]
    return torch.cat([rel, step, w], -1)


def pose_head(cfg: ModelConfig, in_channels: int, grids: dict | None = None) -> nn.Module:
    """The pose head ``cfg.pose_head`` names (``heatmap`` needs the views' ``GridSpec`` grids).

    Raises:
      ValueError: an unknown head, or ``heatmap`` without grids.
    """
    if cfg.pose_head not in POSE_HEADS:
        raise ValueError(
            f"pose head: unknown {cfg.pose_head!r}; choose one of: {', '.join(POSE_HEADS)}"
        )
    if cfg.pose_head == "heatmap":
        if grids is None:
            raise ValueError("the heatmap pose head needs the views' grids")
        return HeatmapPoseHead(in_channels, grids)
    return (TemporalPoseHead if cfg.pose_head == "temporal" else PoseHead)(cfg, in_channels)
