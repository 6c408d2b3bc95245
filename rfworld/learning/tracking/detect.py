"""People detected in one frame of background-removed maps: CFAR cells of the horizontal view
(depth x azimuth) grouped into people, each placed at its strongest cell refined to a fraction of
a cell (a parabola through the log powers of its neighbours), and given an elevation span from the
vertical view (depth x elevation) in its range.

Geometry (radar frame, x right, y boresight, z up): a point (x, y, z) lies at horizontal depth
sqrt(y^2 + z^2) and azimuth x, and at vertical depth sqrt(x^2 + y^2) and elevation z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfworld.datasets.schema import GridSpec
from rfworld.learning.tracking.cfar import CfarConfig, ca_cfar


@dataclass(frozen=True)
class DetectorConfig:
    """How one frame's CFAR cells become people.

    Attributes:
      cfar: the CFAR window and false-alarm rate on the horizontal view's residual power.
      merge_m: CFAR cells closer than this [m] along the range and across it belong to one
        person (a body spreads over several cells and blobs, far more across the range, where
        the beam is wide, than along it, where people one behind the other stay apart).
      band_m: half-width [m] of the vertical view's depth band read at a person's range.
      span_db: the elevation span covers the band's profile within this [dB] of its peak.
      max_detections: the strongest this many groups are kept [count].
      keep_within_db: only groups within this [dB] of the frame's strongest are kept (multipath
        ghosts and clutter residue are mostly far weaker than a body's direct return).
      surface_to_centre_m: the radar sees a body's near surface; its centre (the hips) lies
        about this much [m] farther along the ray (half a torso's depth), where the detection
        is placed.
    """

    cfar: CfarConfig = CfarConfig()
    merge_m: tuple[float, float] = (0.3, 0.6)
    band_m: float = 0.3
    span_db: float = 10.0
    max_detections: int = 6
    keep_within_db: float = 15.0
    surface_to_centre_m: float = 0.12

    def validated(self) -> DetectorConfig:
        """Raises ValueError for a bad setting."""
        self.cfar.validated()
        if not (min(self.merge_m) > 0 and self.band_m > 0 and self.span_db > 0
                and self.keep_within_db > 0):  # fmt: skip
            raise ValueError(f"detector: merge_m, band_m and span_db must be > 0 (got {self})")
        if self.max_detections < 1:
            raise ValueError(f"detector: max_detections must be >= 1 (got {self.max_detections})")
        return self


@dataclass(frozen=True)
class Detection:
    """One person-sized group of detections.

    Attributes:
      position_m: (x, y) [m] of the body's centre on the floor plane, radar frame.
      depth_m, azimuth_m: the horizontal view's coordinates of the centroid [m].
      power: the group's summed residual power (the map's units).
      width_m, depth_extent_m: the group's extent across and along the range [m].
      z_low_m, z_high_m, z_peak_m: elevation span and the profile's power-weighted centre [m]
        (NaN without a vertical profile).
    """

    position_m: np.ndarray
    depth_m: float
    azimuth_m: float
    power: float
    width_m: float
    depth_extent_m: float
    z_low_m: float
    z_high_m: float
    z_peak_m: float


def _elevation(
    vertical: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    depth_m: float,
    cfg: DetectorConfig,
) -> tuple[float, float, float]:
    """(low, high, centre) [m] of the elevation profile in the depth band at ``depth_m`` of the
    vertical map, whose row and column centres [m] are ``rows`` and ``cols``."""
    band = np.abs(rows - depth_m) < cfg.band_m
    if not band.any():
        return np.nan, np.nan, np.nan
    profile = vertical[band].sum(0)
    peak = profile.max()
    if not peak > 0:
        return np.nan, np.nan, np.nan
    on = np.flatnonzero(profile >= peak * 10 ** (-cfg.span_db / 10))
    step = cols[1] - cols[0] if len(cols) > 1 else 0.0
    centre = float((profile * cols).sum() / profile.sum())
    return float(cols[on[0]] - step / 2), float(cols[on[-1]] + step / 2), centre


def _vertex(lo: float, mid: float, hi: float) -> float:
    """Offset [cells] (-0.5..0.5) of the vertex of the parabola through the log powers of three
    neighbouring cells: exact for a Gaussian peak, close for a beam's main lobe."""
    a, b, c = (np.log(max(v, 1e-300)) for v in (lo, mid, hi))
    den = a - 2 * b + c
    return min(max(float(0.5 * (a - c) / den), -0.5), 0.5) if den < 0 else 0.0


def _peak_position(power, rows, cols, i: int, j: int) -> tuple[float, float]:
    """(row, column) [m] of the peak at cell (i, j) to a fraction of a cell (``_vertex`` along
    each axis; a peak on the map's edge stays at its cell centre)."""
    nr, nc = power.shape
    di = _vertex(power[i - 1, j], power[i, j], power[i + 1, j]) if 0 < i < nr - 1 else 0.0
    dj = _vertex(power[i, j - 1], power[i, j], power[i, j + 1]) if 0 < j < nc - 1 else 0.0
    step_r = rows[1] - rows[0] if nr > 1 else 0.0
    step_c = cols[1] - cols[0] if nc > 1 else 0.0
    return float(rows[i] + di * step_r), float(cols[j] + dj * step_c)


