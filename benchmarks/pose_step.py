"""Seconds per pose training step, the encoder on whole maps against each person's window
(``--encoder-input``), on tensors already on the device: forward, loss, backward and Adam, under
bf16 autocast and channels-last on CUDA, as ``train`` steps. Grids of the radar presets; one
person per clip in three slots, as the pose task's batches hold them.

    python benchmarks/pose_step.py --device cuda --out benchmarks/results/pose_step.json
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
import tomllib
from pathlib import Path

import torch

from rfworld.datasets.atomic import atomic_write_json
from rfworld.datasets.schema import GridSpec
from rfworld.learning.inputs import TASK_PEOPLE
from rfworld.learning.model import ModelConfig, to_channels_last
from rfworld.learning.tasks.pose import PoseModel

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the benchmarks' shared modules
from provenance import card, commit  # noqa: E402

RADARS = ("rfpose", "hires")
PRESETS = Path(__file__).resolve().parents[1] / "rfworld" / "rf_render" / "presets"
"""The preset radar files, read here as TOML (the renderer itself is not needed)."""


def grids(name: str) -> dict[str, GridSpec]:
    """The heatmap grids of preset ``name`` (its ``[grids]`` table)."""
    g = tomllib.loads((PRESETS / f"{name}.toml").read_text())["grids"]
    depth = tuple(g["depth_m"])
    return {
        "horizontal": GridSpec(
            ("depth", "azimuth"), (depth, tuple(g["azimuth_m"])), tuple(g["horizontal_shape"])
        ),
        "vertical": GridSpec(
            ("depth", "elevation"), (depth, tuple(g["elevation_m"])), tuple(g["vertical_shape"])
        ),
    }


def step_seconds(
    radar: str, encoder_input: str, clips: int, frames: int, width: int, steps: int, device: str
) -> float:
    """Mean seconds of a training step after two warm-up steps."""
    dev = torch.device(device)
    g = grids(radar)
    cfg = ModelConfig(width=width, roi_window_m=2.4, encoder_input=encoder_input)
    model = PoseModel(cfg, g).to(dev)
    if dev.type == "cuda":
        to_channels_last(model)
    opt = torch.optim.Adam(model.parameters(), 1e-3)
    x = {v: torch.randn(clips, frames, *g[v].shape, device=dev) for v in g}
    centre = {"horizontal": (g["horizontal"].shape[1] / 2, g["horizontal"].shape[0] * 0.4),
              "vertical": (g["vertical"].shape[1] / 2, g["vertical"].shape[0] * 0.4)}  # fmt: skip
    boxes = {}
    for v, (c, r) in centre.items():
        b = torch.zeros(clips, frames, TASK_PEOPLE, 4, device=dev)
        b[:, :, 0] = torch.tensor([c - 3, r - 3, c + 3, r + 3], device=dev)
        boxes[v] = b
    target = torch.randn(clips, frames, TASK_PEOPLE, 14, 3, device=dev)
    autocast = (
        torch.autocast("cuda", torch.bfloat16) if dev.type == "cuda" else contextlib.nullcontext()
    )
    for i in range(steps + 2):
        if i == 2:
            if dev.type == "cuda":
                torch.cuda.synchronize()
            t0 = time.perf_counter()
        with autocast:
            loss = (model(x, boxes) - target)[:, :, 0].float().abs().mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    if dev.type == "cuda":
        torch.cuda.synchronize()
    return (time.perf_counter() - t0) / steps


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--radars", nargs="+", default=list(RADARS), choices=RADARS)
    p.add_argument("--clips", type=int, default=32, help="clips per step [count]")
    p.add_argument("--frames", type=int, default=30, help="frames per clip [count]")
    p.add_argument("--width", type=int, default=16)
    p.add_argument("--steps", type=int, default=10, help="timed steps [count]")
    p.add_argument("--out", default="", help="JSON (written atomically)")
    a = p.parse_args(argv)
    rows = []
    for radar in a.radars:
        row = {"radar": radar, "clips": a.clips, "frames": a.frames, "width": a.width}
        for encoder_input in ("map", "window"):
            s = step_seconds(radar, encoder_input, a.clips, a.frames, a.width, a.steps, a.device)
            row[f"{encoder_input}_step_s"] = s
        row["speedup"] = row["map_step_s"] / row["window_step_s"]
        print(json.dumps(row), flush=True)
        rows.append(row)
    result = {
        "card": card(a.device),
        "commit": commit(),
        "command": " ".join(sys.argv),
        "rows": rows,
    }
    if a.out:
        atomic_write_json(Path(a.out), result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
