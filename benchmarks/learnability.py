"""Learnability: what a supervised model from random init learns from a corpus, beside the trivial
floors on the same cross-subject test split.

    python benchmarks/learnability.py run --corpus corpus/ --hours 0.3 1 --contexts 16 100 \\
        --tasks pose action reid --runs runs/learn --out benchmarks/results/learnability.json
    python benchmarks/learnability.py floors corpus/            # labels only: the pose floors
    python benchmarks/learnability.py align corpus/             # labels on the maps' returns
    python benchmarks/learnability.py oracle corpus/ oracle/    # maps drawn from the labels
    python benchmarks/learnability.py identity corpus/          # re-ID without learning
    python benchmarks/learnability.py plot benchmarks/results/learnability.json --out curve.png
    python benchmarks/learnability.py merge runs/learn/rows_*.json --out all.json  # parallel jobs

``run`` trains each (hours, context, task) with ground-truth boxes in the fine-tune setting (the
whole network from random init) through rfworld's own ``train_pose`` / ``train_task`` and scores
the ``test`` split with ``evaluate``'s functions. Hours are seeded, nested subsets of the
``train`` split written as ``splits/learn_<hours>h.json`` into the corpus; a context of N frames
trains and scores clips of N frames. Each result is one row per metric, appended atomically to
``--out`` (a list of rows; a row already there for the same corpus, hours, context, task and
settings is kept and not run again, so a killed job resumes):

    radar, hours, identities, context_frames, task, metric, value, floor, card, commit, command
    (+ corpus, test_identities, pose_head, width, epochs, seconds, extra floors)

``--flip-test`` also scores pose with each clip's keypoints averaged with its mirror image's: rows
of their own, with ``flip_test`` true, from the same trained run.

Metrics and floors: pose ``root_relative_error_mm`` against the mean training pose (and, as
``floor_heading_known`` / ``floor_track_heading``, that pose turned to the true heading or to
the heading the track alone shows), ``error_mm`` against the mean keypoint offsets at the box;
action ``map_at_0.1`` / ``map_at_0.5`` against a detector that sees no input (class frequencies
and mean lengths); re-ID ``cmc_1`` / ``map`` against random embeddings. mAP and CMC as fractions.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

import h5py
import numpy as np

from rfworld.datasets.atomic import atomic_write_json
from rfworld.datasets.schema import (
    SPLITS_DIR,
    GridSpec,
    read_manifest,
    read_split,
)
from rfworld.datasets.sequence import encode_power, read_power
from rfworld.learning.augment import AUGMENTATIONS
from rfworld.learning.floors import (
    action_heading_pose_error_mm,
    axis_known_pose_error_mm,
    heading_pose_error_mm,
    heading_rad,
    track_heading_rad,
)
from rfworld.learning.inputs import STATIC_REMOVALS
from rfworld.learning.metrics import mean_pose_error_mm
from rfworld.learning.model import ACTION_HEADS, CROP_NETS, ENCODER_INPUTS, POSE_HEADS
from rfworld.learning.resident import HEATMAP_STORES
from rfworld.learning.tasks import evaluate_action, evaluate_reid, train_task
from rfworld.learning.tasks.pose import evaluate_pose, train_pose
from rfworld.learning.tasks.reid import BONES
from rfworld.learning.train_config import LR_SCHEDULES, TrainConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the benchmarks' shared modules
from provenance import card, commit  # noqa: E402

TASKS = ("pose", "action", "reid")

VARIANT_SETTINGS = ("pose_crop", "pose_crop_net", "pose_pool", "augment", "lr_schedule",
                    "roi_window_m", "task_pool", "room_adversary", "encoder_input",
                    "action_head", "reid_skeleton", "static_removal", "clip_jitter",
                    "lr", "seed")  # fmt: skip
VARIANT_DEFAULTS = {k: getattr(TrainConfig(), k) for k in VARIANT_SETTINGS}
"""Run settings beside hours, context, task, head and width, at ``TrainConfig``'s defaults: a run
or row that differs in any is another variant (its run directory and its line in the plot)."""

VARIANT_WORDS = {"pose_crop": "crop", "pose_pool": "pool", "roi_window_m": "window",
                 "task_pool": "taskpool", "room_adversary": "adversary",
                 "encoder_input": "encoder", "action_head": "action", "reid_skeleton": "skeleton",
                 "static_removal": "static", "clip_jitter": "jitter",
                 "lr": "lr", "seed": "seed"}  # fmt: skip
"""The word before a setting's value in a variant's name."""

ROW_DEFAULTS = VARIANT_DEFAULTS | {"flip_test": False}
"""What a row without a setting had: the variant defaults, and scores without the flip test
(the same trained run scored again, so not a variant of its own)."""


def variant(settings: dict) -> list[str]:
    """Words naming the settings of ``settings`` (a row, or a run's arguments) that differ from
    ``VARIANT_DEFAULTS``, e.g. ``["crop16", "mirror", "cosine"]``; a row without a setting has
    its default."""
    words = []
    for k, default in VARIANT_DEFAULTS.items():
        v = settings.get(k, default)
        if v != default:
            value = f"{v:g}" if isinstance(v, int | float) else str(v)
            words.append(f"{VARIANT_WORDS.get(k, '')}{value}" if k in VARIANT_WORDS else value)
    return words


def hours_split(corpus: Path, hours: float, seed: int = 0) -> tuple[str, float, list[str]]:
    """Writes ``splits/learn_<hours>h.json``: the fewest sequences of a seeded order of the
    ``train`` split that reach ``hours`` (all of it when it holds less; a smaller request is a
    prefix of a larger one). Returns the split's name, its hours of sequences and their ids."""
    entries = {e["id"]: e for e in read_manifest(corpus)["sequences"]}
    train = read_split(corpus, "train")
    order = [train[i] for i in np.random.default_rng(seed).permutation(len(train))]
    chosen, seconds = [], 0.0
    for sid in order:
        if chosen and seconds / 3600.0 >= hours:
            break
        chosen.append(sid)
        seconds += entries[sid]["frames"] / entries[sid]["fps"]
    name = f"learn_{hours:g}h"
    atomic_write_json(corpus / SPLITS_DIR / f"{name}.json", {"sequences": sorted(chosen)})
    return name, seconds / 3600.0, sorted(chosen)


def identities(corpus: Path, ids: list[str]) -> int:
    """Distinct identities in the sequences."""
    entries = {e["id"]: e for e in read_manifest(corpus)["sequences"]}
    return len({p for s in ids for p in entries[s]["subjects"]})


def _person_labels(corpus: Path, split: str) -> dict[str, np.ndarray]:
    """Every present person-frame of the split's first three people: ``keypoints`` [N, 14, 3] [m],
    ``action`` [N] (class, -1 between segments), ``track`` / ``two_sided`` [N] the track's heading
    [rad] (causal / over +-1 s; NaN where unknown)."""
    entries = {e["id"]: e for e in read_manifest(corpus)["sequences"]}
    out = {"keypoints": [], "action": [], "track": [], "two_sided": []}
    for sid in read_split(corpus, split):
        with h5py.File(corpus / entries[sid]["file"], "r") as f:
            k, here = f["labels/keypoints"][:, :3], f["labels/present"][:, :3]
            segments = f["labels/actions"][()].reshape(-1, 4)
        fps = float(entries[sid]["fps"])
        label = np.full(here.shape, -1)
        for who, cls, a, b in segments:
            if who < label.shape[1]:
                label[a:b, who] = cls
        out["action"].append(label[here])
        out["keypoints"].append(k[here])
        out["track"].append(track_heading_rad(k, here, fps)[here])
        out["two_sided"].append(track_heading_rad(k, here, fps, causal=False)[here])
    return {key: np.concatenate(v) for key, v in out.items()}


def pose_floors(corpus: Path, train_split: str = "train", test_split: str = "test") -> dict:
    """Labels only: the root-relative floors [mm] over every present person-frame of the test
    split (the first three people), and how well the track shows the heading."""
    classes = read_manifest(corpus)["action_classes"]
    train, test = _person_labels(corpus, train_split), _person_labels(corpus, test_split)
    k_train, k_test, action = train["keypoints"], test["keypoints"], test["action"]
    known, causal = heading_rad(k_test), test["track"]
    off = np.abs(np.angle(np.exp(1j * (causal - known))))
    seen = np.isfinite(off)
    by_action = {
        classes[c]: {
            "frames": int((action == c).sum()),
            "track_heading_median_error_deg": float(
                np.degrees(np.median(off[(action == c) & seen]))
            ),
        }
        for c in np.unique(action[seen])
        if c >= 0
    }
    return {
        "person_frames": len(k_test),
        "mean_pose_root_relative_error_mm": mean_pose_error_mm(k_train, k_test),
        "heading_known_root_relative_error_mm": heading_pose_error_mm(k_train, k_test, known),
        "axis_known_root_relative_error_mm": axis_known_pose_error_mm(k_train, k_test, known),
        "action_and_heading_known_root_relative_error_mm": action_heading_pose_error_mm(
            k_train, train["action"], k_test, action, known
        ),
        "track_heading_root_relative_error_mm": heading_pose_error_mm(k_train, k_test, causal),
        "track_heading_two_sided_root_relative_error_mm": heading_pose_error_mm(
            k_train, k_test, test["two_sided"]
        ),
        "track_heading_share": float(seen.mean()),
        "track_heading_median_error_deg": float(np.degrees(np.median(off[seen])))
        if seen.any()
        else float("nan"),
        "track_heading_within_30deg_share": float((off[seen] < np.radians(30)).mean())
        if seen.any()
        else float("nan"),
        "by_action": by_action,
    }


def _pixels(grid: GridSpec, depth_m: np.ndarray, cross_m: np.ndarray):
    """(row, col) pixel coordinates (centres at integers) of points on a view's grid."""
    (r0, _), (c0, _) = grid.extent_m
    dr, dc = grid.pixel_size_m()
    return (depth_m - r0) / dr - 0.5, (cross_m - c0) / dc - 0.5


def label_alignment(corpus: Path, split: str = "test", every: int = 3) -> dict:
    """Do the labels sit on the people's returns? Per view, over every ``every``-th frame of the
    split's one-person sequences: the strongest pixel of the map with each pixel's median over the
    sequence removed (the moving returns), and its distance [pixels] to the nearest keypoint
    projected as the README states (horizontal: depth hypot(y, z), azimuth x; vertical: depth
    hypot(x, y), elevation z), and its offset from the projected pelvis [m]."""
    manifest = read_manifest(corpus)
    grids = {k: GridSpec.from_dict(v) for k, v in manifest["grids"].items()}
    entries = {e["id"]: e for e in manifest["sequences"]}
    near: dict[str, list] = {v: [] for v in grids}
    pelvis: dict[str, list] = {v: [] for v in grids}
    for sid in read_split(corpus, split):
        with h5py.File(corpus / entries[sid]["file"], "r") as f:
            if f["labels/present"].shape[1] != 1:
                continue
            k = f["labels/keypoints"][:, 0]
            frames = np.flatnonzero(f["labels/present"][:, 0])[::every]
            for view, g in grids.items():
                power = read_power(f[f"radar/{view}"])
                moving = np.abs(power - np.median(power, 0))
                x, y, z = k[..., 0], k[..., 1], k[..., 2]
                depth, cross = (np.hypot(y, z), x) if view == "horizontal" else (np.hypot(x, y), z)
                rows, cols = _pixels(g, depth, cross)  # [T, 14]
                dr, dc = g.pixel_size_m()
                for t in frames:
                    i, j = np.unravel_index(np.argmax(moving[t]), moving[t].shape)
                    near[view].append(np.min(np.hypot(rows[t] - i, cols[t] - j)))
                    pr, pc = rows[t, [8, 11]].mean(), cols[t, [8, 11]].mean()
                    pelvis[view].append(((i - pr) * dr, (j - pc) * dc))
    out = {}
    for view in grids:
        if not near[view]:
            continue
        d, o = np.array(near[view]), np.array(pelvis[view])
        out[view] = {
            "frames": len(d),
            "peak_to_nearest_keypoint_median_px": float(np.median(d)),
            "peak_within_2px_of_a_keypoint_share": float((d < 2).mean()),
            "peak_minus_pelvis_median_m": [float(v) for v in np.median(o, 0)],
        }
    return out


ORACLE_SIGMA_PX = 0.75
"""[pixels] width of each keypoint's spot on an oracle map."""


def oracle_corpus(src: Path, dst: Path) -> Path:
    """A copy of corpus ``src`` whose maps are drawn from its labels: every keypoint of every
    present person a Gaussian spot (``ORACLE_SIGMA_PX``) of 1 nW, projected as the README
    states, on a 1e-15 W floor. A radar that resolved every joint as an unlabelled point: what a
    learner reaches on it bounds what any radar's maps of these scenes can teach it."""
    import shutil

    if dst.exists():
        raise SystemExit(f"oracle: {dst} exists")
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("tracker"))
    manifest = read_manifest(dst)
    grids = {k: GridSpec.from_dict(v) for k, v in manifest["grids"].items()}
    from rfworld.datasets.sequence import file_sha256

    for e in manifest["sequences"]:
        path = dst / e["file"]
        with h5py.File(path, "r+") as f:
            k, here = f["labels/keypoints"][()], f["labels/present"][()]
            x, y, z = k[..., 0], k[..., 1], k[..., 2]
            for view, g in grids.items():
                depth, cross = (np.hypot(y, z), x) if view == "horizontal" else (np.hypot(x, y), z)
                rows, cols = _pixels(g, depth, cross)  # [T, P, 14]
                ri, ci = np.arange(g.shape[0]), np.arange(g.shape[1])
                wr = np.exp(-((ri - rows[..., None]) ** 2) / (2 * ORACLE_SIGMA_PX**2))
                wc = np.exp(-((ci - cols[..., None]) ** 2) / (2 * ORACLE_SIGMA_PX**2))
                wr = wr * here[..., None, None]  # absent people draw nothing
                maps = np.einsum("tpkr,tpkc->trc", wr, wc) * 1e-9 + 1e-15
                stored = f[f"radar/{view}"]
                stored[...] = encode_power(maps, stored.attrs.get("storage", "float32"))
        e["sha256"] = file_sha256(path)
    manifest["config"] = {**manifest.get("config", {}), "oracle_maps": True}
    atomic_write_json(dst / "manifest.json", manifest)
    return dst


