"""Where a task's encoder starts: random init or a pretraining checkpoint, frozen for the
fixed-feature setting (TGUL section 6's two settings)."""

from __future__ import annotations

import dataclasses

from torch import nn

from rfworld.datasets.sequence import file_sha256
from rfworld.errors import InputError
from rfworld.learning.checkpoint import load_checkpoint


def load_init(init: str | None, cfg):
    """The pretraining checkpoint ``init`` (None: random init) and ``cfg`` with its width.

    Raises:
      InputError: not a pretraining checkpoint.
    """
    state = load_checkpoint(init, "init") if init else None
    if state is not None and state.get("kind") != "pretrain":
        raise InputError(f"init {init}: not a pretraining checkpoint", ("init",))
    if state is not None and state["model_config"]["width"] != cfg.width:
        cfg = dataclasses.replace(cfg, width=int(state["model_config"]["width"]))
    return state, cfg


def prepare_encoder(model: nn.Module, init_state, setting: str) -> nn.Module:
    """Loads the pretrained encoder into ``model`` (if any) and freezes it for ``fixed``."""
    if init_state is not None:
        enc = {
            k[len("encoder.") :]: v
            for k, v in init_state["model"].items()
            if k.startswith("encoder.")
        }
        model.encoder.load_state_dict(enc)
    if setting == "fixed":
        for p in model.encoder.parameters():
            p.requires_grad_(False)
    return model


def init_record(init: str | None, init_state: dict | None) -> dict:
    """What a task's checkpoint keeps of where its encoder started: the checkpoint's path
    (``random`` for random init), its pretraining method and its sha256."""
    return {
        "init": str(init) if init else "random",
        "init_method": init_state["name"] if init_state is not None else "random",
        "init_sha256": file_sha256(init) if init else None,
    }
