"""Motion plausibility over generated timelines: body-furniture and body-body penetration (MuJoCo
collision detection), feet below the floor, per action.

python benchmarks/plausibility.py --episodes 20 --seconds 30 --out plausibility.json
"""

from __future__ import annotations

import argparse
import json
import platform
from collections import defaultdict

import numpy as np

from rfworld.datasets.atomic import atomic_write_json
from rfworld.sim import draw_identity
from rfworld.sim.plausibility import FurnitureContacts, body_body_penetration_m
from rfworld.sim.room_generator import ROOM_KINDS, generate_room
from rfworld.sim.timeline import simulate_performers

LIMIT_M = 0.02
"""Penetration [m] counted as a violation (the issue's bound)."""


def _summary(depths: list[float]) -> dict:
    d = np.asarray(depths)
    return {
        "frames": len(d),
        "share_over_2cm": float((d > LIMIT_M).mean()) if len(d) else 0.0,
        "max_m": float(d.max(initial=0.0)),
    }


def run(episodes: int, seconds: float, max_people: int) -> dict:
    furniture = defaultdict(list)
    body_body = defaultdict(list)
    floor = []
    for k in range(episodes):
        room = generate_room(f"p{k}", list(ROOM_KINDS)[k % len(ROOM_KINDS)], k)
        people = 1 + k % max_people
        ids = [draw_identity(3 * k + i, 0) for i in range(people)]
        performers = simulate_performers(room, ids, seconds, 30.0, seed=k)
        for p in performers:
            contacts = FurnitureContacts(p.body, room)
            for q, label, verts in zip(p.qpos, p.labels, p.vertices, strict=True):
                furniture[label].append(contacts.depth_m(q))
                floor.append((label, float(verts[:, 2].min())))
        if people > 1:
            depth = body_body_penetration_m(
                [p.body for p in performers], [np.stack(p.qpos) for p in performers]
            )
            for t, d in enumerate(depth):
                labels = sorted({p.labels[t] for p in performers})
                body_body["+".join(labels)].append(float(d))
                body_body["all"].append(float(d))
    all_f = [d for v in furniture.values() for d in v]
    return {
        "machine": platform.node(),
        "episodes": episodes,
        "seconds_per_episode": seconds,
        "max_people": max_people,
        "body_furniture": {"all": _summary(all_f)}
        | {a: _summary(v) for a, v in sorted(furniture.items())},
        "body_body": {
            a: _summary(v) for a, v in sorted(body_body.items()) if max(v) > 0 or a == "all"
        },
        "lowest_surface_point_m": min(z for _, z in floor),
        "lowest_surface_point_outside_falls_m": min(z for a, z in floor if a != "fall"),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seconds", type=float, default=30.0, help="length of each episode [s]")
    p.add_argument("--max-people", type=int, default=3)
    p.add_argument("--out", default=None)
    a = p.parse_args()
    result = run(a.episodes, a.seconds, a.max_people)
    print(json.dumps(result, indent=1))
    if a.out:
        atomic_write_json(a.out, result)


if __name__ == "__main__":
    main()
