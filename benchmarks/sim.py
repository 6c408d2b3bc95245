"""Motion synthesis speed: frames per second on one core over action timelines in every room type.

python benchmarks/sim.py --seconds 60 --out sim.json
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from collections import Counter

from rfworld.datasets.atomic import atomic_write_json
from rfworld.sim import draw_identity
from rfworld.sim.room_generator import ROOM_KINDS, generate_room
from rfworld.sim.timeline import simulate_episode


def run(seconds_per_episode: float, episodes: int) -> dict:
    frames, elapsed, labels = 0, 0.0, Counter()
    for k in range(episodes):
        room = generate_room(f"bench{k}", list(ROOM_KINDS)[k % len(ROOM_KINDS)], k)
        t0 = time.perf_counter()
        ep = simulate_episode(room, draw_identity(k, 0), seconds_per_episode, 30.0, seed=k)
        elapsed += time.perf_counter() - t0
        frames += ep.num_frames
        for a in ep.actions:
            labels[a.action] += a.end_frame - a.start_frame
    return {
        "machine": platform.node(),
        "episodes": episodes,
        "frames": frames,
        "seconds": elapsed,
        "frames_per_s_one_core": frames / elapsed,
        "frames_per_action": dict(sorted(labels.items())),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=60.0, help="length of each episode [s]")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--out", default=None)
    a = p.parse_args()
    result = run(a.seconds, a.episodes)
    print(json.dumps(result, indent=1))
    if a.out:
        atomic_write_json(a.out, result)


if __name__ == "__main__":
    main()
