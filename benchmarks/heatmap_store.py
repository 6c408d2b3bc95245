"""Seconds a pose training step takes from a corpus with its heatmaps read by the loader's
workers from the files, against held in the device's memory (``TrainConfig.heatmap_store``):
the learnability benchmark's pose run (temporal head on each person's 2.4 m window, ground-truth
boxes, mirror augmentation), one store after the other on the same machine, nothing beside them.

    python benchmarks/heatmap_store.py CORPUS --device cuda --num-workers 15 \\
        --out benchmarks/results/heatmap_store.json
    python benchmarks/heatmap_store.py --synthetic 40 --device cuda ...   # no corpus at hand

``--synthetic N`` writes ``benchmarks/train.py``'s synthetic corpus (N sequences of 900
rfpose-sized frames, float16 storage; a blob over a static background) and times on it.

The time a step is the median over the logged steps after the first ``--warmup`` (the loader's
start and cuDNN's first calls); the validation after the epoch is left out.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from rfworld.datasets.atomic import atomic_write_json
from rfworld.learning.resident import HEATMAP_STORES
from rfworld.learning.tasks.pose import train_pose
from rfworld.learning.train import TrainConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the benchmarks' shared modules
from provenance import card, commit  # noqa: E402
from train import synthetic_corpus  # noqa: E402


def step_seconds(run: Path, warmup: int) -> tuple[float, int]:
    """Median seconds between consecutive logged steps after the first ``warmup``, and the
    steps logged."""
    elapsed = [json.loads(s)["elapsed_s"] for s in (run / "log.jsonl").read_text().splitlines()]
    if len(elapsed) < warmup + 2:
        raise SystemExit(
            f"{len(elapsed)} steps logged, fewer than --warmup {warmup} + 2: more --epochs or a "
            "smaller --warmup"
        )
    return float(np.median(np.diff(elapsed[warmup:]))), len(elapsed)


def measure(a: argparse.Namespace) -> dict:
    batch = max(1, a.batch_frames // a.context)
    base = TrainConfig(
        epochs=a.epochs, batch_size=batch, clip_len=a.context, stride=a.context, width=a.width,
        boxes="truth", box_gate_m=0.0, pose_head="temporal", roi_window_m=2.4,
        encoder_input="window", augment="mirror", lr_schedule="cosine",
        num_workers=a.num_workers,
    )  # fmt: skip
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        corpus = a.corpus
        if a.synthetic:
            corpus = synthetic_corpus(Path(tmp) / "synthetic", a.synthetic, 900, storage="float16")
        for store in a.stores:
            run = Path(tmp) / store
            t0 = time.perf_counter()
            cfg = dataclasses.replace(base, heatmap_store=store)
            metrics = train_pose(
                corpus, run, cfg, setting="finetune", device=a.device, progress=False
            )
            run_s = time.perf_counter() - t0
            step_s, steps = step_seconds(run, a.warmup)
            rows[store] = {
                "step_s": step_s,
                "steps": steps,
                "run_s": run_s,
                **{k: metrics[k] for k in ("heatmaps_held_gib", "heatmaps_load_s") if k in metrics},
            }
            rows[store]["frames_per_s"] = a.batch_frames / rows[store]["step_s"]
            print(f"{store}: {rows[store]['step_s']:.4f} s a step", flush=True)
    return {
        "stores": rows,
        "speed_up": rows["files"]["step_s"] / rows["device"]["step_s"]
        if {"files", "device"} <= set(rows)
        else None,
        "corpus": a.corpus or f"synthetic, {a.synthetic} sequences of 900 frames",
        "batch_frames": a.batch_frames, "context_frames": a.context, "width": a.width,
        "num_workers": a.num_workers, "card": card(a.device), "commit": commit(),
        "command": shlex.join(["python", "benchmarks/heatmap_store.py", *sys.argv[1:]]),
    }  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("corpus", nargs="?", default="")
    p.add_argument("--synthetic", type=int, default=0, help="sequences of a synthetic corpus")
    p.add_argument("--device", default="cpu")
    p.add_argument("--stores", nargs="+", choices=HEATMAP_STORES, default=list(HEATMAP_STORES))
    p.add_argument("--epochs", type=int, default=1, help="epochs a store [count]")
    p.add_argument("--warmup", type=int, default=20, help="steps left out of the median [count]")
    p.add_argument("--batch-frames", type=int, default=960, help="frames a step [count]")
    p.add_argument("--context", type=int, default=100, help="frames a clip [count]")
    p.add_argument("--width", type=int, default=16)
    p.add_argument("--num-workers", type=int, default=4)
    p.add_argument("--out", default="")
    a = p.parse_args()
    if not a.corpus and not a.synthetic:
        p.error("a corpus or --synthetic N")
    result = measure(a)
    print(json.dumps(result, indent=1))
    if a.out:
        atomic_write_json(a.out, result)


if __name__ == "__main__":
    main()
