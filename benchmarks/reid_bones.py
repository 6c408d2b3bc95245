"""How precisely re-ID must read the body: nearest-neighbour re-ID on the 13 bone lengths of a
corpus's identities, measured exactly and with estimation error added, against the number of
identities in the gallery.

    python benchmarks/reid_bones.py --identities 50 100 234 --out benchmarks/results/reid_bones.json

Each identity of ``generate_dataset``'s draw (``draw_identity`` under the corpus seed) is built
as the simulator builds it (``Humanoid`` with its stature and shape) and its bone lengths
(``tasks.reid.BONES``, between the keypoint sites) are read at the neutral pose. Queries and
gallery items are those lengths with independent Gaussian error of ``sigma`` [cm] per bone (one
query set and one gallery set, different sessions, ``--queries`` items per identity each), matched
as ``evaluate --task reid`` matches bone lengths: Euclidean in units of the gallery's spread. The
error an estimate may have for CMC-1 to reach a level is read off the curve; the mean absolute
error of each noise level is reported beside it, in the units of ``evaluate``'s ``bone_error_cm``.
Averaging a track's clips divides independent error by the square root of their number, but not
error that a person's clips share.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from rfworld.datasets.atomic import atomic_write_json
from rfworld.learning.metrics import reid_scores
from rfworld.learning.tasks.reid import BONES
from rfworld.pipeline import CorpusConfig
from rfworld.sim import draw_identity
from rfworld.sim.humanoid import Humanoid

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the benchmarks' shared modules
from provenance import card, commit  # noqa: E402

SIGMAS_CM = (0.0, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0)
"""Per-bone estimation error levels [cm] (Gaussian standard deviations) of the curve."""


def identity_bones_cm(identities: int, corpus_seed: int) -> np.ndarray:
    """[N, 13] bone lengths [cm] of identities 0..N-1 of the corpus seed, at the neutral pose."""
    a, b = (np.array(side) for side in zip(*BONES, strict=True))
    rows = []
    for i in range(identities):
        person = draw_identity(i, corpus_seed)
        body = Humanoid(person.stature_m, shape=person.shape)
        kp = body.pose(np.zeros(2), 0.0, {}).keypoints.astype(np.float64)  # [14, 3] [m]
        rows.append(100.0 * np.linalg.norm(kp[a] - kp[b], axis=-1))
    return np.array(rows)


def match(bones_cm: np.ndarray, sigma_cm: float, queries: int, seed: int) -> dict:
    """CMC-1, CMC-5 and mAP of nearest-neighbour matching with error ``sigma_cm`` per bone."""
    if sigma_cm < 0 or queries < 1:
        raise ValueError(f"sigma must be >= 0 and queries >= 1 (got {sigma_cm}, {queries})")
    rng = np.random.default_rng(seed)
    n = len(bones_cm)
    ids = np.repeat(np.arange(n), queries)
    q = bones_cm[ids] + rng.normal(0.0, sigma_cm, (len(ids), bones_cm.shape[1]))
    g = bones_cm[ids] + rng.normal(0.0, sigma_cm, (len(ids), bones_cm.shape[1]))
    mu, sd = g.mean(0), g.std(0) + 1e-9
    s = reid_scores(
        (q - mu) / sd, ids, np.zeros(len(ids)), (g - mu) / sd, ids, np.ones(len(ids)),
        distance="euclidean",
    )  # fmt: skip
    return {
        "sigma_cm": sigma_cm,
        "mean_abs_error_cm": float(np.abs(q - bones_cm[ids]).mean()),
        "cmc_1": s.cmc[1],
        "cmc_5": s.cmc[5],
        "map": s.mean_ap,
    }


def sigma_for(curve: list[dict], cmc_1: float) -> float | None:
    """The largest error [cm] at which CMC-1 still reaches ``cmc_1``, interpolated linearly
    between the curve's levels (the largest level if every level reaches it, None if none
    does)."""
    for lo, hi in zip(curve, curve[1:], strict=False):
        if lo["cmc_1"] >= cmc_1 > hi["cmc_1"]:
            t = (lo["cmc_1"] - cmc_1) / (lo["cmc_1"] - hi["cmc_1"])
            return lo["sigma_cm"] + t * (hi["sigma_cm"] - lo["sigma_cm"])
    return curve[-1]["sigma_cm"] if curve and curve[-1]["cmc_1"] >= cmc_1 else None


def run(identities: list[int], corpus_seed: int, queries: int, sigmas=SIGMAS_CM) -> dict:
    """The curves for each gallery size (identities 0..N-1 of the corpus seed)."""
    if not identities or min(identities) < 2:
        raise ValueError(f"identities must be >= 2 each (got {identities})")
    t0 = time.perf_counter()
    bones = identity_bones_cm(max(identities), corpus_seed)
    spread = bones.std(0)
    out = {
        "corpus_seed": corpus_seed,
        "queries_per_identity": queries,
        "bone_spread_cm": float(spread.mean()),  # across people, mean over bones
        "bone_spread_per_bone_cm": [float(x) for x in spread],
        # what an estimate that always answered the mean would miss by (its mean absolute error)
        "mean_bones_abs_error_cm": float(np.abs(bones - bones.mean(0)).mean()),
        "curves": {},
    }
    for n in identities:
        curve = [match(bones[:n], s, queries, seed=k) for k, s in enumerate(sigmas)]
        out["curves"][str(n)] = {
            "points": curve,
            "sigma_for_cmc_1_0.6_cm": sigma_for(curve, 0.6),
            "sigma_for_cmc_1_0.9_cm": sigma_for(curve, 0.9),
        }
    out["seconds"] = time.perf_counter() - t0
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--identities", type=int, nargs="+", default=[50, 100, 234])
    p.add_argument("--queries", type=int, default=20, help="query and gallery items an identity")
    p.add_argument("--seed", type=int, default=CorpusConfig().seed, help="corpus seed")
    p.add_argument("--out", default=None)
    a = p.parse_args(argv)
    result = {
        "card": card("cpu"),
        "commit": commit(),
        "command": "python benchmarks/reid_bones.py " + " ".join(argv or sys.argv[1:]),
        **run(a.identities, a.seed, a.queries),
    }
    print(
        f"bone spread {result['bone_spread_cm']:.2f} cm; the mean bones miss by "
        f"{result['mean_bones_abs_error_cm']:.2f} cm"
    )
    for n, c in result["curves"].items():
        pts = "  ".join(
            f"{x['sigma_cm']:g}:{x['cmc_1']:.3f}({x['mean_abs_error_cm']:.2f})" for x in c["points"]
        )
        print(f"{n:>4} identities  sigma:CMC-1(mean abs error) {pts}")
        print(
            f"     CMC-1 0.6 needs sigma <= {c['sigma_for_cmc_1_0.6_cm']} cm, "
            f"0.9 <= {c['sigma_for_cmc_1_0.9_cm']} cm"
        )
    if a.out:
        atomic_write_json(Path(a.out), result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
