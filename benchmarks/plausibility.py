"""Motion plausibility over generated timelines: body-furniture and body-body penetration (MuJoCo
collision detection), feet below the floor, per action; joint and root speeds against the limits
(10 m/s for any joint outside jump, punch, kick and fall; 3 m/s for the root outside jog and
fall); the share of still frames (stand, sit, lie) whose chest wall moves.

python benchmarks/plausibility.py --episodes 30 --seconds 30 --out benchmarks/results/plausibility.json
python benchmarks/plausibility.py --corpus 10 30 --out benchmarks/results/plausibility_corpus.json
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from rfworld.datasets.atomic import atomic_write_json
from rfworld.sim import draw_identity
from rfworld.sim.episode import episode_of
from rfworld.sim.plausibility import FurnitureContacts, body_body_penetration_m
from rfworld.sim.room_generator import ROOM_KINDS, generate_room
from rfworld.sim.timeline import simulate_performers

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the benchmarks' shared modules
from provenance import commit  # noqa: E402

LIMIT_M = 0.02
"""Penetration [m] counted as a violation."""

JOINT_LIMIT_MPS, ROOT_LIMIT_MPS = 10.0, 3.0
"""Speed limits [m/s] of any keypoint and of the root (hip midpoint, horizontal)."""

FAST_ACTIONS, LOOSE_ROOT_ACTIONS = ("jump", "punch", "kick", "fall"), ("jog", "fall")
"""Actions exempt from the joint limit, and from the root limit."""

STILL_ACTIONS = ("stand", "sit", "lie")


def _speeds(p, fps: float) -> dict:
    """Per frame pair: fastest keypoint and root speed [m/s], and whether either frame is exempt."""
    kp = np.stack(p.keypoints)
    joint = np.linalg.norm(np.diff(kp, axis=0), axis=-1).max(-1) * fps
    root = np.linalg.norm(np.diff(kp[:, [8, 11], :2].mean(1), axis=0), axis=-1) * fps
    pairs = list(zip(p.labels[:-1], p.labels[1:], strict=True))
    fast = np.array([a in FAST_ACTIONS or b in FAST_ACTIONS for a, b in pairs])
    loose = np.array([a in LOOSE_ROOT_ACTIONS or b in LOOSE_ROOT_ACTIONS for a, b in pairs])
    return {"joint": joint[~fast], "root": root[~loose]}


def _summary(depths: list[float]) -> dict:
    d = np.asarray(depths)
    return {
        "frames": len(d),
        "share_over_2cm": float((d > LIMIT_M).mean()) if len(d) else 0.0,
        "max_m": float(d.max(initial=0.0)),
    }


def _speed_summary(speeds: np.ndarray, limit: float) -> dict:
    return {
        "limit": limit,
        "frame_pairs": len(speeds),
        "over_limit": int((speeds > limit).sum()),
        "max": float(speeds.max(initial=0.0)),
        "p99": float(np.percentile(speeds, 99)) if len(speeds) else 0.0,
    }


def episode_jobs(episodes: int, seconds: float, max_people: int) -> list[tuple]:
    """(room, identities, seconds, seed) of ``episodes`` timelines in generated rooms."""
    jobs = []
    for k in range(episodes):
        room = generate_room(f"p{k}", list(ROOM_KINDS)[k % len(ROOM_KINDS)], k)
        people = 1 + k % max_people
        jobs.append((room, [draw_identity(3 * k + i, 0) for i in range(people)], seconds, k))
    return jobs


def corpus_jobs(rooms: int, subjects: int) -> list[tuple]:
    """(room, identities, seconds, seed) of every sequence ``generate_dataset --rooms R
    --subjects S`` simulates (its defaults otherwise): the same rooms, people and seeds."""
    from rfworld.pipeline import CorpusConfig, make_room, plan_sequences

    cfg = CorpusConfig(rooms=rooms, subjects=subjects)
    made = {}
    jobs = []
    for item in plan_sequences(cfg):
        if item.room not in made:
            made[item.room] = make_room(cfg, item.room)
        people = [draw_identity(i, cfg.seed) for i in item.subjects]
        jobs.append((made[item.room], people, cfg.duration_s, item.seed))
    return jobs


def run(jobs: list[tuple], max_people: int) -> dict:
    furniture = defaultdict(list)
    body_body = defaultdict(list)
    floor = []
    joint, root, still, still_moving = [], [], 0, 0
    for room, ids, seconds, seed in jobs:
        people = len(ids)
        performers = simulate_performers(room, ids, seconds, 30.0, seed=seed)
        for p, person in zip(performers, episode_of(room, performers, seed).people, strict=True):
            speeds = _speeds(p, 30.0)
            joint.append(speeds["joint"])
            root.append(speeds["root"])
            labels = np.array(p.labels)
            calm = np.isin(labels[1:], STILL_ACTIONS)
            still += int(calm.sum())
            still_moving += int((np.diff(person.vitals.chest_m)[calm] != 0).sum())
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
        "commit": commit(),
        "command": "python " + " ".join(sys.argv),
        "episodes": len(jobs),
        "seconds_per_episode": sorted({j[2] for j in jobs}),
        "max_people": max_people,
        "body_furniture": {"all": _summary(all_f)}
        | {a: _summary(v) for a, v in sorted(furniture.items())},
        "body_body": {
            a: _summary(v) for a, v in sorted(body_body.items()) if max(v) > 0 or a == "all"
        },
        "joint_speed_mps": _speed_summary(np.concatenate(joint), JOINT_LIMIT_MPS),
        "root_speed_mps": _speed_summary(np.concatenate(root), ROOT_LIMIT_MPS),
        "still_frames": still,
        "still_frames_with_chest_motion_share": still_moving / max(still, 1),
        "lowest_surface_point_m": min(z for _, z in floor),
        "lowest_surface_point_outside_falls_m": min(z for a, z in floor if a != "fall"),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seconds", type=float, default=30.0, help="length of each episode [s]")
    p.add_argument("--max-people", type=int, default=3)
    p.add_argument(
        "--corpus", nargs=2, type=int, metavar=("ROOMS", "SUBJECTS"),
        help="instead: every sequence generate_dataset --rooms ROOMS --subjects SUBJECTS simulates",
    )  # fmt: skip
    p.add_argument("--out", default=None)
    a = p.parse_args()
    jobs = corpus_jobs(*a.corpus) if a.corpus else episode_jobs(a.episodes, a.seconds, a.max_people)
    result = run(jobs, a.max_people)
    print(json.dumps(result, indent=1))
    if a.out:
        atomic_write_json(a.out, result)


if __name__ == "__main__":
    main()
