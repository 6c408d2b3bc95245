"""Cell-averaging CFAR over a 2D map (range x angle): a detection where a cell's power exceeds
``alpha`` times the mean of the training cells around it, outside a guard band.

For square-law (exponentially distributed) noise power and N training cells, the threshold factor
``alpha = N (Pfa^(-1/N) - 1)`` gives exactly the false-alarm probability Pfa (Richards,
"Fundamentals of Radar Signal Processing", section 6.5). Cells near the map's edges have fewer
training cells; each cell's factor is computed from its own count, so Pfa holds there too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CfarConfig:
    """A 2D cell-averaging CFAR window (cells along each map axis, rows then columns).

    Attributes:
      guard_cells: (rows, columns) on each side of the cell under test left out of the average
        (a target spreads over a few cells).
      training_cells: (rows, columns) on each side beyond the guard cells that are averaged.
      false_alarm_rate: probability [0..1] that a noise-only cell is declared a detection.
    """

    guard_cells: tuple[int, int] = (2, 2)
    training_cells: tuple[int, int] = (4, 4)
    false_alarm_rate: float = 1e-3

    def validated(self) -> CfarConfig:
        """Raises ValueError for a bad window or rate."""
        if len(self.guard_cells) != 2 or min(self.guard_cells) < 0:
            raise ValueError(f"CFAR guard_cells: need two counts >= 0 (got {self.guard_cells})")
        if len(self.training_cells) != 2 or min(self.training_cells) < 0:
            raise ValueError(
                f"CFAR training_cells: need two counts >= 0 (got {self.training_cells})"
            )
        if sum(self.training_cells) < 1:
            raise ValueError("CFAR training_cells: need at least one training cell")
        if not 0.0 < self.false_alarm_rate < 1.0:
            raise ValueError(
                f"CFAR false_alarm_rate: must be in (0, 1) (got {self.false_alarm_rate})"
            )
        return self


def threshold_factor(training_cells: np.ndarray | int, false_alarm_rate: float) -> np.ndarray:
    """CA-CFAR factor ``alpha`` on the mean of N training cells for exponential noise power."""
    n = np.asarray(training_cells, np.float64)
    return n * (false_alarm_rate ** (-1.0 / np.maximum(n, 1.0)) - 1.0)


def _summed_area(x: np.ndarray, reach: tuple[int, int]) -> np.ndarray:
    """[..., H + 2 rr + 1, W + 2 rc + 1] summed-area table of x [..., H, W] with ``reach`` (rr,
    rc) cells of zeros around it (and a leading zero row and column), so that boxes reaching up
    to that far off the map read it with slices. Sums of zeros are exact, so the table's values
    over the map are those of the table without the margin."""
    rr, rc = reach
    s = np.zeros(x.shape[:-2] + (x.shape[-2] + 2 * rr + 1, x.shape[-1] + 2 * rc + 1))
    s[..., rr + 1 : rr + 1 + x.shape[-2], rc + 1 : rc + 1 + x.shape[-1]] = x
    return s.cumsum(-2, out=s).cumsum(-1, out=s)


def _box_sums(table: np.ndarray, reach: tuple[int, int], half: tuple[int, int]) -> np.ndarray:
    """Sums over the (2 hr + 1) x (2 hc + 1) box around each cell, clipped to the map, from a
    ``_summed_area`` table with margins ``reach`` >= ``half``."""
    (rr, rc), (hr, hc) = reach, half
    h, w = table.shape[-2] - 2 * rr - 1, table.shape[-1] - 2 * rc - 1
    r0, r1 = slice(rr - hr, rr - hr + h), slice(rr + hr + 1, rr + hr + 1 + h)
    c0, c1 = slice(rc - hc, rc - hc + w), slice(rc + hc + 1, rc + hc + 1 + w)
    return table[..., r1, c1] - table[..., r0, c1] - table[..., r1, c0] + table[..., r0, c0]


@dataclass(frozen=True)
class CfarResult:
    """Per cell of maps [..., H, W]: ``detected`` (bool), ``threshold`` (the power it had to
    exceed, the map's units) and ``noise`` (the training cells' mean)."""

    detected: np.ndarray
    threshold: np.ndarray
    noise: np.ndarray


def ca_cfar(power: np.ndarray, config: CfarConfig | None = None) -> CfarResult:
    """Cell-averaging CFAR on power maps [..., H, W] (any non-negative power units).

    Raises:
      ValueError: a map of fewer than two dimensions, or a bad config.
    """
    cfg = (config or CfarConfig()).validated()
    p = np.asarray(power, np.float64)
    if p.ndim < 2:
        raise ValueError(f"CFAR needs maps [..., H, W] (got shape {p.shape})")
    (gr, gc), (tr, tc) = cfg.guard_cells, cfg.training_cells
    outer, inner = (gr + tr, gc + tc), (gr, gc)
    ones = _summed_area(np.ones(p.shape[-2:]), outer)
    count = _box_sums(ones, outer, outer) - _box_sums(ones, outer, inner)  # training cells [H, W]
    table = _summed_area(p, outer)
    noise = (_box_sums(table, outer, outer) - _box_sums(table, outer, inner)) / np.maximum(
        count, 1.0
    )
    threshold = threshold_factor(count, cfg.false_alarm_rate) * noise
    return CfarResult(p > threshold, threshold, noise)
