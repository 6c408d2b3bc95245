"""Cartesian heatmap grids for the two views, and the projection of 3D points onto them.

Radar frame: x right (horizontal array axis), y boresight, z up (vertical array axis) [m].

- Horizontal view: the plane z = 0 seen by the horizontal array; pixel rows are depth (y), columns are
  azimuth offset (x). A point (x, y, z) lands at (depth = sqrt(y^2 + z^2), azimuth = x): the array
  measures range and the direction cosine along x, and cannot tell y from z.
- Vertical view: the plane x = 0 seen by the vertical array; rows are depth (y), columns elevation (z).
  A point lands at (depth = sqrt(x^2 + y^2), elevation = z).

Pixel (i, j) covers [i, i + 1) x [j, j + 1) in pixel coordinates; its centre is at (i + 0.5, j + 0.5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfworld.errors import InputError


@dataclass(frozen=True)
class Axis:
    """A regular axis: ``num`` pixels over [start_m, stop_m] [m]."""

    name: str
    start_m: float
    stop_m: float
    num: int

    def __post_init__(self):
        if self.num < 2 or not self.stop_m > self.start_m:
            raise InputError(
                f"axis {self.name}: need num >= 2 and stop > start (got {self.num}, "
                f"[{self.start_m}, {self.stop_m}] m)"
            )

    @property
    def step_m(self) -> float:
        return (self.stop_m - self.start_m) / self.num

    def centers_m(self) -> np.ndarray:
        """[num] pixel centres [m]."""
        return self.start_m + (np.arange(self.num) + 0.5) * self.step_m

    def to_pixel(self, value_m: np.ndarray) -> np.ndarray:
        """Continuous pixel coordinate of metric values."""
        return (np.asarray(value_m) - self.start_m) / self.step_m


@dataclass(frozen=True)
class ViewGrid:
    """One view's grid: rows along ``depth``, columns along ``cross`` (azimuth or elevation).

    ``depth`` is the distance within the view's plane, not the range: a point (x, y, z) sits at
    depth sqrt(y^2 + z^2) in the horizontal view and sqrt(x^2 + y^2) in the vertical one, while its
    range is sqrt(x^2 + y^2 + z^2). :class:`PolarGrid` has range rows.
    """

    view: str
    depth: Axis
    cross: Axis

    @property
    def shape(self) -> tuple[int, int]:
        return (self.depth.num, self.cross.num)

    def pixel_points_m(self) -> np.ndarray:
        """[depth, cross, 3] pixel centres as 3D points [m] in the radar frame (in the view's plane)."""
        d, c = np.meshgrid(self.depth.centers_m(), self.cross.centers_m(), indexing="ij")
        zeros = np.zeros_like(d)
        if self.view == "horizontal":
            return np.stack([c, d, zeros], axis=-1)
        return np.stack([zeros, d, c], axis=-1)

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """Projects radar-frame points [..., 3] [m] to continuous pixel (col, row) [..., 2]."""
        p = np.asarray(points_m, dtype=np.float64)
        x, y, z = p[..., 0], p[..., 1], p[..., 2]
        if self.view == "horizontal":
            depth, cross = np.hypot(y, z), x
        else:
            depth, cross = np.hypot(x, y), z
        return np.stack([self.cross.to_pixel(cross), self.depth.to_pixel(depth)], axis=-1)

    def to_dict(self) -> dict:
        return {
            "axes": [self.depth.name, self.cross.name],
            "extent_m": [
                [self.depth.start_m, self.depth.stop_m],
                [self.cross.start_m, self.cross.stop_m],
            ],
            "shape": list(self.shape),
        }


@dataclass(frozen=True)
class HeatmapGrids:
    """The grid pair: ``horizontal`` (depth x azimuth) and ``vertical`` (depth x elevation)."""

    horizontal: ViewGrid
    vertical: ViewGrid

    def to_dict(self) -> dict:
        return {"horizontal": self.horizontal.to_dict(), "vertical": self.vertical.to_dict()}


def make_grids(
    depth_m: tuple[float, float],
    azimuth_m: tuple[float, float],
    elevation_m: tuple[float, float],
    shape_horizontal: tuple[int, int],
    shape_vertical: tuple[int, int],
) -> HeatmapGrids:
    """Builds both view grids from metric extents [m] and shapes (depth pixels, cross pixels)."""
    return HeatmapGrids(
        horizontal=ViewGrid(
            "horizontal",
            Axis("depth", *depth_m, shape_horizontal[0]),
            Axis("azimuth", *azimuth_m, shape_horizontal[1]),
        ),
        vertical=ViewGrid(
            "vertical",
            Axis("depth", *depth_m, shape_vertical[0]),
            Axis("elevation", *elevation_m, shape_vertical[1]),
        ),
    )


@dataclass(frozen=True)
class PolarGrid:
    """One view on a polar grid: rows are range [m] from the phase centre, columns the angle [rad]
    from boresight in the view's plane (azimuth toward +x for ``horizontal``, elevation toward +z
    for ``vertical``), both regular; pixel (i, j) centres at (i + 0.5, j + 0.5) as in :class:`ViewGrid`.

    A radar-frame point p lands at range |p| and angle asin(p_x / |p|) (horizontal) or
    asin(p_z / |p|) (vertical): the direction cosine its array measures.
    """

    view: str
    range_start_m: float
    range_stop_m: float
    num_range: int
    angle_max_rad: float
    num_angle: int

    def __post_init__(self):
        if self.num_range < 2 or self.num_angle < 2 or not self.range_stop_m > self.range_start_m:
            raise InputError("polar grid: need >= 2 pixels per axis and range_stop > range_start")
        if not 0 < self.angle_max_rad < np.pi / 2:
            raise InputError("polar grid: angle_max_rad must be in (0, pi / 2)")

    @property
    def shape(self) -> tuple[int, int]:
        return (self.num_range, self.num_angle)

    @property
    def range_step_m(self) -> float:
        return (self.range_stop_m - self.range_start_m) / self.num_range

    @property
    def angle_step_rad(self) -> float:
        return 2 * self.angle_max_rad / self.num_angle

    def ranges_m(self) -> np.ndarray:
        """[num_range] row centres [m]."""
        return self.range_start_m + (np.arange(self.num_range) + 0.5) * self.range_step_m

    def angles_rad(self) -> np.ndarray:
        """[num_angle] column centres [rad]."""
        return -self.angle_max_rad + (np.arange(self.num_angle) + 0.5) * self.angle_step_rad

    def pixel_points_m(self) -> np.ndarray:
        """[range, angle, 3] pixel centres as radar-frame points [m] in the view's plane."""
        r, a = np.meshgrid(self.ranges_m(), self.angles_rad(), indexing="ij")
        across, along, zeros = r * np.sin(a), r * np.cos(a), np.zeros_like(r)
        if self.view == "horizontal":
            return np.stack([across, along, zeros], axis=-1)
        return np.stack([zeros, along, across], axis=-1)

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """Projects radar-frame points [..., 3] [m] to continuous pixel (col, row) [..., 2]."""
        p = np.asarray(points_m, dtype=np.float64)
        r = np.linalg.norm(p, axis=-1)
        across = p[..., 0] if self.view == "horizontal" else p[..., 2]
        angle = np.arcsin(np.clip(across / np.maximum(r, 1e-12), -1.0, 1.0))
        col = (angle + self.angle_max_rad) / self.angle_step_rad
        return np.stack([col, (r - self.range_start_m) / self.range_step_m], axis=-1)

    def to_dict(self) -> dict:
        return {
            "axes": ["range", "azimuth" if self.view == "horizontal" else "elevation"],
            "extent": [
                [self.range_start_m, self.range_stop_m],
                [-self.angle_max_rad, self.angle_max_rad],
            ],
            "units": ["m", "rad"],
            "shape": list(self.shape),
        }


def polar_grid(grid: ViewGrid, angle_max_rad: float, range_bins: int = 0) -> PolarGrid:
    """The polar grid matching a Cartesian view grid: range over [0, the grid's farthest depth], the
    angle over the field of view +-``angle_max_rad``, with the same pixel counts (``range_bins``
    rows instead, when given)."""
    rows = range_bins or grid.depth.num
    return PolarGrid(grid.view, 0.0, grid.depth.stop_m, rows, angle_max_rad, grid.cross.num)
