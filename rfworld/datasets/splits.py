"""Corpus splits: cross-subject, cross-room, re-identification and labelled-fraction subsets.

All splits are files ``splits/<name>.json`` holding ``{"sequences": [...]}`` (sorted ids); the
re-ID query and gallery files also list their ``items`` (sequence, person index, identity,
session). Names:

- ``train``, ``val``, ``test``: cross-subject. Identities are split 70 / 15 / 15 (seeded) and every
  sequence's people come from one group (the planner draws partners that way), so no test identity
  is ever seen in training.
- ``cross_room_train``, ``cross_room_val``, ``cross_room_test``: rooms split 70 / 15 / 15.
- ``reid_train`` (the train identities' sequences), ``reid_query`` and ``reid_gallery`` (the test
  identities'): each test identity's first session (sequence) is its query, its other sessions its
  gallery, so query and gallery never share a session.
- ``train_1pct``, ``train_10pct``, ``train_50pct``: seeded nested subsets of ``train`` (each at
  least one sequence; 1 % within 10 % within 50 %).

With fewer than three identities (or rooms), val and test reuse the last group member, and the
files say so by overlapping.
"""

from __future__ import annotations

import math

import numpy as np

GROUPS = ("train", "val", "test")
GROUP_FRACTIONS = (0.7, 0.15, 0.15)
LABELED_FRACTIONS = (0.01, 0.10, 0.50)
"""Labelled fractions of the training sequences written as nested subsets."""

SPLIT_NAMES = (
    *GROUPS,
    *(f"cross_room_{g}" for g in GROUPS),
    "reid_train",
    "reid_query",
    "reid_gallery",
    *(f"train_{round(f * 100):d}pct" for f in LABELED_FRACTIONS),
)
"""Every split file a corpus has."""


def labeled_split_name(fraction: float) -> str:
    """The split holding ``fraction`` of the training sequences, e.g. 0.1 -> ``train_10pct``."""
    return f"train_{round(fraction * 100):d}pct"


def assign_groups(items: list[int], seed: int, salt: int) -> dict[int, str]:
    """Seeded train / val / test group of each item (identities or rooms)."""
    order = [items[i] for i in np.random.default_rng([int(seed), salt]).permutation(len(items))]
    n = len(order)
    if n < 3:
        return {it: "train" for it in order} | ({order[-1]: "test"} if n == 2 else {})
    n_val = max(1, int(round(GROUP_FRACTIONS[1] * n)))
    n_test = max(1, int(round(GROUP_FRACTIONS[2] * n)))
    n_train = n - n_val - n_test
    out = {}
    for k, it in enumerate(order):
        out[it] = "train" if k < n_train else "val" if k < n_train + n_val else "test"
    return out


def subject_groups(subjects: int, seed: int) -> dict[int, str]:
    """Group of each identity 0 .. subjects - 1 (the cross-subject and re-ID splits)."""
    return assign_groups(list(range(subjects)), seed, 17)


def room_groups(rooms: int, seed: int) -> dict[int, str]:
    """Group of each room 0 .. rooms - 1 (the cross-room split)."""
    return assign_groups(list(range(rooms)), seed, 23)


def _by_group(sequences: list[dict], key, groups: dict[int, str]) -> dict[str, list[str]]:
    out = {g: sorted(s["id"] for s in sequences if groups[key(s)] == g) for g in GROUPS}
    # Tiny corpora: val and test fall back to the last sequence rather than staying empty.
    fallback = sorted(s["id"] for s in sequences)[-1:]
    return {g: ids or fallback for g, ids in out.items()}


