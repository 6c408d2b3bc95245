"""Splitting a corpus by sequence."""

from __future__ import annotations

import numpy as np


def split_sequences(
    sequence_ids: list[str], seed: int, fractions: tuple[float, float, float] = (0.7, 0.15, 0.15)
) -> dict[str, list[str]]:
    """Seeded train / val / test split of sequence ids.

    With three or more sequences every split gets at least one; with fewer, val and test reuse the
    last sequence (tiny demo corpora) and the split files say so by overlapping.
    """
    ids = sorted(sequence_ids)
    order = list(np.random.default_rng([int(seed), 17]).permutation(len(ids)))
    shuffled = [ids[i] for i in order]
    n = len(ids)
    if n < 3:
        return {"train": shuffled, "val": shuffled[-1:], "test": shuffled[-1:]}
    n_val = max(1, int(round(fractions[1] * n)))
    n_test = max(1, int(round(fractions[2] * n)))
    n_train = n - n_val - n_test
    return {
        "train": shuffled[:n_train],
        "val": shuffled[n_train : n_train + n_val],
        "test": shuffled[n_train + n_val :],
    }
