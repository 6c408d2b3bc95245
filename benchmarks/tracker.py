"""The unsupervised person tracker scored on corpora (no label is used to track; labels score it).

    python benchmarks/tracker.py CORPUS [CORPUS ...] --split test --out benchmarks/results/tracker.json

For each corpus: ``track``'s scores (``rfworld.learning.tracker.score_corpus``: centre error,
tracked share, IoU, MOTA, MOTP, IDF1, identity switches per minute, over all sequences and per
number of people in the scene) with the wall time of tracking it from scratch (the cache of this
tracker config removed first; every core of this machine) and of scoring it, and the frames per
second of ``track_sequence`` on one core over its first three sequences. Targets (rfpose, 10
rooms x 30 subjects, test split): median centre error <= 0.15 m, tracked >= 0.95 (>= 0.90 with
3 people), IDF1 >= 0.9, and tracking a 10 x 30 rfpose corpus in under 2 minutes on 2 cores.

Rows: ``corpus``, ``corpus_command`` (from the manifest's config), ``radar``, ``split``,
``people`` (``all`` or a count), ``median_center_error_m``, ``tracked_fraction``, ``idf1``,
``mota``, ``motp_m``, ``id_switches_per_minute``, ``mean_iou_horizontal`` / ``_vertical``,
``person_frames``, ``track_seconds`` and ``score_seconds`` (whole corpus or split),
``one_core_frames_per_s``, ``card``, ``commit``, ``command``.
"""

from __future__ import annotations

import argparse
import shlex
import shutil
import sys
import time
from pathlib import Path

from rfworld.datasets.atomic import atomic_write_json
from rfworld.datasets.schema import manifest_grids, read_manifest, read_split
from rfworld.datasets.sequence import open_sequence, read_power
from rfworld.learning.tracker import (
    TrackerConfig,
    cache_dir,
    ensure_tracks,
    score_corpus,
    sequence_room,
    track_sequence,
)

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


def one_core(corpus: Path, manifest: dict, ids: list[str], count: int = 3) -> float:
    """Frames per second of ``track_sequence`` in this process over the first ``count`` of
    ``ids`` of the corpus (its parsed ``manifest``; reading the maps and importing scipy not
    timed)."""
    import scipy.ndimage  # noqa: F401
    import scipy.optimize  # noqa: F401

    grids, entries = manifest_grids(manifest), {e["id"]: e for e in manifest["sequences"]}
    frames, seconds = 0, 0.0
    for sid in ids[:count]:
        with open_sequence(corpus / entries[sid]["file"]) as f:
            h, v = read_power(f["radar/horizontal"]), read_power(f["radar/vertical"])
        t0 = time.perf_counter()
        track_sequence(
            h, v, grids, float(entries[sid]["fps"]), room=sequence_room(manifest, entries[sid])
        )
        seconds += time.perf_counter() - t0
        frames += len(h)
    return frames / max(seconds, 1e-9)


def rows_of(corpus: Path, split: str | None) -> list[dict]:
    cfg = TrackerConfig()
    manifest = read_manifest(corpus)
    ids = read_split(corpus, split) if split else [e["id"] for e in manifest["sequences"]]
    shutil.rmtree(cache_dir(corpus, cfg), ignore_errors=True)  # time it from scratch
    t0 = time.perf_counter()
    ensure_tracks(corpus, ids, cfg, progress=False)
    t1 = time.perf_counter()
    result = score_corpus(corpus, split, cfg, progress=False)  # reads the tracks just written
    t2 = time.perf_counter()
    common = {
        "corpus": corpus.name, "corpus_command": corpus_command(manifest),
        "radar": manifest["radar"]["name"], "split": split or "all",
        "sequences": result["sequences"], "track_seconds": round(t1 - t0, 1),
        "score_seconds": round(t2 - t1, 1), "one_core_frames_per_s": round(one_core(corpus, manifest, ids)),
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
              f"{r['idf1']:.3f}, MOTA {r['mota']:.3f} (tracked in {r['track_seconds']} s, "
              f"scored in {r['score_seconds']} s; {r['one_core_frames_per_s']} frames/s on one "
              "core)")  # fmt: skip
    atomic_write_json(Path(a.out), rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
