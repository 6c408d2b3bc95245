"""The dataset card: ``DIR/README.md`` with counts, range and occupancy statistics, and plots.

Written with the corpus from the sequence files themselves (so a resumed run writes the same card),
with matplotlib's Agg backend (PNG, no timestamps: the same corpus gives the same bytes).
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from rfworld.datasets.atomic import atomic_write, atomic_write_text
from rfworld.datasets.schema import VITAL_LABELS
from rfworld.datasets.splits import SPLIT_NAMES

CARD_NAME = "README.md"
PLOTS_DIR = "card"
RANGE_BINS_M = np.arange(0.0, 8.5, 0.5)
"""Histogram edges of the people's distance from the radar [m]."""


@dataclass(frozen=True)
class CorpusStats:
    """Label statistics of a corpus.

    Attributes:
      action_frames: [classes] person-frames labelled with each action class.
      action_segments: [classes] segments of each class.
      identity_frames: identity id -> person-frames present.
      identity_rooms: identity id -> rooms it appears in.
      range_counts: [len(RANGE_BINS_M) - 1] person-frames per distance bin (pelvis to radar).
      occupancy: people present -> frames with that many.
      frames: total frames.
      vitals: vital-sign label -> (min, mean, max) over present person-frames (empty when the
        corpus has none).
      breathing_events: event value (0 none, 1 sigh, 2 apnoea) -> present person-frames.
    """

    action_frames: np.ndarray
    action_segments: np.ndarray
    identity_frames: dict[int, int]
    identity_rooms: dict[int, set]
    range_counts: np.ndarray
    occupancy: dict[int, int]
    frames: int
    vitals: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    breathing_events: dict[int, int] = field(default_factory=dict)


def _span(groups: dict) -> str:
    """ "2" or "2 to 3": the fewest and most members of ``groups`` {key: collection}."""
    sizes = [len(v) for v in groups.values()]
    lo, hi = min(sizes, default=0), max(sizes, default=0)
    return f"{lo}" if lo == hi else f"{lo} to {hi}"


def corpus_stats(root: Path, manifest: dict) -> CorpusStats:
    """Reads every sequence's labels (not its heatmaps) and counts."""
    n_cls = len(manifest["action_classes"])
    names = manifest["keypoint_names"]
    hips = [names.index("r_hip"), names.index("l_hip")]
    act_f, act_s = np.zeros(n_cls, np.int64), np.zeros(n_cls, np.int64)
    id_frames: dict[int, int] = {}
    id_rooms: dict[int, set] = {}
    ranges = np.zeros(len(RANGE_BINS_M) - 1, np.int64)
    occupancy: dict[int, int] = {}
    frames = 0
    vital_values: dict[str, list[np.ndarray]] = {}
    for e in manifest["sequences"]:
        with h5py.File(root / e["file"], "r") as f:
            lab = f["labels"]
            present = lab["present"][()]
            pelvis = lab["keypoints"][()][:, :, hips].mean(axis=2)  # [T, P, 3]
            ids = lab["person_ids"][()]
            actions = lab["actions"][()].reshape(-1, 4)
            for name in VITAL_LABELS:
                if name in lab:
                    vital_values.setdefault(name, []).append(lab[name][()][present])
        frames += len(present)
        for k, pid in enumerate(ids):
            id_frames[int(pid)] = id_frames.get(int(pid), 0) + int(present[:, k].sum())
            id_rooms.setdefault(int(pid), set()).add(e["room"])
        dist = np.linalg.norm(pelvis, axis=-1)[present]
        ranges += np.histogram(dist, RANGE_BINS_M)[0]
        for count, n in zip(*np.unique(present.sum(axis=1), return_counts=True), strict=True):
            occupancy[int(count)] = occupancy.get(int(count), 0) + int(n)
        for _, cls, a, b in actions:
            act_f[cls] += b - a
            act_s[cls] += 1
    vitals, events = {}, {}
    for name, parts in vital_values.items():
        x = np.concatenate(parts)
        if name == "breathing_event":
            events = {
                int(k): int(n) for k, n in zip(*np.unique(x, return_counts=True), strict=True)
            }
        elif len(x):
            vitals[name] = (float(x.min()), float(x.mean()), float(x.max()))
    return CorpusStats(act_f, act_s, id_frames, id_rooms, ranges, occupancy, frames, vitals, events)


def _vitals_section(stats: CorpusStats, fps: float) -> list[str]:
    """The card's lines on breathing and heartbeat (none for a corpus without them)."""
    if not stats.vitals:
        return []
    ev = stats.breathing_events
    return [
        "## Vital signs",
        "",
        "Every body breathes and its heart beats (`rfworld.sim.vitals`); per person-frame labels:",
        "",
        "| label | min | mean | max |",
        "|---|---|---|---|",
        *(
            f"| `{n}` [{VITAL_LABELS[n][1]}] | {lo:.4g} | {mean:.4g} | {hi:.4g} |"
            for n, (lo, mean, hi) in stats.vitals.items()
        ),
        "",
        f"Sighs {ev.get(1, 0) / fps:.1f} person-seconds, apnoea {ev.get(2, 0) / fps:.1f}.",
        "",
    ]


