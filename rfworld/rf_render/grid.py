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
    """One view's grid: rows along ``depth``, columns along ``cross`` (azimuth or elevation)."""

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
