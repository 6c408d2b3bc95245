"""How much of the pose a corpus's maps hold, measured by learners that cannot fail to fit: ridge
regression and a small MLP from each view's map window at the ground-truth box to the
root-relative keypoints, beside the mean-pose floors of the same cross-subject test split.

    python benchmarks/pose_probe.py corpus/ --out benchmarks/results/pose_probe.json

Each present, boxed person-frame (every ``--every``-th frame) gives one item: each view's log-power
map sampled over a ``WINDOW`` square [m] around the box centre (ROI Align, as the network's heads
sample it), flattened. ``frame`` features are that window alone; ``context`` features add the
window's mean and standard deviation over the ``CONTEXT`` frames on each side (where the person is
present): where the body was and what moved, over a second. Targets are the 14 keypoints relative
to the root (the hips' mean) in the radar frame [m]. Ridge regression (inputs standardised, the
penalty chosen on the ``val`` split) has a global optimum; the MLP (two hidden layers of
``HIDDEN``, Adam, the step with the best validation error kept) is what a small network reaches in
seconds. If these learners beat the project's convolutional network trained on the same corpus,
the network, not the maps, is what stops learning; if they stay at the floor, the maps hold little
pose at this resolution.

Rows: ``features``, ``model``, ``test_root_relative_error_mm``, ``train_root_relative_error_mm``
beside ``floor`` (mean pose), ``floor_heading_known`` and ``floor_axis_known`` (the heading's
axis without its sign), how the predicted bodies' heading agrees with the truth
(``test_heading_*``: median error, share reversed by more than 150 deg, share within 30 deg),
with the corpus, its radar, the item counts, the card (CPU) and the commit.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import torch

from rfworld.datasets.atomic import atomic_write_json
from rfworld.datasets.schema import manifest_grids, read_manifest, read_split
from rfworld.datasets.sequence import read_power
from rfworld.learning.floors import (
    axis_known_pose_error_mm,
    heading_agreement,
    heading_pose_error_mm,
    heading_rad,
)
from rfworld.learning.inputs import POWER_FLOOR_W, window_boxes
from rfworld.learning.metrics import mean_pose_error_mm, root_relative
from rfworld.learning.roi_align import roi_align

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the benchmarks' shared modules
from provenance import card, commit  # noqa: E402

WINDOW = (2.4, 16)
"""([m] side, samples per side) of each view's map window around the box."""

CONTEXT = 15
"""Frames on each side over which the ``context`` features take the window's mean and spread."""

HIDDEN = 512
"""Units of each of the MLP's two hidden layers."""

RIDGE_PENALTIES = tuple(10.0**k for k in range(-4, 3))
"""Ridge penalties tried (on standardised inputs; the one with the best validation error kept)."""


