"""The training loader's wait for each batch, at epoch starts and within epochs (JSON out).

A stand-in step of fixed length replaces the model, so the waits are the loader's alone: with a loader
restarted per epoch the first batch of every epoch waits for a worker to read a whole batch; with
the run's single iterator (``rfworld.learning.train.RunBatches``) the workers read ahead across epoch
starts. Uses ``benchmarks/train.py``'s synthetic rfpose-sized corpus.

    python benchmarks/loader_epochs.py --workers 2 --step-s 0.5 --out loader_epochs.json
"""

from __future__ import annotations

import argparse
import itertools
import json
import tempfile
import time
from pathlib import Path

import numpy as np
from train import synthetic_corpus

from rfworld.datasets.atomic import atomic_write_json
from rfworld.learning.loading import EpochSampler, RunBatches, _dataset, _loader
from rfworld.learning.train import TrainConfig


def waits(args) -> dict:
    """Seconds waited for each batch [epoch, batch] after the first epoch, over ``args.epochs``."""
    corpus = synthetic_corpus(Path(tempfile.mkdtemp()) / "corpus", args.sequences, args.frames)
    cfg = TrainConfig(
        batch_size=args.batch_size, clip_len=args.clip_len, num_workers=args.workers, boxes="truth"
    )
    ds = _dataset(corpus, "train", cfg, cfg.clip_len)
    batches = RunBatches(EpochSampler(len(ds), 0), cfg.batch_size, 0, args.epochs)
    source = iter(_loader(ds, cfg, batches, pin=False))
    out = []
    last = time.perf_counter()
    for epoch in range(args.epochs):
        for k, _ in enumerate(itertools.islice(source, batches.per_epoch)):
            now = time.perf_counter()
            if epoch > 0:
                out.append({"epoch": epoch, "batch": k, "wait_s": now - last})
            time.sleep(args.step_s)
            last = time.perf_counter()
    starts = [w["wait_s"] for w in out if w["batch"] == 0]
    within = [w["wait_s"] for w in out if w["batch"] > 0]
    return {
        "clips": len(ds),
        "batch_size": cfg.batch_size,
        "workers": cfg.num_workers,
        "step_s": args.step_s,
        "mean_wait_at_epoch_start_s": float(np.mean(starts)),
        "mean_wait_within_epoch_s": float(np.mean(within)),
        "waits": out,
    }


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--batch-size", type=int, default=8)
    p.add_argument("--sequences", type=int, default=8)
    p.add_argument("--frames", type=int, default=600)
    p.add_argument("--clip-len", type=int, default=100)
    p.add_argument("--epochs", type=int, default=4)
    p.add_argument("--step-s", type=float, default=0.5, help="stand-in step length [s]")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    result = waits(args)
    print(json.dumps({k: v for k, v in result.items() if k != "waits"}))
    if args.out:
        atomic_write_json(args.out, result)
    return result


if __name__ == "__main__":
    main()
