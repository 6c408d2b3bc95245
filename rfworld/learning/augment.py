"""Training augmentation that the radar's own symmetry makes exact: the left-right mirror.

Every preset's transmitter sits at the array's phase centre and both receive arrays are centred
on it (the horizontal one along x, the vertical one along z), and every grid's azimuth axis is
symmetric about x = 0. Mirroring a scene through the radar's y-z plane (x -> -x) therefore mirrors
the horizontal map along azimuth and leaves the vertical map (depth = hypot(x, y), elevation z)
as it is; the people's keypoints change sign in x and their left and right joints trade places.
A mirrored clip is the clip the radar would have recorded of the mirrored room: labels and maps
stay consistent, and the training set doubles without one made-up pixel.

Shapes: B clips, T frames, P people; horizontal maps [B, T, depth, azimuth], boxes [B, T, P, 4]
(x0, y0, x1, y1) in continuous pixels with x along azimuth, keypoints [B, T, P, 14, 3] [m] in the
radar frame.
"""

from __future__ import annotations

import torch

from rfworld.datasets.schema import KEYPOINT_NAMES

AUGMENTATIONS = ("none", "mirror")
"""``none``, or ``mirror``: each training clip mirrored left-right with probability one half."""


def _mirror_order() -> list[int]:
    """Index of each keypoint's mirror image (``l_knee`` <-> ``r_knee``; ``head`` stays)."""
    swap = {"l_": "r_", "r_": "l_"}
    return [
        KEYPOINT_NAMES.index(swap[n[:2]] + n[2:] if n[:2] in swap else n) for n in KEYPOINT_NAMES
    ]


MIRROR_KEYPOINTS = tuple(_mirror_order())
"""Keypoint index -> the index of its mirror image, in ``KEYPOINT_NAMES`` order."""

_HORIZONTAL_MAPS = ("horizontal", "field_horizontal")


def mirror_boxes(boxes: torch.Tensor, azimuth_pixels: int) -> torch.Tensor:
    """Horizontal boxes [..., 4] mirrored along azimuth on a map ``azimuth_pixels`` wide (pixel
    i covers [i, i + 1), so x -> azimuth_pixels - x); empty boxes stay all zero."""
    x0, y0, x1, y1 = boxes.unbind(-1)
    out = torch.stack([azimuth_pixels - x1, y0, azimuth_pixels - x0, y1], -1)
    empty = (boxes == 0).all(-1, keepdim=True)
    return torch.where(empty, boxes, out)


def mirror_keypoints(keypoints: torch.Tensor) -> torch.Tensor:
    """Keypoints [..., 14, 3] [m] of the mirrored body: x negated, left and right swapped."""
    out = keypoints[..., list(MIRROR_KEYPOINTS), :].clone()
    out[..., 0] = -out[..., 0]
    return out


def mirror_clips(
    x: dict[str, torch.Tensor], batch: dict, flip: torch.Tensor
) -> tuple[dict[str, torch.Tensor], dict]:
    """The clips of ``flip`` [B] bool mirrored, the others as they are.

    Args:
      x: network inputs {view: [B, T, depth, cross]} (normalised maps; ``{}`` when the step reads
        cached features instead, which cannot be mirrored: then ``flip`` must be all false).
      batch: the loader's batch: ``boxes_horizontal`` [B, T, P, 4], ``keypoints`` [B, T, P, 14, 3]
        and any horizontal maps or fields [B, T, depth, azimuth] are mirrored; the rest (vertical
        maps and boxes, actions, identities) is unchanged by the mirror.

    Returns:
      (x, batch), new dicts; the inputs are not modified.

    Raises:
      ValueError: clips to mirror but no maps to mirror them with.
    """
    if not bool(flip.any()):
        return x, batch
    if not x:
        raise ValueError("cannot mirror clips whose heatmaps are not read (cached features)")
    width = x["horizontal"].shape[-1]

    def where(t: torch.Tensor, mirrored: torch.Tensor) -> torch.Tensor:
        f = flip.to(t.device).view(-1, *([1] * (t.dim() - 1)))
        return torch.where(f, mirrored, t)

    x = {k: where(v, v.flip(-1)) if k in _HORIZONTAL_MAPS else v for k, v in x.items()}
    batch = dict(batch)
    for k in _HORIZONTAL_MAPS:
        if k in batch:
            batch[k] = where(batch[k], batch[k].flip(-1))
    batch["boxes_horizontal"] = where(
        batch["boxes_horizontal"], mirror_boxes(batch["boxes_horizontal"], width)
    )
    batch["keypoints"] = where(batch["keypoints"], mirror_keypoints(batch["keypoints"]))
    return x, batch