def _running(x: np.ndarray, w: np.ndarray, reach: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation over frames t - reach .. t + reach of ``x`` [T, F], weighted
    by ``w`` [T] (1 where the person is present)."""

    def window_sum(a):
        c = np.concatenate([np.zeros((1, *a.shape[1:])), np.cumsum(a, 0)])
        t = np.arange(len(a))
        hi, lo = np.minimum(t + reach + 1, len(a)), np.maximum(t - reach, 0)
        return c[hi] - c[lo]

    n = np.maximum(window_sum(w[:, None]), 1.0)
    mean = window_sum(x * w[:, None]) / n
    var = window_sum(x**2 * w[:, None]) / n - mean**2
    return mean, np.sqrt(np.maximum(var, 0.0))


def probe_items(corpus: Path, split: str, every: int = 1) -> dict[str, np.ndarray]:
    """Per present, boxed person-frame of ``split`` (every ``every``-th frame): ``frame`` [N, F]
    and ``context`` [N, 3 F] features and ``keypoints`` [N, 14, 3] [m]."""
    manifest = read_manifest(corpus)
    grids = manifest_grids(manifest)
    entries = {e["id"]: e for e in manifest["sequences"]}
    side, n = WINDOW
    out: dict[str, list] = {"frame": [], "context": [], "keypoints": []}
    for sid in read_split(corpus, split):
        with h5py.File(corpus / entries[sid]["file"], "r") as f:
            kp, here = f["labels/keypoints"][()], f["labels/present"][()]
            boxes = {v: f[f"labels/boxes_{v}"][()] for v in grids}
            maps = {v: np.log10(read_power(f[f"radar/{v}"]) + POWER_FLOOR_W) for v in grids}
        for person in range(kp.shape[1]):
            ok = here[:, person].astype(bool)
            for v in grids:
                b = boxes[v][:, person]
                ok &= (b[:, 2] > b[:, 0]) & (b[:, 3] > b[:, 1])
            if not ok.any():
                continue
            crops = []
            for v in grids:
                box = torch.tensor(boxes[v][:, person], dtype=torch.float32)
                x = torch.tensor(maps[v], dtype=torch.float32)[:, None]
                roi = window_boxes(box, grids[v], side)
                crops.append(roi_align(x, roi, (n, n)).flatten(1).numpy())
            x = np.concatenate(crops, 1).astype(np.float64)  # [T, F]
            mean, spread = _running(x, ok.astype(np.float64), CONTEXT)
            keep = np.flatnonzero(ok)[::every]
            out["frame"].append(x[keep])
            out["context"].append(np.concatenate([x, mean, spread], 1)[keep])
            out["keypoints"].append(kp[keep, person])
    return {k: np.concatenate(v).astype(np.float32) for k, v in out.items()}


def _error_mm(pred: np.ndarray, true: np.ndarray) -> float:
    """Mean root-relative keypoint distance [mm] of flattened root-relative poses [N, 42] [m]."""
    return float(np.linalg.norm((pred - true).reshape(len(true), -1, 3), axis=-1).mean() * 1000)


def ridge(train, val, test) -> dict:
    """Ridge regression of root-relative poses on standardised features; each argument is (X, Y)
    with Y [N, 42] [m]. Returns the errors [mm] on the three sets and the chosen penalty."""
    (x, y), (xv, yv), (xt, yt) = train, val, test
    mu, sd = x.mean(0), x.std(0) + 1e-6
    ym = y.mean(0)
    a = ((x - mu) / sd).astype(np.float64)
    gram, rhs = a.T @ a, a.T @ (y - ym)
    best = None
    for lam in RIDGE_PENALTIES:
        w = np.linalg.solve(gram / len(a) + lam * np.eye(len(gram)), rhs / len(a))
        err = _error_mm(((xv - mu) / sd) @ w + ym, yv)
        if best is None or err < best[0]:
            best = (err, lam, w)
    _, lam, w = best
    return {
        "penalty": lam,
        "train_root_relative_error_mm": _error_mm(a @ w + ym, y),
        "val_root_relative_error_mm": best[0],
        "test_root_relative_error_mm": _error_mm(((xt - mu) / sd) @ w + ym, yt),
        "test_prediction": ((xt - mu) / sd) @ w + ym,
    }


def mlp(train, val, test, steps: int = 4000, batch: int = 256, seed: int = 0) -> dict:
    """A two-hidden-layer MLP (``HIDDEN`` units, ReLU) on standardised features, Adam 1e-3 with
    weight decay 1e-4, the weights of the best validation error (checked every 200 steps) kept."""
    torch.manual_seed(seed)
    (x, y), (xv, yv), (xt, yt) = train, val, test
    mu, sd = x.mean(0), x.std(0) + 1e-6
    ym = y.mean(0)

    def t(a):
        return torch.tensor(a, dtype=torch.float32)

    xs, ys = t((x - mu) / sd), t(y - ym)
    net = torch.nn.Sequential(
        torch.nn.Linear(x.shape[1], HIDDEN), torch.nn.ReLU(),
        torch.nn.Linear(HIDDEN, HIDDEN), torch.nn.ReLU(),
        torch.nn.Linear(HIDDEN, y.shape[1]),
    )  # fmt: skip
    opt = torch.optim.Adam(net.parameters(), lr=1e-3, weight_decay=1e-4)
    g = torch.Generator().manual_seed(seed)

    def predict(a):
        with torch.no_grad():
            return net(t((a - mu) / sd)).numpy() + ym

    best = (np.inf, None, 0)
    for step in range(1, steps + 1):
        k = torch.randint(len(xs), (batch,), generator=g)
        loss = torch.linalg.norm((net(xs[k]) - ys[k]).view(batch, -1, 3), dim=-1).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % 200 == 0:
            err = _error_mm(predict(xv), yv)
            if err < best[0]:
                best = (err, {k: v.clone() for k, v in net.state_dict().items()}, step)
    net.load_state_dict(best[1])
    return {
        "best_step": best[2],
        "train_root_relative_error_mm": _error_mm(predict(x), y),
        "val_root_relative_error_mm": best[0],
        "test_root_relative_error_mm": _error_mm(predict(xt), yt),
        "test_prediction": predict(xt),
    }


def probe(corpus: Path, every: int = 2, steps: int = 4000) -> list[dict]:
    """The probe's rows for one corpus (see the module)."""
    manifest = read_manifest(corpus)
    oracle = manifest.get("config", {}).get("oracle_maps", False)
    radar = manifest["radar"]["name"] + ("_oracle" if oracle else "")
    sets = {s: probe_items(corpus, s, every) for s in ("train", "val", "test")}
    train_kp, test_kp = sets["train"]["keypoints"], sets["test"]["keypoints"]
    floors = {
        "floor": mean_pose_error_mm(train_kp, test_kp),
        "floor_heading_known": heading_pose_error_mm(train_kp, test_kp, heading_rad(test_kp)),
        "floor_axis_known": axis_known_pose_error_mm(train_kp, test_kp, heading_rad(test_kp)),
    }
    common = {
        "corpus": corpus.name, "radar": radar, "window": list(WINDOW), "context_frames": CONTEXT,
        "items": {s: len(v["keypoints"]) for s, v in sets.items()}, "every": every,
        "card": card("cpu"), "commit": commit(),
        "command": " ".join(["python", "benchmarks/pose_probe.py", *sys.argv[1:]]),
    }  # fmt: skip
    rows = []
    for features in ("frame", "context"):
        data = [
            (sets[s][features], root_relative(sets[s]["keypoints"]).reshape(-1, 42))
            for s in ("train", "val", "test")
        ]
        for name, fit in (("ridge", ridge), ("mlp", lambda *d: mlp(*d, steps=steps))):
            t0 = time.perf_counter()
            result = fit(*data)
            agree = heading_agreement(result.pop("test_prediction").reshape(-1, 14, 3), test_kp)
            result |= {
                "test_heading_median_error_deg": agree.median_error_deg,
                "test_heading_reversed_share": agree.reversed_share,
                "test_heading_within_30deg_share": agree.within_30deg_share,
            }
            rows.append({**common, **floors, "features": features, "model": name, **result,
                         "seconds": round(time.perf_counter() - t0, 1)})  # fmt: skip
            print(f"{radar} {features} {name}: test {result['test_root_relative_error_mm']:.1f} "
                  f"mm (train {result['train_root_relative_error_mm']:.1f}; floor "
                  f"{floors['floor']:.1f}, heading known {floors['floor_heading_known']:.1f}); "
                  f"heading reversed in {result['test_heading_reversed_share']:.0%}, within "
                  f"30 deg in {result['test_heading_within_30deg_share']:.0%}",
                  flush=True)  # fmt: skip
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("corpora", nargs="+", help="corpus directories")
    p.add_argument("--every", type=int, default=2, help="every n-th frame [count]")
    p.add_argument("--steps", type=int, default=4000, help="MLP steps [count]")
    p.add_argument("--out", default="", help="rows JSON (written atomically)")
    a = p.parse_args(argv)
    rows = []
    for c in a.corpora:  # written after each corpus: a cut run keeps the corpora it finished
        rows += probe(Path(c), a.every, a.steps)
        if a.out:
            atomic_write_json(Path(a.out), rows)
    if not a.out:
        print(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