def group_cells(hits: np.ndarray, grid: GridSpec, config: DetectorConfig) -> np.ndarray:
    """[H, W] or [T, H, W] int: the CFAR cells ``hits`` (same shape, bool) of each map numbered
    by the person-sized group they belong to (cells within ``merge_m`` of each other join), 0
    elsewhere; the maps of a sequence are grouped apart, numbered in raster order as one map at
    a time would be (one pass over the sequence is faster).

    Raises:
      ValueError: hits of other than two or three dimensions.
    """
    from scipy import ndimage  # imported here: training on labelled boxes needs no scipy

    if hits.ndim not in (2, 3):
        raise ValueError(f"CFAR cells: need [H, W] or [T, H, W] (got shape {hits.shape})")
    step = grid.pixel_size_m()
    reach = [max(1, int(round(m / 2 / s))) for m, s in zip(config.merge_m, step, strict=True)]
    # Grown by the (2 r + 1)-cell rectangle, one axis after the other (a rectangle is the sum of
    # its sides), within each map: no growth or links across the maps of a sequence.
    grown = np.ascontiguousarray(hits, bool).view(np.uint8)
    for axis, r in zip((-2, -1), reach, strict=True):
        grown = ndimage.maximum_filter1d(grown, 2 * r + 1, axis=axis, mode="constant")
    cross = ndimage.generate_binary_structure(2, 1)
    if hits.ndim == 3:
        cross = np.stack([np.zeros_like(cross), cross, np.zeros_like(cross)])
    labels, _ = ndimage.label(grown.view(bool), cross)
    return np.where(hits, labels, 0)


def detect_people(
    horizontal: np.ndarray,
    vertical: np.ndarray,
    grids: dict[str, GridSpec],
    config: DetectorConfig | None = None,
    hits: np.ndarray | None = None,
    groups: np.ndarray | None = None,
) -> list[Detection]:
    """People in one frame, strongest first.

    Args:
      horizontal: [depth, azimuth] residual power of the horizontal view (static returns removed;
        non-negative); vertical: [depth, elevation] of the vertical view.
      grids: the views' grids by name (``horizontal``, ``vertical``).
      hits: the horizontal view's CFAR detections [depth, azimuth] when already known (CFAR
        runs on a whole sequence at once faster than frame by frame).
      groups: ``group_cells`` of those detections when already known (likewise).
    """
    cfg = (config or DetectorConfig()).validated()
    gh, gv = grids["horizontal"], grids["vertical"]
    if groups is None:
        if hits is None:
            hits = ca_cfar(horizontal, cfg.cfar).detected
        groups = group_cells(hits, gh, cfg)
    if not groups.any():
        return []
    step = gh.pixel_size_m()
    rows, cols = gh.centers_m()
    rows_v, cols_v = gv.centers_m()
    cells = np.flatnonzero(groups)  # every grouped cell once, in groups below
    cells = cells[np.argsort(groups.ravel()[cells], kind="stable")]
    starts = np.flatnonzero(np.diff(groups.ravel()[cells], prepend=0))
    power = horizontal.ravel()
    found = []  # (summed power, cells) per group; placed below only if kept
    for group in np.split(cells, starts[1:]):
        total = float(power[group].sum())
        if total > 0:
            found.append((total, group))
    found.sort(key=lambda g: -g[0])
    if found:
        weakest = found[0][0] * 10 ** (-cfg.keep_within_db / 10)
        found = [g for g in found if g[0] >= weakest]
    out = []
    for total, group in found[: cfg.max_detections]:
        r, c = np.unravel_index(group, groups.shape)
        k = int(np.argmax(power[group]))
        depth, x = _peak_position(horizontal, rows, cols, r[k], c[k])
        width, extent = np.ptp(cols[c]) + step[1], np.ptp(rows[r]) + step[0]
        # Horizontal depth sqrt(y^2 + z^2); vertical depth sqrt(x^2 + y^2). The vertical band is
        # read at z = 0 (the radar's height: the range differs by z^2 / 2 depth, a few cm);
        # the floor-plane position uses the elevation found.
        z_low, z_high, z_peak = _elevation(vertical, rows_v, cols_v, float(np.hypot(x, depth)), cfg)
        z = 0.0 if np.isnan(z_peak) else z_peak
        y = float(np.sqrt(max(depth**2 - z**2, 1e-6)))
        floor = np.array([x, y]) * (1.0 + cfg.surface_to_centre_m / max(np.hypot(x, y), 1e-6))
        out.append(
            Detection(floor, depth, x, total, float(width), float(extent), z_low, z_high, z_peak)
        )
    return out