def _bar_png(labels, values, title, xlabel, ylabel) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(max(4.0, 0.32 * len(labels) + 1.5), 3.2), dpi=100)
    ax = fig.add_subplot()
    ax.bar(range(len(values)), values, color="#4c72b0")
    ax.set_xticks(range(len(labels)), labels, rotation=70 if len(labels) > 8 else 0, fontsize=7)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(xlabel, fontsize=8)
    ax.set_ylabel(ylabel, fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()


def _write_bytes(path: Path, data: bytes) -> None:
    def write(tmp: str) -> None:
        Path(tmp).write_bytes(data)

    atomic_write(path, write)


def write_card(root: str | Path, manifest: dict) -> Path:
    """Writes ``root/README.md`` and its plots under ``root/card/``; returns the card's path."""
    root = Path(root)
    stats = corpus_stats(root, manifest)
    classes = manifest["action_classes"]
    fps = manifest["radar"]["frame_rate_hz"]
    plots = root / PLOTS_DIR
    plots.mkdir(exist_ok=True)
    ids = sorted(stats.identity_frames)
    edges = RANGE_BINS_M
    figures = {
        "actions.png": (classes, stats.action_frames / fps, "Time per action", "", "person-s"),
        "identities.png": (
            [str(i) for i in ids],
            [stats.identity_frames[i] / fps for i in ids],
            "Time per identity",
            "identity",
            "person-s",
        ),
        "range.png": (
            [f"{a:g}" for a in edges[:-1]],
            stats.range_counts / fps,
            "Distance from the radar (pelvis)",
            "range bin start [m]",
            "person-s",
        ),
        "occupancy.png": (
            [str(k) for k in sorted(stats.occupancy)],
            [stats.occupancy[k] / fps for k in sorted(stats.occupancy)],
            "People present",
            "people in the frame",
            "s",
        ),
    }
    for name, args in figures.items():
        _write_bytes(plots / name, _bar_png(*args))
    seqs = manifest["sequences"]
    hours = stats.frames / fps / 3600
    radar = manifest["radar"]
    lines = [
        f"# rfworld corpus ({len(seqs)} sequences)",
        "",
        "Synthetic FMCW radar heatmaps of simulated people in furnished rooms, made by rfworld "
        f"{manifest['generator']['version']} (commit {manifest['generator']['git_commit']}).",
        "",
        "## Contents",
        "",
        f"- {len(seqs)} sequences, {stats.frames} frames ({hours:.2f} h at {fps:g} frames/s)",
        f"- {len(manifest['rooms'])} rooms: "
        + ", ".join(
            f"{r['name']} ({r['kind']}, {r['size_m'][0]:.1f} x {r['size_m'][1]:.1f} m)"
            for r in manifest["rooms"]
        ),
        f"- {len(ids)} identities, each in {_span(stats.identity_rooms)} rooms",
        f"- radar `{radar['name']}`{' (approximated from papers)' if radar['approximate'] else ''}"
        f": {radar['start_frequency_hz'] / 1e9:g} GHz start, "
        f"{radar['bandwidth_hz'] / 1e9:g} GHz bandwidth, "
        f"{radar['derived']['range_resolution_m'] * 100:.1f} cm range bins",
        f"- heatmaps: horizontal {manifest['grids']['horizontal']['shape']} (depth x azimuth), "
        f"vertical {manifest['grids']['vertical']['shape']} (depth x elevation), "
        + (
            "float16 10 log10(P / 1 W) [dB] (readers return float32 power [W])"
            if manifest.get("config", {}).get("storage") == "float16"
            else "float32 power [W]"
        ),
        "",
        "## Actions",
        "",
        "| class | segments | person-seconds |",
        "|---|---|---|",
        *(
            f"| {c} | {int(stats.action_segments[k])} | {stats.action_frames[k] / fps:.1f} |"
            for k, c in enumerate(classes)
        ),
        "",
        "![Time per action](card/actions.png)",
        "",
        "## Identities",
        "",
        "| identity | person-seconds | rooms |",
        "|---|---|---|",
        *(
            f"| {i} | {stats.identity_frames[i] / fps:.1f} | "
            f"{', '.join(sorted(stats.identity_rooms[i]))} |"
            for i in ids
        ),
        "",
        "![Time per identity](card/identities.png)",
        "",
        "## Range and occupancy",
        "",
        "![Distance from the radar](card/range.png) ![People present](card/occupancy.png)",
        "",
        "| people in the frame | frames |",
        "|---|---|",
        *(f"| {k} | {stats.occupancy[k]} |" for k in sorted(stats.occupancy)),
        "",
        *_vitals_section(stats, fps),
        "## Splits",
        "",
        "In `splits/`: " + ", ".join(f"`{n}`" for n in SPLIT_NAMES) + " (see "
        "`rfworld.datasets.splits` for their definitions).",
        "",
        "## Loading",
        "",
        "```python",
        "from rfworld.datasets.reader import RadarClipDataset",
        "",
        'clips = RadarClipDataset(".", split="train", clip_len=100, stride=50)',
        "item = clips[0]  # horizontal [T, depth, azimuth], vertical, keypoints [T, P, 14, 3], ...",
        "```",
        "",
        "Each `sequences/<id>.h5` holds `radar/horizontal`, `radar/vertical`, their field-of-view "
        "masks and `labels/*` (keypoints in the radar frame [m], boxes in grid pixels, action "
        "segments); `manifest.json` has every parameter. Check it with `validate_dataset .`.",
        "",
    ]
    path = root / CARD_NAME
    atomic_write_text(path, "\n".join(lines))
    return path