IDENTITY_WINDOW = (2.4, 16)
"""([m] side, samples per side) of the map window around each box the identity probe reads."""


def _identity_items(corpus: Path, split: str, clip: int) -> dict[str, np.ndarray]:
    """Per clip of ``clip`` frames and person present in at least half of it: the clip means of
    the 13 bone lengths and the height span [m] (labels), and of each view's map window at the
    box, raw and with each pixel's median over the sequence removed (log power)."""
    import torch

    from rfworld.learning.inputs import window_boxes
    from rfworld.learning.roi_align import roi_align

    manifest = read_manifest(corpus)
    grids = {k: GridSpec.from_dict(v) for k, v in manifest["grids"].items()}
    entries = {e["id"]: e for e in manifest["sequences"]}
    side, n = IDENTITY_WINDOW
    out: dict[str, list] = {
        k: [] for k in ("bones", "height", "raw", "static_removed", "id", "seq")
    }
    for sid in read_split(corpus, split):
        with h5py.File(corpus / entries[sid]["file"], "r") as f:
            kp, here = f["labels/keypoints"][()], f["labels/present"][()]
            pid = f["labels/person_ids"][()]
            boxes = {v: f[f"labels/boxes_{v}"][()] for v in grids}
            maps = {v: np.log10(read_power(f[f"radar/{v}"]) + 1e-18) for v in grids}
        removed = {v: maps[v] - np.median(maps[v], 0, keepdims=True) for v in grids}
        for s in range(0, kp.shape[0] - clip + 1, clip):
            for person in range(kp.shape[1]):
                h = here[s : s + clip, person]
                if h.sum() < clip // 2:
                    continue
                k = kp[s : s + clip, person][h]
                out["bones"].append(
                    [np.linalg.norm(k[:, a] - k[:, b], axis=-1).mean() for a, b in BONES]
                )
                out["height"].append((k[..., 2].max(-1) - k[..., 2].min(-1)).mean())
                for name, src in (("raw", maps), ("static_removed", removed)):
                    parts = []
                    for v in grids:
                        x = src[v][s : s + clip][h]
                        box = torch.tensor(boxes[v][s : s + clip, person][h], dtype=torch.float32)
                        roi = window_boxes(box, grids[v], side)
                        crop = roi_align(torch.tensor(x, dtype=torch.float32)[:, None], roi, (n, n))
                        parts.append(crop.mean(0).flatten().numpy())
                    d = np.concatenate(parts)
                    out[name].append(d - d.mean())
                out["id"].append(int(pid[person]))
                out["seq"].append(sid)
    return {k: np.asarray(v, dtype=object if k == "seq" else float) for k, v in out.items()}


