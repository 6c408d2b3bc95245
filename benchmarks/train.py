"""Pretraining throughput per method: clips/s of ``train`` from a corpus on disk, next to the
model-only throughput on tensors already on the device (the loader should reach 90 % of it).

    python benchmarks/train.py --device cuda --methods inpaint_tgul simclr_tgul --out train.json

The corpus is synthetic (written with rfworld's own writer, rfpose-sized grids, a bright blob
walking over a static background), so the GPU machine needs neither MuJoCo nor the renderer.
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from rfworld.datasets.atomic import atomic_write_json
from rfworld.datasets.schema import KEYPOINT_NAMES
from rfworld.datasets.sequence import SequenceData
from rfworld.datasets.splits import make_splits
from rfworld.datasets.writer import CorpusWriter, write_entry
from rfworld.learning.contrastive import ContrastiveConfig
from rfworld.learning.methods import METHODS, MaskConfig
from rfworld.learning.model import to_channels_last
from rfworld.learning.train import TrainConfig, pretrain


def synthetic_corpus(
    out: Path,
    sequences: int,
    frames: int,
    shape_h=(96, 96),
    shape_v=(96, 48),
    storage: str = "float32",
):
    """A corpus of blob-on-background heatmaps with consistent boxes (ground truth), its
    heatmaps stored as ``storage``."""
    grids = {
        "horizontal": {
            "axes": ["depth", "azimuth"],
            "extent_m": [[0, 8], [-4, 4]],
            "shape": list(shape_h),
        },
        "vertical": {
            "axes": ["depth", "elevation"],
            "extent_m": [[0, 8], [-1.6, 2.0]],
            "shape": list(shape_v),
        },
    }
    header = {
        "generator": {"package": "rfworld", "version": "benchmark", "git_commit": None},
        "config": {"synthetic": True},
        "seed": 0,
        "radar": {"name": "synthetic", "approximate": True, "frame_rate_hz": 30.0,
                  "start_frequency_hz": 5.4e9, "bandwidth_hz": 1.8e9,
                  "derived": {"range_resolution_m": 0.083}},
        "grids": grids,
        "keypoint_names": list(KEYPOINT_NAMES),
        "action_classes": ["walk"],
        "identities": [{"identity_id": i} for i in range(sequences)],
        "rooms": [{"name": "room00", "kind": "synthetic", "size_m": [5, 6, 2.7]}],
    }  # fmt: skip
    writer = CorpusWriter(out, header)
    writer.start()
    rng = np.random.default_rng(0)
    entries = []
    for s in range(sequences):
        t = np.arange(frames)
        maps = {}
        boxes = {}
        for view, (h, w) in (("horizontal", shape_h), ("vertical", shape_v)):
            r = (h / 2 + h / 4 * np.sin(2 * np.pi * t / 300 + s))[:, None, None]
            c = (w / 2 + w / 4 * np.cos(2 * np.pi * t / 200 + s))[:, None, None]
            ii, jj = np.arange(h)[None, :, None], np.arange(w)[None, None, :]
            blob = np.exp(-((ii - r) ** 2 + (jj - c) ** 2) / 8.0)
            maps[view] = (1e-12 * (1 + blob * 50 + 0.05 * rng.random((frames, h, w)))).astype(
                np.float32
            )
            boxes[view] = np.stack(
                [c[:, 0, 0] - 6, r[:, 0, 0] - 6, c[:, 0, 0] + 6, r[:, 0, 0] + 6], -1
            )
        seq = SequenceData(
            sequence_id=f"s{s:03d}", horizontal=maps["horizontal"], vertical=maps["vertical"],
            fov_horizontal=np.ones(shape_h, bool), fov_vertical=np.ones(shape_v, bool),
            keypoints=np.zeros((frames, 1, 14, 3), np.float32) + [0.0, 3.0, 0.0],
            present=np.ones((frames, 1), bool), person_ids=np.array([s], np.int64),
            boxes_horizontal=boxes["horizontal"][:, None].astype(np.float32),
            boxes_vertical=boxes["vertical"][:, None].astype(np.float32),
            actions=np.array([[0, 0, 0, frames]], np.int64), fps=30.0, room="room00", seed=s,
        )  # fmt: skip
        writer.record(write_entry(out, seq, [s], 0, storage))
        entries.append({"id": seq.sequence_id, "subjects": [s], "room_index": 0})
    splits = make_splits(entries, sequences, 1, 0)
    splits["train"] = {"sequences": [e["id"] for e in entries]}
    writer.finish(splits, card=False)
    return out


def model_only(
    method: str,
    cfg: TrainConfig,
    shapes,
    device: str,
    steps: int,
    channels_last: bool = False,
    profile: int = 0,
) -> tuple[float, list[dict]]:
    """Clips/s of forward + backward + Adam on random tensors already on the device (the 3D
    convolutions in channels-last layout with ``channels_last``), and, with ``profile`` > 0, the
    ``profile`` kernels of most device time over the timed steps (name, ms per step, share)."""
    dev = torch.device(device)
    model = METHODS[method](cfg.model_config(), MaskConfig(), ContrastiveConfig()).to(dev)
    if channels_last:
        model = to_channels_last(model)
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-3)
    b, t = cfg.batch_size, cfg.clip_len
    x = {v: torch.randn(b, t, *shapes[v], device=dev) for v in shapes}
    box = {v: torch.tensor([10.0, 10.0, 30.0, 30.0], device=dev).expand(b, t, 4) for v in shapes}
    gen = torch.Generator().manual_seed(0)
    autocast = torch.autocast("cuda", dtype=torch.bfloat16) if dev.type == "cuda" else None

    def one():
        if autocast is not None:
            with torch.autocast("cuda", dtype=torch.bfloat16):
                loss = model.loss(x, box, gen)["loss"]
        else:
            loss = model.loss(x, box, gen)["loss"]
        opt.zero_grad()
        loss.float().backward()
        opt.step()
        if hasattr(model, "after_step"):
            model.after_step(0.0)

    for _ in range(2):
        one()
    if dev.type == "cuda":
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    for _ in range(steps):
        one()
    if dev.type == "cuda":
        torch.cuda.synchronize()
    rate = steps * b / (time.perf_counter() - t0)
    return rate, _top_kernels(one, steps, profile, dev) if profile > 0 else []


def _top_kernels(step, steps: int, top: int, dev: torch.device) -> list[dict]:
    """The ``top`` operators (CUDA: kernels) of most self time over ``steps`` calls of ``step``."""
    from torch.profiler import ProfilerActivity, profile

    cuda = dev.type == "cuda"
    activities = [ProfilerActivity.CUDA] if cuda else [ProfilerActivity.CPU]
    with profile(activities=activities) as prof:
        for _ in range(steps):
            step()
        if cuda:
            torch.cuda.synchronize()
    key = "self_device_time_total" if cuda else "self_cpu_time_total"
    events = [e for e in prof.key_averages() if getattr(e, key, 0) > 0]
    total = sum(getattr(e, key) for e in events) or 1.0
    events.sort(key=lambda e: -getattr(e, key))
    return [
        {
            "name": e.key[:120],
            "ms_per_step": getattr(e, key) / 1e3 / steps,
            "share": getattr(e, key) / total,
            "calls_per_step": e.count / steps,
        }
        for e in events[:top]
    ]


def _steady_clips_per_s(log: Path, batch_size: int) -> float | None:
    """Clips/s of the steps after the first epoch (loader workers started, kernels warm), from
    the steps' elapsed times in ``log.jsonl`` (full batches only)."""
    lines = [json.loads(x) for x in log.read_text().splitlines()]
    later = [x for x in lines if x["epoch"] > 0]
    if len(later) < 2:
        return None
    steps = len(later) - 1
    return steps * batch_size / (later[-1]["elapsed_s"] - later[0]["elapsed_s"])


