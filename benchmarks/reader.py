"""Corpus reader throughput: frames/s of ``RadarClipDataset`` clips read from local disk.

    taskset -c 0 python benchmarks/reader.py --corpus corpus/ --split train --out reader.json
    python benchmarks/reader.py --out reader.json   # generates a small lowres corpus first

Reads every clip of the split once through a DataLoader (``--workers`` processes, 0: in this
process), after one untimed pass (so the page cache is warm, as in training's later epochs).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

from torch.utils.data import DataLoader

from rfworld.datasets.atomic import atomic_write_json
from rfworld.datasets.reader import RadarClipDataset
from rfworld.datasets.schema import read_manifest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the benchmarks' shared modules
from provenance import card, commit  # noqa: E402


def run(corpus: str, split: str, clip_len: int, workers: int, batch_size: int) -> dict:
    ds = RadarClipDataset(corpus, split, clip_len=clip_len, stride=clip_len, max_people=3)
    loader = DataLoader(ds, batch_size=batch_size, num_workers=workers)
    for _ in loader:  # warm the page cache and the workers' handles
        pass
    t0 = time.perf_counter()
    clips = 0
    for batch in loader:
        clips += len(batch["horizontal"])
    elapsed = time.perf_counter() - t0
    shape_h = tuple(ds[0]["horizontal"].shape[1:])
    return {
        "machine": platform.node(),
        "card": card("cpu"),
        "commit": commit(),
        "command": "python benchmarks/reader.py " + " ".join(sys.argv[1:]),
        "corpus": corpus,
        "storage": read_manifest(corpus).get("config", {}).get("storage", "float32"),
        "split": split,
        "clip_len": clip_len,
        "workers": workers,
        "clips": clips,
        "frames": clips * clip_len,
        "heatmap_horizontal": shape_h,
        "seconds": elapsed,
        "frames_per_s": clips * clip_len / elapsed,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--corpus", default=None, help="corpus directory; default: generate one")
    p.add_argument("--split", default="train")
    p.add_argument("--clip-len", type=int, default=100)
    p.add_argument("--workers", type=int, default=0)
    p.add_argument("--batch-size", type=int, default=8)
    p.add_argument("--out", default=None)
    a = p.parse_args()
    corpus = a.corpus
    if corpus is None:
        from rfworld.pipeline import CorpusConfig, generate_corpus

        corpus = tempfile.mkdtemp(prefix="rfworld-reader-") + "/corpus"
        cfg = CorpusConfig(rooms=2, subjects=4, duration_s=10.0, rays_azimuth=16, rays_elevation=8)
        generate_corpus(corpus, cfg, progress=False)
    result = run(corpus, a.split, a.clip_len, a.workers, a.batch_size)
    print(json.dumps(result, indent=1))
    if a.out:
        atomic_write_json(a.out, result)


if __name__ == "__main__":
    main()