def make_splits(sequences: list[dict], subjects: int, rooms: int, seed: int) -> dict[str, dict]:
    """Every split of a corpus.

    Args:
      sequences: manifest entries with ``id``, ``subjects`` (identity ids, the first the primary)
        and ``room_index``.
      subjects: identity count; rooms: room count; seed: the corpus seed.

    Returns:
      split name -> ``{"sequences": [...]}`` (and ``items`` for the re-ID query and gallery).
    """
    sg, rg = subject_groups(subjects, seed), room_groups(rooms, seed)
    out = {}
    for name, ids in _by_group(sequences, lambda s: s["subjects"][0], sg).items():
        out[name] = {"sequences": ids}
    for name, ids in _by_group(sequences, lambda s: s["room_index"], rg).items():
        out[f"cross_room_{name}"] = {"sequences": ids}
    out["reid_train"] = {"sequences": out["train"]["sequences"]}
    test_ids = set(out["test"]["sequences"])
    first_session: dict[int, str] = {}
    for s in sorted(sequences, key=lambda s: s["id"]):
        if s["id"] in test_ids:
            first_session.setdefault(s["subjects"][0], s["id"])
    query_ids = set(first_session.values())
    for name, chosen in (
        ("reid_query", lambda i: i in query_ids),
        ("reid_gallery", lambda i: i in test_ids and i not in query_ids),
    ):
        picked = sorted((s for s in sequences if chosen(s["id"])), key=lambda s: s["id"])
        out[name] = {
            "sequences": [s["id"] for s in picked],
            "items": [
                {"sequence": s["id"], "person": k, "identity": int(pid), "session": s["id"]}
                for s in picked
                for k, pid in enumerate(s["subjects"])
            ],
        }
    train = out["train"]["sequences"]
    order = [train[i] for i in np.random.default_rng([int(seed), 29]).permutation(len(train))]
    for fraction in LABELED_FRACTIONS:
        count = max(1, math.ceil(fraction * len(order)))
        out[labeled_split_name(fraction)] = {"sequences": sorted(order[:count])}
    return out


def too_small_splits(sequences: list[dict], subjects: int, rooms: int, seed: int) -> list[str]:
    """Splits that :func:`make_splits` leaves empty for these sequences (too few identities,
    rooms or sessions per identity for them)."""
    if not sequences or subjects < 1 or rooms < 1:
        return []
    made = make_splits(sequences, subjects, rooms, seed)
    return [name for name in SPLIT_NAMES if not made.get(name, {}).get("sequences")]


def check_splits(
    splits: dict[str, dict],
    sequences: dict[str, dict],
    subjects: int,
    may_be_empty: frozenset[str] = frozenset(),
) -> list[str]:
    """Faults in a corpus's splits (empty when consistent).

    Args:
      splits: split name -> its file's content.
      sequences: manifest entries by id (with ``subjects``).
      subjects: identity count of the corpus.
      may_be_empty: splits whose emptiness is no fault (those the corpus is too small for,
        :func:`too_small_splits`).
    """
    faults = []
    ids = {name: set(rec.get("sequences", [])) for name, rec in splits.items()}
    for name in SPLIT_NAMES:
        if name not in splits:
            faults.append(f"splits/{name}.json missing")
            continue
        unknown = sorted(ids[name] - set(sequences))
        if unknown:
            faults.append(f"splits/{name}.json names unknown sequences {unknown[:3]}")
        if not ids[name] and name not in may_be_empty:
            faults.append(f"splits/{name}.json is empty")
    if faults:
        return faults

    def people(names):
        return {p for n in names for i in ids[n] for p in sequences[i]["subjects"]}

    if subjects >= 3:
        for a, b in (("train", "test"), ("train", "val"), ("val", "test")):
            shared = people([a]) & people([b])
            if shared:
                faults.append(f"splits: identities {sorted(shared)[:3]} in both {a} and {b}")
        if ids["reid_train"] & (ids["reid_query"] | ids["reid_gallery"]):
            faults.append("splits: reid_train shares sequences with reid_query / reid_gallery")
    if ids["reid_query"] & ids["reid_gallery"]:
        faults.append("splits: reid_query and reid_gallery share a session")
    chain = ["train", *(labeled_split_name(f) for f in reversed(LABELED_FRACTIONS))]
    for big, small in zip(chain, chain[1:], strict=False):
        if not ids[small] <= ids[big]:
            faults.append(f"splits: {small} is not within {big}")
    return faults