def run(args) -> dict:
    work = Path(tempfile.mkdtemp(prefix="rfworld-trainbench-"))
    only = getattr(args, "model_only", False)
    corpus = None if only else synthetic_corpus(work / "corpus", args.sequences, args.frames)
    shapes = {"horizontal": (96, 96), "vertical": (96, 48)}
    result = {
        "machine": platform.node(),
        "device": args.device,
        "card": torch.cuda.get_device_name() if args.device.startswith("cuda") else "cpu",
        "torch": torch.__version__,
        "cudnn_benchmark": torch.backends.cudnn.benchmark,
        "channels_last": getattr(args, "channels_last", False),
        "methods": [],
    }
    for method in args.methods:
        cfg = TrainConfig(
            epochs=args.epochs, batch_size=args.batch_size, clip_len=args.clip_len,
            width=args.width, num_workers=args.workers, boxes="truth", cpc_horizon=45,
            # The train loop in the model-only layout and cuDNN setting.
            memory_format="channels_last" if getattr(args, "channels_last", False) else "contiguous",
            cudnn_algorithms="search" if torch.backends.cudnn.benchmark else "heuristic",
        )  # fmt: skip
        alone, kernels = model_only(
            method,
            cfg,
            shapes,
            args.device,
            args.steps,
            getattr(args, "channels_last", False),
            getattr(args, "profile", 0),
        )
        if only:
            row = {"method": method, "model_only_clips_per_s": alone, "top_kernels": kernels}
            print(json.dumps(row), flush=True)
            result["methods"].append(row)
            if args.out:
                atomic_write_json(args.out, result)
            continue
        metrics = pretrain(method, corpus, work / method, cfg, device=args.device, progress=False)
        steady = _steady_clips_per_s(work / method / "log.jsonl", cfg.batch_size)
        row = {
            "method": method,
            "batch_size": cfg.batch_size,
            "clip_len": cfg.clip_len,
            "width": cfg.width,
            "model_only_clips_per_s": alone,
            "train_clips_per_s": metrics["clips_per_s"],
            "loader_share": metrics["clips_per_s"] / alone,
            "train_steady_clips_per_s": steady,
            "steady_loader_share": steady / alone if steady else None,
            "top_kernels": kernels,
        }
        print(json.dumps(row), flush=True)
        result["methods"].append(row)
        if args.out:  # after every method: a run cut short keeps what it measured
            atomic_write_json(args.out, result)
    return result


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--methods", nargs="+", default=list(METHODS))
    p.add_argument("--sequences", type=int, default=16)
    p.add_argument("--frames", type=int, default=600)
    p.add_argument("--clip-len", type=int, default=100)
    p.add_argument("--batch-size", type=int, default=16)
    p.add_argument("--width", type=int, default=16)
    p.add_argument("--epochs", type=int, default=2)
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--workers", type=int, default=8)
    p.add_argument(
        "--cudnn-benchmark",
        action="store_true",
        help="let cuDNN time its convolution algorithms (the train loop too: --cudnn-algorithms search)",
    )
    p.add_argument(
        "--channels-last",
        action="store_true",
        help="the 3D convolutions in channels-last (NDHWC) layout, model only and train loop",
    )
    p.add_argument(
        "--profile", type=int, default=0, help="list this many kernels of most time (model only)"
    )
    p.add_argument(
        "--model-only", action="store_true", help="time the model alone, not the train loop"
    )
    p.add_argument("--out", default=None)
    args = p.parse_args()
    torch.backends.cudnn.benchmark = args.cudnn_benchmark
    run(args)


if __name__ == "__main__":
    main()
