"""Where a person can walk: an occupancy grid of the floor and shortest collision-free paths on it."""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

CELL_M = 0.1
"""Grid cell size [m]."""

BODY_RADIUS_M = 0.3
"""Clearance [m] kept between a walking person's centre and walls or furniture."""


@dataclass(frozen=True)
class FloorGrid:
    """Walkable cells of a room floor.

    Attributes:
      free: [nx, ny] bool, True where a person's centre may be.
      cell_m: cell size [m]; cell (i, j) is centred at ((i + 0.5) cell_m, (j + 0.5) cell_m).
    """

    free: np.ndarray
    cell_m: float = CELL_M

    def cell(self, xy: np.ndarray) -> tuple[int, int]:
        i, j = (np.asarray(xy) / self.cell_m).astype(int)
        return int(np.clip(i, 0, self.free.shape[0] - 1)), int(
            np.clip(j, 0, self.free.shape[1] - 1)
        )

    def center(self, i: int, j: int) -> np.ndarray:
        return (np.array([i, j], dtype=float) + 0.5) * self.cell_m

    def is_free(self, xy: np.ndarray) -> bool:
        return bool(self.free[self.cell(xy)])

    def segment_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        """True when every point of segment a-b lies on free cells."""
        n = int(np.ceil(np.linalg.norm(np.asarray(b) - a) / (self.cell_m / 2))) + 1
        pts = np.asarray(a) + np.linspace(0, 1, n)[:, None] * (np.asarray(b) - a)
        idx = np.clip((pts / self.cell_m).astype(int), 0, np.array(self.free.shape) - 1)
        return bool(self.free[idx[:, 0], idx[:, 1]].all())

    def components(self) -> np.ndarray:
        """[nx, ny] int labels of 4-connected free regions (0 = blocked), largest first = 1
        (regions of one size in the order their first cells come in row-major order)."""
        labels, count = ndimage.label(self.free)  # 4-connected: the default cross structure
        sizes = np.bincount(labels.ravel(), minlength=count + 1)[1:]
        order = np.argsort(sizes)[::-1]
        remap = np.zeros(count + 1, dtype=np.int32)
        remap[order + 1] = np.arange(1, count + 1)
        return remap[labels]

    def shortest_path(self, start_xy: np.ndarray, goal_xy: np.ndarray) -> np.ndarray | None:
        """A* over 8-connected free cells, then shortcut by line of sight: [K, 2] [m] or None."""
        s, g = self.cell(start_xy), self.cell(goal_xy)
        if not (self.free[s] and self.free[g]):
            return None
        nx, ny = self.free.shape
        steps = [
            (1, 0, 1.0),
            (-1, 0, 1.0),
            (0, 1, 1.0),
            (0, -1, 1.0),
            (1, 1, 2**0.5),
            (1, -1, 2**0.5),
            (-1, 1, 2**0.5),
            (-1, -1, 2**0.5),
        ]
        best = {s: 0.0}
        parent = {s: s}
        heap = [(0.0, s)]
        while heap:
            _, cur = heapq.heappop(heap)
            if cur == g:
                break
            for di, dj, cost in steps:
                nb = (cur[0] + di, cur[1] + dj)
                if not (0 <= nb[0] < nx and 0 <= nb[1] < ny) or not self.free[nb]:
                    continue
                if (
                    di
                    and dj
                    and not (self.free[cur[0] + di, cur[1]] and self.free[cur[0], cur[1] + dj])
                ):
                    continue  # no corner cutting
                new = best[cur] + cost
                if new < best.get(nb, np.inf):
                    best[nb] = new
                    parent[nb] = cur
                    heapq.heappush(heap, (new + np.hypot(g[0] - nb[0], g[1] - nb[1]), nb))
        if g not in parent:
            return None
        cells = [g]
        while cells[-1] != s:
            cells.append(parent[cells[-1]])
        pts = [self.center(*c) for c in reversed(cells)]
        pts[0], pts[-1] = np.asarray(start_xy, float), np.asarray(goal_xy, float)
        out = [pts[0]]
        k = 0
        while k < len(pts) - 1:
            far = len(pts) - 1
            while far > k + 1 and not self.segment_free(pts[k], pts[far]):
                far -= 1
            out.append(pts[far])
            k = far
        return np.array(out)


def _fill_rect(free: np.ndarray, corners: np.ndarray, cell: float) -> None:
    """Blocks cells whose centre lies inside the convex quad ``corners`` [4, 2] (counter-clockwise)."""
    lo = np.floor(corners.min(0) / cell).astype(int)
    hi = np.ceil(corners.max(0) / cell).astype(int)
    lo = np.clip(lo, 0, np.array(free.shape) - 1)
    hi = np.clip(hi, 0, np.array(free.shape))
    ii, jj = np.meshgrid(np.arange(lo[0], hi[0]), np.arange(lo[1], hi[1]), indexing="ij")
    pts = (np.stack([ii, jj], -1) + 0.5) * cell
    inside = np.ones(ii.shape, dtype=bool)
    for k in range(4):
        a, b = corners[k], corners[(k + 1) % 4]
        inside &= (b[0] - a[0]) * (pts[..., 1] - a[1]) - (b[1] - a[1]) * (pts[..., 0] - a[0]) >= 0
    free[ii[inside], jj[inside]] = False


def floor_grid(
    size_xy: tuple[float, float], footprints: list[np.ndarray], radius_m: float = BODY_RADIUS_M
) -> FloorGrid:
    """The walkable grid of a room of interior ``size_xy`` [m] with furniture ``footprints``
    ([4, 2] corners [m], counter-clockwise, already grown by ``radius_m``)."""
    nx, ny = (int(np.ceil(v / CELL_M)) for v in size_xy)
    centers_x = (np.arange(nx) + 0.5) * CELL_M
    centers_y = (np.arange(ny) + 0.5) * CELL_M
    free = np.ones((nx, ny), dtype=bool)
    free[(centers_x < radius_m) | (centers_x > size_xy[0] - radius_m), :] = False
    free[:, (centers_y < radius_m) | (centers_y > size_xy[1] - radius_m)] = False
    for quad in footprints:
        _fill_rect(free, quad, CELL_M)
    return FloorGrid(free)
