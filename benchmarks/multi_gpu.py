"""The multi-GPU figures from the runs of ``benchmarks/gpu/multi_gpu.sh``: corpus generation and DDP
pretraining on 1, 2, 4, 8 GPUs of one host.

    python benchmarks/multi_gpu.py --runs $HOME/mg --card "NVIDIA H100 80GB HBM3" --out mg.json

``--runs`` holds, per GPU count n, ``gen_n/`` (a corpus, with ``gen_n/seconds`` the wall time of its
``generate_dataset``) and ``train_n/`` (a training run of the same global batch on n processes).
Per count: the frames generated per second, in all and per GPU, and the training clips/s, each
with its scaling efficiency (the rate on n GPUs over n times the rate on the fewest), and how far
the training's mean loss per epoch strays from the fewest GPUs' (the largest relative
difference). Counts missing from ``--runs`` are left out; exit status 2 with a one-line error
where there is none at all.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from rfworld.datasets.atomic import atomic_write_json


def generation(gen_dir: Path) -> dict:
    """Frames [count] and seconds [s] of one timed ``generate_dataset`` run."""
    manifest = json.loads((gen_dir / "manifest.json").read_text())
    seconds = float((gen_dir / "seconds").read_text())
    frames = sum(int(s["frames"]) for s in manifest["sequences"])
    return {"frames": frames, "seconds": seconds, "frames_per_s": frames / seconds}


def training(train_dir: Path) -> dict:
    """Processes, clips/s and the mean loss per epoch of one training run."""
    m = json.loads((train_dir / "metrics.json").read_text())
    return {
        "world_size": int(m["world_size"]),
        "clips_per_s": float(m["clips_per_s"]),
        "epoch_loss": [float(e["loss"]) for e in m["epochs"]],
    }


def summarize(runs: Path) -> list[dict]:
    """One row per GPU count found under ``runs`` (``gen_N``, ``train_N``), fewest first, with the
    scaling efficiencies and loss deviations against the fewest."""
    counts = sorted(
        {
            int(m.group(1))
            for p in runs.iterdir()
            if (m := re.fullmatch(r"(?:gen|train)_(\d+)", p.name))
        }
    )
    rows = []
    for n in counts:
        row: dict = {"gpus": n}
        if (runs / f"gen_{n}" / "seconds").is_file():
            row["generation"] = generation(runs / f"gen_{n}")
        if (runs / f"train_{n}" / "metrics.json").is_file():
            row["training"] = training(runs / f"train_{n}")
        rows.append(row)
    for key, rate in (("generation", "frames_per_s"), ("training", "clips_per_s")):
        have = [r for r in rows if key in r]
        if not have:
            continue
        base = have[0]
        for r in have:
            per_gpu = r[key][rate] / r["gpus"]
            r[key][f"{rate}_per_gpu"] = per_gpu
            r[key]["scaling_efficiency"] = per_gpu / (base[key][rate] / base["gpus"])
    trained = [r for r in rows if "training" in r]
    if trained:
        ref = trained[0]["training"]["epoch_loss"]
        for r in trained:
            loss = r["training"]["epoch_loss"]
            pairs = list(zip(loss, ref, strict=False))
            r["training"]["max_relative_loss_difference"] = max(
                (abs(a - b) / abs(b) for a, b in pairs if b), default=float("nan")
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", required=True, help="directory of gen_N/ and train_N/ runs")
    p.add_argument("--card", default="", help="the GPUs' name, recorded with the figures")
    p.add_argument("--out", default=None, help="JSON file to write")
    a = p.parse_args(argv)
    runs = Path(a.runs)
    rows = summarize(runs) if runs.is_dir() else []
    if not rows:
        print(f"multi_gpu: no gen_N/ or train_N/ runs in {runs}", file=sys.stderr)
        return 2
    for r in rows:
        g, t = r.get("generation", {}), r.get("training", {})
        print(
            f"{r['gpus']} x {a.card or 'device'}: generation {g.get('frames_per_s', float('nan')):.1f} frames/s "
            f"(efficiency {g.get('scaling_efficiency', float('nan')):.2f}), training "
            f"{t.get('clips_per_s', float('nan')):.1f} clips/s (efficiency "
            f"{t.get('scaling_efficiency', float('nan')):.2f}, loss within "
            f"{t.get('max_relative_loss_difference', float('nan')):.3f})"
        )
    if a.out:
        atomic_write_json(a.out, {"card": a.card, "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
