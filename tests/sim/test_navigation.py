"""The floor grid's connected regions against a brute-force flood fill."""

from __future__ import annotations

import numpy as np

from rfworld.sim.navigation import FloorGrid


def _flood_fill_regions(free: np.ndarray) -> np.ndarray:
    """Labels of 4-connected free regions by a flood fill from each unlabelled free cell in
    row-major order, relabelled largest first (ties: numpy's argsort of the sizes, reversed)."""
    labels = np.zeros(free.shape, dtype=np.int32)
    sizes = []
    for start in zip(*np.nonzero(free), strict=True):
        if labels[start]:
            continue
        labels[start] = len(sizes) + 1
        stack, count = [start], 0
        while stack:
            i, j = stack.pop()
            count += 1
            for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
                inside = 0 <= a < free.shape[0] and 0 <= b < free.shape[1]
                if inside and free[a, b] and not labels[a, b]:
                    labels[a, b] = labels[start]
                    stack.append((a, b))
        sizes.append(count)
    order = np.argsort(sizes)[::-1]
    remap = np.zeros(len(sizes) + 1, dtype=np.int32)
    remap[order + 1] = np.arange(1, len(sizes) + 1)
    return remap[labels]


def test_regions_match_a_flood_fill_on_random_floors():
    rng = np.random.default_rng(3)
    for _ in range(60):
        free = rng.random(tuple(rng.integers(1, 40, 2))) < rng.uniform(0.2, 0.95)
        assert np.array_equal(FloorGrid(free).components(), _flood_fill_regions(free))


def test_the_largest_region_is_one_and_blocked_cells_zero():
    free = np.zeros((6, 5), bool)
    free[0, :2] = True  # 2 cells
    free[3:, 1:] = True  # 12 cells
    free[0, 4] = True  # 1 cell
    labels = FloorGrid(free).components()
    assert (labels[3:, 1:] == 1).all() and (labels[0, :2] == 2).all() and labels[0, 4] == 3
    assert (labels[~free] == 0).all()
