"""The primary rays: a stratified, jittered grid of directions over the radar's field of view."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from rfworld.rf_render.radar import RadarConfig

if TYPE_CHECKING:
    from rfworld.rf_render.render_config import RenderConfig


def ray_cell_rad(radar: RadarConfig, config: RenderConfig) -> tuple[float, float]:
    """[rad] azimuth and elevation sides of a primary ray's cell over the field of view."""
    return (
        2 * radar.fov_azimuth_rad / config.rays_azimuth,
        2 * radar.fov_elevation_rad / config.rays_elevation,
    )


def ray_directions(
    radar: RadarConfig, config: RenderConfig, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stratified, jittered primary rays over the field of view: one per cell of an azimuth x
    elevation grid, at a uniform random place in it.

    Returns:
      directions [num_rays, 3] unit vectors in the radar frame; the solid angle [num_rays] [sr] of
      each ray's cell; and the way from each ray to its cell's centre [num_rays, 2] in cells
      (azimuth, elevation; each in [-0.5, 0.5]), for the cell integral of ``kernels.scattering.cell_sample``.
    """
    rng = np.random.default_rng([int(seed), 4099])
    na, ne = config.rays_azimuth, config.rays_elevation
    a_max, e_max = radar.fov_azimuth_rad, radar.fov_elevation_rad
    da, de = ray_cell_rad(radar, config)
    ia, ie = np.meshgrid(np.arange(na), np.arange(ne), indexing="ij")
    ja, je = rng.random(ia.shape), rng.random(ie.shape)
    az = -a_max + (ia + ja) * da
    el = -e_max + (ie + je) * de
    dirs = np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)], axis=-1)
    to_centre = np.stack([0.5 - ja, 0.5 - je], axis=-1)
    low = -e_max + ie * de
    omega = da * (np.sin(low + de) - np.sin(low))
    return dirs.reshape(-1, 3), omega.reshape(-1), to_centre.reshape(-1, 2)
