"""The unsupervised person tracker scored on corpora (no label is used to track; labels score it).

    python benchmarks/tracker.py CORPUS [CORPUS ...] --split test --out benchmarks/results/tracker.json

For each corpus: ``track``'s scores (``rfworld.learning.tracker.score_corpus``: centre error,
tracked share, IoU, MOTA, MOTP, IDF1, identity switches per minute, over all sequences and per
number of people in the scene) with the wall time of tracking it from scratch (the cache of this
tracker config removed first) on this machine. Targets (rfpose, 10 rooms x 30 subjects, test
split): median centre error <= 0.15 m, tracked >= 0.95 (>= 0.90 with 3 people), IDF1 >= 0.9, and
tracking a 10 x 30 rfpose corpus in under 2 minutes on 2 cores.

Rows: ``corpus``, ``corpus_command`` (from the manifest's config), ``radar``, ``split``,
``people`` (``all`` or a count), ``median_center_error_m``, ``tracked_fraction``, ``idf1``,
``mota``, ``motp_m``, ``id_switches_per_minute``, ``mean_iou_horizontal`` / ``_vertical``,
``person_frames``, ``track_seconds`` (whole corpus or split), ``card``, ``commit``, ``command``.
"""

from __future__ import annotations

import argparse
import shlex
import shutil
import sys
import time
from pathlib import Path

from rfworld.datasets.atomic import atomic_write_json
from rfworld.datasets.schema import read_manifest
from rfworld.learning.tracker import TrackerConfig, cache_dir, score_corpus

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the benchmarks' shared modules
from provenance import card, commit  # noqa: E402

KEYS = (
    "median_center_error_m", "tracked_fraction", "idf1", "mota", "motp_m",
    "id_switches_per_minute", "mean_iou_horizontal", "mean_iou_vertical", "person_frames",
)  # fmt: skip


def corpus_command(manifest: dict) -> str:
    """The ``generate_dataset`` flags that made the corpus, from its manifest's config."""
    c = manifest.get("config", {})
    flags = [f"--rooms {c.get('rooms')}", f"--subjects {c.get('subjects')}",
             f"--duration {c.get('duration_s'):g}", f"--radar {c.get('radar')}"]  # fmt: skip
    if c.get("sequences_per_subject", 2) != 2:
        flags.append(f"--sequences-per-subject {c['sequences_per_subject']}")
    if c.get("storage", "float32") != "float32":
        flags.append(f"--storage {c['storage']}")
    return "generate_dataset " + " ".join(flags)


def rows_of(corpus: Path, split: str | None) -> list[dict]:
    cfg = TrackerConfig()
    shutil.rmtree(cache_dir(corpus, cfg), ignore_errors=True)  # time it from scratch
    t0 = time.perf_counter()
    result = score_corpus(corpus, split, cfg, progress=False)
    seconds = time.perf_counter() - t0
    manifest = read_manifest(corpus)
    common = {
        "corpus": corpus.name, "corpus_command": corpus_command(manifest),
        "radar": manifest["radar"]["name"], "split": split or "all",
        "sequences": result["sequences"], "track_seconds": round(seconds, 1),
        "card": card("cpu"), "commit": commit(),
        "command": shlex.join(["python", "benchmarks/tracker.py", *sys.argv[1:]]),
    }  # fmt: skip
    groups = {"all": result["any_track"], **result["by_people"]}
    return [common | {"people": k} | {key: g[key] for key in KEYS} for k, g in groups.items()]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("corpora", nargs="+", help="corpus directories")
    p.add_argument("--split", default="", help="a split (default: every sequence)")
    p.add_argument("--out", required=True, help="rows JSON (written atomically)")
    a = p.parse_args(argv)
    rows = [r for c in a.corpora for r in rows_of(Path(c), a.split or None)]
    for r in rows:
        print(f"{r['corpus']} {r['split']} people {r['people']}: median "
              f"{r['median_center_error_m']:.3f} m, tracked {r['tracked_fraction']:.3f}, IDF1 "
              f"{r['idf1']:.3f}, MOTA {r['mota']:.3f} ({r['track_seconds']} s)")  # fmt: skip
    atomic_write_json(Path(a.out), rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
