"""The Warp device a renderer runs on, checked by name."""

from __future__ import annotations

import os
import sys

import warp as wp

from rfworld.errors import InputError


def _init_warp() -> None:
    """Initialises Warp without its native 'no CUDA driver' line on stderr; :func:`check_device`
    reports a missing device itself, with the devices that exist."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            wp.init()
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def check_device(device: str):
    """The Warp device named ``device``.

    Raises:
      InputError: unknown name or a device this machine lacks (with the devices it has).
    """
    _init_warp()
    try:
        return wp.get_device(device)
    except (RuntimeError, ValueError):
        have = ", ".join(d.alias for d in wp.get_devices())
        raise InputError(
            f"device {device}: not available here; choose one of: {have}", ("device",)
        ) from None