def identity_probe(corpus: Path, clip: int = 30) -> dict:
    """Re-ID with no learning on the ``reid_query`` / ``reid_gallery`` split: nearest neighbours
    (cosine, ``metrics.reid_scores``) on the labels' bone lengths, on the height span alone, and on
    each view's map window at the box (raw, and static-removed), beside random embeddings. What
    separates identities in the scenes, and how much of it the maps show without training."""
    from rfworld.learning.floors import reid_chance
    from rfworld.learning.metrics import reid_scores

    q = _identity_items(corpus, "reid_query", clip)
    g = _identity_items(corpus, "reid_gallery", clip)
    chance = reid_chance(q["id"], q["seq"], g["id"], g["seq"])
    result = {
        "corpus": corpus.name, "clip_frames": clip, "queries": len(q["id"]),
        "gallery_items": len(g["id"]), "query_identities": len(set(q["id"].astype(int))),
        "chance_cmc_1": chance.cmc_1, "chance_map": chance.mean_ap, "commit": commit(),
    }  # fmt: skip
    for name in ("bones", "height", "raw", "static_removed"):
        qa, ga = q[name], g[name]
        if name in ("bones", "height"):  # in units of the gallery's spread
            qa, ga = qa.reshape(len(qa), -1), ga.reshape(len(ga), -1)
            mu, sd = ga.mean(0), ga.std(0) + 1e-9
            qa, ga = (qa - mu) / sd, (ga - mu) / sd
            if name == "height":  # one number: on a circle, so cosine distance orders by it
                qa, ga = np.c_[np.cos(qa), np.sin(qa)], np.c_[np.cos(ga), np.sin(ga)]
        score = reid_scores(qa, q["id"], q["seq"], ga, g["id"], g["seq"])
        result[name] = {"cmc_1": score.cmc[1], "cmc_5": score.cmc[5], "map": score.mean_ap}
    return result


