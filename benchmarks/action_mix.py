"""The action mix a corpus would hold: instances and person-frames per class over the planned
sequences of a ``generate_dataset`` configuration, from the motion alone (no rendering).

    python benchmarks/action_mix.py --rooms 20 --subjects 334 --duration 10 --sequences 120 \\
        --out benchmarks/results/action_mix.json

A seeded sample of ``--sequences`` planned sequences is simulated as ``generate_dataset`` would
(each its room, people and seed), so the figures are those of the corpus's labels, sampled. A class
the learner is to detect needs instances in the training split: the report names the classes
with fewer than ``--rare`` of the instances an even mix would give them.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from rfworld.datasets.atomic import atomic_write_json
from rfworld.pipeline import CorpusConfig, make_room, plan_sequences
from rfworld.sim import draw_identity
from rfworld.sim.actions import ACTION_CLASSES, segments_from_frame_labels
from rfworld.sim.timeline import simulate_performers

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the benchmarks' shared modules
from provenance import card, commit  # noqa: E402

FPS = 30.0
"""Frame rate [1/s] of the motion (rfpose's and lowres's)."""


def run(cfg: CorpusConfig, sequences: int, rare: float = 0.25) -> dict:
    """Instances and person-frames per class over ``sequences`` planned sequences of ``cfg``."""
    plan = plan_sequences(cfg)
    rng = np.random.default_rng(0)  # a seeded sample: a stride would follow the rooms' cycle
    picked = [plan[i] for i in sorted(rng.permutation(len(plan))[:sequences])]
    instances, frames, person_frames = Counter(), Counter(), 0
    t0 = time.perf_counter()
    for item in picked:
        people = [draw_identity(i, cfg.seed) for i in item.subjects]
        performers = simulate_performers(
            make_room(cfg, item.room), people, cfg.duration_s, FPS, seed=item.seed
        )
        for k, p in enumerate(performers):
            person_frames += len(p.labels)
            for seg in segments_from_frame_labels(k, p.labels):
                instances[seg.action] += 1
                frames[seg.action] += seg.end_frame - seg.start_frame
    total = sum(instances.values())
    even = total / len(ACTION_CLASSES)
    return {
        "sequences": len(picked),
        "planned_sequences": len(plan),
        "duration_s": cfg.duration_s,
        "person_frames": person_frames,
        "instances": total,
        "seconds": time.perf_counter() - t0,
        "per_class": {
            a: {
                "instances": instances[a],
                "instance_share": instances[a] / total,
                "frame_share": frames[a] / person_frames,
            }
            for a in ACTION_CLASSES
        },
        "rare_classes": [a for a in ACTION_CLASSES if instances[a] < rare * even],
        "rare_below": rare,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rooms", type=int, default=20)
    p.add_argument("--subjects", type=int, default=334)
    p.add_argument("--sequences-per-subject", type=int, default=2)
    p.add_argument("--duration", type=float, default=10.0, help="sequence length [s]")
    p.add_argument("--sequences", type=int, default=120, help="planned sequences to simulate")
    p.add_argument("--rare", type=float, default=0.25, help="rare: under this share of even")
    p.add_argument("--out", default=None)
    a = p.parse_args(argv)
    cfg = CorpusConfig(
        rooms=a.rooms,
        subjects=a.subjects,
        sequences_per_subject=a.sequences_per_subject,
        duration_s=a.duration,
        radar="lowres",
    ).validated()
    result = {
        "card": card("cpu"),
        "commit": commit(),
        "command": "python benchmarks/action_mix.py " + " ".join(argv or sys.argv[1:]),
        **run(cfg, a.sequences, a.rare),
    }
    for name, c in sorted(result["per_class"].items(), key=lambda kv: kv[1]["instances"]):
        print(
            f"{name:12s} {c['instances']:5d} instances  {100 * c['frame_share']:5.1f} % of frames"
        )
    print(f"rare (under {a.rare:.0%} of an even mix): {', '.join(result['rare_classes']) or '-'}")
    if a.out:
        atomic_write_json(Path(a.out), result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
