"""Standard multi-object tracking scores from py-motmetrics (Milan et al., "MOT16", 2016; Ristani
et al., "Performance Measures and a Data Set for Multi-Target, Multi-Camera Tracking", 2016):
MOTA, MOTP, IDF1 and identity switches, people matched to tracks within a distance.

Per frame, each present person (ground-truth id: the person's slot in the sequence) may match one
active track (hypothesis id: the tracker's track id) closer than ``hit_m`` [m] (pelvis to track
centre, radar frame); motmetrics solves each frame's assignment and counts misses, false tracks
and switches. MOTP here is the mean distance [m] of the matches.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MotScores:
    """Tracking scores over a set of sequences.

    Attributes:
      mota: 1 - (misses + false tracks + switches) / person-frames (can be negative).
      motp_m: mean distance [m] of matched person-track pairs.
      idf1: the identity F1 score [0..1].
      id_switches: count; id_switches_per_minute: per minute of the sequences' length.
      person_frames, sequences: what was scored.
    """

    mota: float
    motp_m: float
    idf1: float
    id_switches: int
    id_switches_per_minute: float
    person_frames: int
    sequences: int


def mot_scores(
    sequences: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    fps: float,
    hit_m: float = 0.5,
) -> MotScores:
    """Scores of sequences, each (pelvis_m [T, Q, 3], present [T, Q], centers_m [T, P, 3],
    active [T, P], track_ids [T, P]).

    Raises:
      ValueError: no sequence, or shapes that disagree.
    """
    return mot_scores_by_group(sequences, fps, {"all": list(range(len(sequences)))}, hit_m)["all"]


def mot_scores_by_group(
    sequences: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    fps: float,
    groups: dict[str, list[int]],
    hit_m: float = 0.5,
) -> dict[str, MotScores]:
    """``mot_scores`` of each group of ``sequences`` (by index), each sequence's frames matched
    once however many groups hold it.

    Raises:
      ValueError: no sequence in a group, or shapes that disagree.
    """
    import motmetrics as mm  # only scoring needs it

    if not sequences or not all(groups.values()):
        raise ValueError("no sequence to score")
    accs = []
    for pelvis, present, centers, active, ids in sequences:
        if not (len(pelvis) == len(present) == len(centers) == len(active) == len(ids)):
            raise ValueError("truth and tracks need the same number of frames")
        acc = mm.MOTAccumulator(auto_id=True)
        for t in range(len(present)):
            people = np.flatnonzero(present[t])
            slots = np.flatnonzero(active[t])
            d = np.linalg.norm(pelvis[t, people][:, None] - centers[t, slots][None], axis=-1)
            d = np.where(d < hit_m, d, np.nan)
            acc.update(people.tolist(), ids[t, slots].tolist(), d)
        accs.append(acc)
    mh = mm.metrics.create()
    out = {}
    for name, pick in groups.items():
        summary = mh.compute_many(
            [accs[i] for i in pick],
            metrics=["mota", "motp", "idf1", "num_switches"],
            names=[str(i) for i in pick],
            generate_overall=True,
        )
        overall = summary.loc["OVERALL"]
        switches = int(overall["num_switches"])
        frames = sum(len(sequences[i][1]) for i in pick)
        out[name] = MotScores(
            mota=float(overall["mota"]),
            motp_m=float(overall["motp"]),
            idf1=float(overall["idf1"]),
            id_switches=switches,
            id_switches_per_minute=switches / max(frames / fps / 60.0, 1e-9),
            person_frames=sum(int(sequences[i][1].sum()) for i in pick),
            sequences=len(pick),
        )
    return out
