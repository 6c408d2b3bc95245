"""Where a benchmark figure came from: the device's name and the checkout's commit."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path


def card(device: str) -> str:
    """The device's name, as figures are recorded with."""
    if device.startswith("cuda"):
        import torch

        return torch.cuda.get_device_name(torch.device(device))
    return f"cpu ({os.cpu_count()} cores)"


COMMIT_ENV = "RFWORLD_COMMIT"
"""Names the commit where the checkout's git history is not the tree's (a copy of a working tree
sent to another machine keeps an older ``.git``): ``RFWORLD_COMMIT=ed28567 bash ...``."""


def commit() -> str:
    """``$RFWORLD_COMMIT`` if set, else the checkout's commit (``+dirty`` when it has changes),
    or ``unknown``."""
    if os.environ.get(COMMIT_ENV):
        return os.environ[COMMIT_ENV]
    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--", "rfworld", "benchmarks"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")
