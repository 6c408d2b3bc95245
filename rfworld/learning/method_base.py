"""What every pretraining method is to the trainer: an encoder, a self-supervised loss, and a hook
after each optimiser step."""

from __future__ import annotations

import abc

import torch
from torch import nn


class PretrainingMethod(nn.Module, abc.ABC):
    """A pretraining method (``rfworld.learning.methods.METHODS``): the encoder it trains
    (``self.encoder``, what the downstream tasks start from) and its hooks.

    Hooks:
      loss(x, boxes, gen): the losses {name: scalar tensor} of a batch (``"loss"`` is minimised)
        from normalised heatmaps x {view: [B, T, H, W]}, boxes {view: [B, T, 4]} and a torch
        ``Generator`` for the masks and augmentations.
      after_step(progress): after every optimiser step, ``progress`` the share of the run's steps
        done (0 to 1]; nothing by default (a momentum encoder's update, for example).
    """

    encoder: nn.Module

    @abc.abstractmethod
    def loss(
        self, x: dict[str, torch.Tensor], boxes: dict[str, torch.Tensor], gen: torch.Generator
    ) -> dict[str, torch.Tensor]:
        """The batch's losses (see the class)."""

    def after_step(self, progress: float) -> None:
        """Called after every optimiser step (nothing by default)."""