def _rows_of(task: str, values: dict) -> list[tuple[str, float, float, dict]]:
    """(metric, value, floor, extra) of one evaluation."""
    if task == "pose":
        extra = {
            "floor_heading_known": values["heading_known_root_relative_error_mm"],
            "floor_track_heading": values["track_heading_root_relative_error_mm"],
            "root_error_mm": values["root_error_mm"],
        } | {
            k: values[v]
            for k, v in (
                ("floor_axis_known", "axis_known_root_relative_error_mm"),
                ("heading_median_error_deg", "heading_median_error_deg"),
                ("heading_within_30deg_share", "heading_within_30deg_share"),
                ("heading_reversed_share", "heading_reversed_share"),
            )
            if v in values  # evaluations from before these were measured lack them
        }
        return [
            ("root_relative_error_mm", values["root_relative_error_mm"],
             values["mean_pose_root_relative_error_mm"], extra),
            ("error_mm", values["mean_error_mm"], values["box_mean_pose_error_mm"], {}),
        ]  # fmt: skip
    if task == "action":
        return [
            (f"map_at_{t}", values[f"map_at_{t}"], values[f"prior_map_at_{t}"], {})
            for t in ("0.1", "0.5")
        ]
    room = {
        k: values[k]
        for k in ("nearest_same_room_share", "same_room_chance")
        if k in values  # evaluations from before this was measured lack it
    }

    def bone_figures(v: dict, prefix: str) -> dict:
        return {
            f"{prefix}{name}_{k}": v[name][k]
            for name in ("true_bones", "bones")
            if name in v  # only with a bone head (and not before it was measured)
            for k in ("cmc_1", "map")
        }

    bones = bone_figures(values, "") | {
        k: values[k] for k in ("bone_error_cm", "bone_spread_cm") if k in values
    }
    track = values.get("track", {})  # whole tracks (not before they were measured)
    bones |= {f"track_{k}": v for k, v in track.items() if not isinstance(v, dict)}
    bones |= bone_figures(track, "track_")
    return [
        (
            "cmc_1",
            values["cmc_1"],
            values["chance_cmc_1"],
            {"queries": values["queries"], **room, **bones},
        ),
        ("map", values["map"], values["chance_map"], {}),
    ]


