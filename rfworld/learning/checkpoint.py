"""Full-state checkpoints, saved atomically and loaded with ``weights_only=True``."""

from __future__ import annotations

import os
import random
import tempfile
from pathlib import Path

import numpy as np
import torch

from rfworld.errors import InputError


def rng_state() -> dict:
    """Python, numpy and torch RNG states as tensors and plain types (weights_only-safe)."""
    py = random.getstate()
    np_state = np.random.get_state()  # noqa: NPY002 - the legacy global state is what we save
    return {
        "python": [py[0], list(py[1]), py[2]],
        "numpy": {
            "key": torch.from_numpy(np_state[1].astype(np.int64)),
            "pos": int(np_state[2]),
            "has_gauss": int(np_state[3]),
            "cached": float(np_state[4]),
        },
        "torch": torch.get_rng_state(),
    }


def set_rng_state(state: dict) -> None:
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))
    n = state["numpy"]
    np.random.set_state(  # noqa: NPY002 - restores the legacy global state
        ("MT19937", n["key"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["cached"])
    )
    torch.set_rng_state(state["torch"])


def save_checkpoint(path: str | Path, state: dict) -> None:
    """torch.save to a temporary file beside ``path``, then rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        torch.save(state, tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def load_checkpoint(path: str | Path, field: str = "checkpoint") -> dict:
    """Loads a checkpoint with ``weights_only=True``; ``field`` is what the errors call it (the
    argument or setting that named the file: ``checkpoint``, ``init``).

    Raises:
      InputError: missing or unreadable file.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{field} {path}: no such file", (field,))
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a bad file
        raise InputError(f"{path}: not an rfworld checkpoint ({type(exc).__name__})") from None
