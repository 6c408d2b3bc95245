"""Frame masks for inpainting (TGUL section 5.2 and its ablation): which frames are zeroed."""

from __future__ import annotations

import torch

from rfworld.errors import InputError

MASKING_STRATEGIES = ("random_segments", "center_segment", "random_frames", "none")


def frame_mask(
    strategy: str,
    batch: int,
    frames: int,
    generator: torch.Generator,
    segments: int = 5,
    segment_len: int = 5,
    probability: float = 0.25,
    center_len: int = 25,
) -> torch.Tensor:
    """[batch, frames] bool, True on masked frames.

    - ``random_segments``: ``segments`` runs of ``segment_len`` frames at random starts (may overlap,
      as in the paper's "five 5-frame segments at random positions").
    - ``center_segment``: ``center_len`` frames in the middle.
    - ``random_frames``: each frame independently with ``probability``.
    - ``none``: nothing masked (autoencoder).

    Raises:
      InputError: unknown strategy or sizes that do not fit the clip.
    """
    mask = torch.zeros(batch, frames, dtype=torch.bool)
    if strategy == "none":
        return mask
    if strategy == "random_segments":
        if not 1 <= segment_len <= frames or segments < 1:
            raise InputError(
                f"mask segments of {segment_len} frames do not fit a {frames}-frame clip"
            )
        starts = torch.randint(0, frames - segment_len + 1, (batch, segments), generator=generator)
        for b in range(batch):
            for s in starts[b].tolist():
                mask[b, s : s + segment_len] = True
        return mask
    if strategy == "center_segment":
        if not 1 <= center_len <= frames:
            raise InputError(f"a {center_len}-frame centre segment does not fit {frames} frames")
        start = (frames - center_len) // 2
        mask[:, start : start + center_len] = True
        return mask
    if strategy == "random_frames":
        return torch.rand(batch, frames, generator=generator) < probability
    raise InputError(
        f"unknown masking strategy {strategy!r}; choose one of: {', '.join(MASKING_STRATEGIES)}"
    )