def _train_and_score(task, corpus, run, cfg, device, flip_test: bool = False) -> dict:
    """The run's test scores (``eval.json``; the pose flip test's ``eval_flip.json``, from the
    same training), training it first where it has not finished."""
    done = run / ("eval_flip.json" if flip_test else "eval.json")
    if done.is_file():
        return json.loads(done.read_text())
    finished = (run / "metrics.json").is_file()
    resume = (run / "last.pt").is_file()
    if task == "pose":
        if not finished:
            train_pose(
                corpus, run, cfg, setting="finetune", device=device, resume=resume, progress=False
            )
        ckpt = run / "best.pt" if (run / "best.pt").is_file() else run / "last.pt"
        values = evaluate_pose(
            ckpt, corpus, "test", device, num_workers=cfg.num_workers, flip_test=flip_test
        )
    else:
        train_task(
            task, corpus, run, cfg, setting="finetune", device=device, resume=resume, progress=False
        )
        values = (evaluate_action if task == "action" else evaluate_reid)(
            run / "last.pt", corpus, device=device, num_workers=cfg.num_workers
        )
    atomic_write_json(done, values)
    return values


def _row_key(a, corpus: Path, radar: str, hours: float, context: int, task: str, epochs: int):
    """The settings that name a row (rows of another key are other runs)."""
    key = {
        "corpus": corpus.name, "radar": radar, "hours": round(hours, 3),
        "context_frames": context, "task": task, "pose_head": a.pose_head,
        "pose_crop": a.pose_crop, "pose_crop_net": a.pose_crop_net,
        "pose_pool": a.pose_pool, "augment": a.augment,
        "lr_schedule": a.lr_schedule, "width": a.width, "epochs": epochs,
        "roi_window_m": a.roi_window_m, "task_pool": a.task_pool,
        "room_adversary": a.room_adversary,
        "encoder_input": a.encoder_input, "clip_jitter": a.clip_jitter, "lr": a.lr,
        "seed": a.seed, "flip_test": False,
    }  # fmt: skip
    if task == "action":  # the action head's decoder: no setting of other tasks
        key["action_head"] = a.action_head
    if task == "reid" and a.reid_skeleton:  # rows before the option had none
        key["reid_skeleton"] = a.reid_skeleton
    if a.static_removal != "none":  # rows before the option had none
        key["static_removal"] = a.static_removal
    return key


def _run_config(a, task: str, context: int, batch: int, epochs: int, split: str) -> TrainConfig:
    """The training settings of one run (ground-truth boxes, no gate, clips tiling the split)."""
    return TrainConfig(
        epochs=epochs, batch_size=batch, clip_len=context, stride=context,
        width=a.width, boxes="truth", box_gate_m=0.0, split=split, seed=a.seed,
        pose_head=a.pose_head, pose_pool=a.pose_pool, num_workers=a.num_workers,
        pose_crop=a.pose_crop, pose_crop_net=a.pose_crop_net, augment=a.augment,
        lr_schedule=a.lr_schedule, lr=a.lr, roi_window_m=a.roi_window_m,
        task_pool=a.task_pool, room_adversary=a.room_adversary,
        reid_skeleton=a.reid_skeleton if task == "reid" else 0.0,
        encoder_input=a.encoder_input, action_head=a.action_head,
        static_removal=a.static_removal, clip_jitter=a.clip_jitter,
        heatmap_store=a.heatmap_store,
    )  # fmt: skip


def _has_row(rows: list[dict], key: dict) -> bool:
    """Whether ``rows`` hold a row of ``key`` (a row without a setting has its default)."""
    return any(all(r.get(k, ROW_DEFAULTS.get(k)) == v for k, v in key.items()) for r in rows)


def run(a: argparse.Namespace) -> list[dict]:
    corpus = Path(a.corpus)
    manifest = read_manifest(corpus)
    oracle = manifest.get("config", {}).get("oracle_maps", False)
    radar = a.radar or manifest["radar"]["name"] + ("_oracle" if oracle else "")
    out = Path(a.out)
    rows = json.loads(out.read_text()) if out.is_file() else []
    command = shlex.join(["python", "benchmarks/learnability.py", *sys.argv[1:]])
    test_ids = identities(corpus, read_split(corpus, "test"))
    for hours in a.hours:
        split, got_hours, chosen = hours_split(corpus, hours)
        train_ids = identities(corpus, chosen)
        picked = set(chosen)
        frames = sum(e["frames"] for e in manifest["sequences"] if e["id"] in picked)
        for context in a.contexts:
            batch = max(1, a.batch_frames // context)
            epochs = max(a.epochs, int(np.ceil(a.min_steps * batch * context / max(frames, 1))))
            for task in a.tasks:
                trained = _row_key(a, corpus, radar, got_hours, context, task, epochs)
                extra = "".join(f"_{w}" for w in variant(trained))
                tag = f"{corpus.name}_{split}_c{context}_{task}_{a.pose_head}{extra}_w{a.width}_e{epochs}"
                cfg = _run_config(a, task, context, batch, epochs, split)
                keys = [trained]
                if a.flip_test and task == "pose":  # the same run scored again: rows of its own
                    keys.append(trained | {"flip_test": True})
                for key in keys:
                    if _has_row(rows, key):
                        print(f"kept: {key}")
                        continue
                    t0 = time.perf_counter()
                    values = _train_and_score(
                        task, corpus, Path(a.runs) / tag, cfg, a.device, key["flip_test"]
                    )
                    seconds = time.perf_counter() - t0
                    for metric, value, floor, more in _rows_of(task, values):
                        rows.append(
                            key | {
                                "identities": train_ids, "test_identities": test_ids,
                                "metric": metric, "value": float(value), "floor": float(floor),
                                "card": card(a.device), "commit": commit(), "command": command,
                                "seconds": round(seconds, 1), "batch_size": batch,
                                "heatmap_store": a.heatmap_store, **more,
                            }
                        )  # fmt: skip
                        print(f"{radar} {got_hours:.2f} h c{context} {task} {metric}"
                              f"{' (flip test)' if key['flip_test'] else ''}: "
                              f"{value:.4g} (floor {floor:.4g})", flush=True)  # fmt: skip
                    atomic_write_json(out, rows)
    return rows


def merge(paths: list[str], out: str) -> list[dict]:
    """Rows of several ``run`` outputs (and of ``out`` itself, if it exists) in one list, a row
    repeated across files kept once."""
    rows, seen = [], set()
    for path in [out, *paths]:
        if not Path(path).is_file():
            continue
        for r in json.loads(Path(path).read_text()):
            key = json.dumps(
                {k: v for k, v in r.items() if k not in ("seconds", "command")}, sort_keys=True
            )
            if key not in seen:
                seen.add(key)
                rows.append(r)
    atomic_write_json(out, rows)
    return rows


PLOT_MARKERS = {"lowres": "s", "lowres_oracle": "^", "rfpose": "o", "hires": "D"}
"""The plot's marker per radar (one shape per radar, one colour per run setting)."""


def plot(a: argparse.Namespace) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = json.loads(Path(a.json).read_text())
    panels = [("pose", "root_relative_error_mm", "root-relative error / mean-pose floor", 0.5),
              ("action", "map_at_0.1", "mAP@0.1", 0.6), ("reid", "cmc_1", "CMC-1", 0.6)]  # fmt: skip
    fig, axes = plt.subplots(1, 3, figsize=(16, 8.5))
    for ax, (task, metric, label, target) in zip(axes, panels, strict=True):
        sel = [r for r in rows if r["task"] == task and r["metric"] == metric]

        def group(r):  # a series: one setting, its points the hours
            flip = ["flip test"] if r.get("flip_test") else []
            head = " ".join([r.get("pose_head", ""), *variant(r), *flip, f"w{r.get('width', 16)}"])
            return r["radar"], r.get("corpus", ""), r["context_frames"], head, r.get("epochs", 0)

        groups = sorted({group(r) for r in sel})
        ax.set_prop_cycle(color=plt.get_cmap("tab20").colors)
        for g in groups:
            pts = sorted((r["hours"], r["value"], r["floor"]) for r in sel if group(r) == g)
            h, v, f = (np.array(x) for x in zip(*pts, strict=True))
            name = f"{g[0]} {g[1]}, {g[2]} frames {g[3]}" + (f", {g[4]} epochs" if g[4] else "")
            style = PLOT_MARKERS.get(g[0], "o") + "-"
            if task == "pose":  # corpora differ in their floors: the ratio compares them
                ax.plot(h, v / f, style, label=name)
            else:
                line = ax.plot(h, v, style, label=name)[0]
                ax.plot(h, f, "x--", color=line.get_color(), alpha=0.5)
        ax.axhline(target, color="k", lw=0.8, ls=":")
        if task == "pose":
            ax.axhline(1.0, color="k", lw=0.8)
        ax.set_xscale("log")
        ax.set_xticks([0.1, 0.3, 1, 3, 10], ["0.1", "0.3", "1", "3", "10"])
        ax.minorticks_off()
        ax.set_xlabel("training data [h]")
        ax.set_ylabel(label)
        ax.set_title(f"{task} (dotted: target" + ("" if task == "pose" else "; x: floor") + ")")
        if groups:
            ax.legend(fontsize=6.5, loc="upper center", bbox_to_anchor=(0.5, -0.12))
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="train and score; rows appended to --out")
    r.add_argument("--corpus", required=True)
    r.add_argument("--radar", default="", help="label of the rows (default: the manifest's)")
    r.add_argument("--hours", type=float, nargs="+", default=[1.0], help="training data [h]")
    r.add_argument("--contexts", type=int, nargs="+", default=[100], help="clip lengths [frames]")
    r.add_argument("--tasks", nargs="+", choices=TASKS, default=list(TASKS))
    r.add_argument("--epochs", type=int, default=10, help="epochs at least [count]")
    r.add_argument("--min-steps", type=int, default=0, help="optimiser steps at least [count]")
    r.add_argument("--batch-frames", type=int, default=3200, help="frames per batch [count]")
    r.add_argument("--width", type=int, default=16)
    r.add_argument("--lr", type=float, default=1e-3)
    r.add_argument("--pose-head", default="frame", choices=POSE_HEADS)
    r.add_argument("--pose-pool", type=int, default=2)
    r.add_argument("--pose-crop", type=int, default=0, help="input crop the head reads [pixels]")
    r.add_argument("--pose-crop-net", default="conv", choices=CROP_NETS, help="crop reader")
    r.add_argument("--roi-window-m", type=float, default=0.0, help="fixed ROI window [m]; 0: box")
    r.add_argument("--task-pool", type=int, default=1, help="action/re-ID ROI bins per axis")
    r.add_argument("--encoder-input", default="map", choices=ENCODER_INPUTS, help="task encoder")
    r.add_argument("--action-head", default=VARIANT_DEFAULTS["action_head"], choices=ACTION_HEADS,
                   help="action decoder")  # fmt: skip
    r.add_argument("--room-adversary", type=float, default=0.0, help="re-ID room discriminator")
    r.add_argument("--reid-skeleton", type=float, default=0.0, help="re-ID bone-length loss weight")
    r.add_argument("--static-removal", choices=STATIC_REMOVALS, default="none",
                   help="the input's static scene: none (kept) or clip (each pixel's median off)")  # fmt: skip
    r.add_argument("--augment", default="none", choices=AUGMENTATIONS)
    r.add_argument("--lr-schedule", default="constant", choices=LR_SCHEDULES)
    r.add_argument("--clip-jitter", type=int, default=0, help="training clips' shift [frames]")
    r.add_argument("--flip-test", action="store_true", help="pose: mirror-averaged keypoints")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--num-workers", type=int, default=4)
    r.add_argument(
        "--heatmap-store",
        default="files",
        choices=HEATMAP_STORES,
        help="training maps from the files or held on the device (a speed setting)",
    )
    r.add_argument("--device", default="cpu")
    r.add_argument("--runs", required=True, help="run directories (kept: a killed job resumes)")
    r.add_argument("--out", required=True, help="rows JSON (appended)")
    f = sub.add_parser("floors", help="the pose floors of a corpus's test split (labels only)")
    f.add_argument("corpus")
    f.add_argument("--out", default="")
    al = sub.add_parser("align", help="the strongest moving return against the labels")
    al.add_argument("corpus")
    al.add_argument("--split", default="test")
    al.add_argument("--out", default="")
    i = sub.add_parser("identity", help="re-ID by nearest neighbours on labels and raw maps")
    i.add_argument("corpus")
    i.add_argument("--out", default="")
    o = sub.add_parser("oracle", help="a copy of a corpus with maps drawn from its labels")
    o.add_argument("corpus")
    o.add_argument("out")
    m = sub.add_parser("merge", help="rows of several run outputs into one file")
    m.add_argument("files", nargs="+")
    m.add_argument("--out", required=True)
    g = sub.add_parser("plot", help="error against hours from the rows")
    g.add_argument("json")
    g.add_argument("--out", required=True)
    a = p.parse_args(argv)
    if a.cmd == "run":
        run(a)
    elif a.cmd == "oracle":
        print(f"oracle corpus in {oracle_corpus(Path(a.corpus), Path(a.out))}")
    elif a.cmd == "merge":
        print(f"{len(merge(a.files, a.out))} rows in {a.out}")
    elif a.cmd in ("floors", "align", "identity"):
        if a.cmd == "floors":
            res = pose_floors(Path(a.corpus))
        elif a.cmd == "align":
            res = label_alignment(Path(a.corpus), a.split)
        else:
            res = identity_probe(Path(a.corpus))
        print(json.dumps(res, indent=2))
        if a.out:
            atomic_write_json(a.out, res)
    else:
        plot(a)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
