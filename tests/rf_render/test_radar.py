import dataclasses

import numpy as np
import pytest

from rfworld.errors import InputError
from rfworld.rf_render.radar import PRESETS, SPEED_OF_LIGHT_MPS, radar_preset, validate_radar


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_are_valid_and_cover_their_grids(name):
    cfg = radar_preset(name)
    assert cfg.max_range_m >= cfg.grids.horizontal.depth.stop_m
    # Range resolution c / 2B over the bandwidth swept while sampling.
    swept = cfg.slope_hz_per_s * cfg.num_samples / cfg.sample_rate_hz
    assert swept <= cfg.bandwidth_hz * (1 + 1e-9)
    assert cfg.range_resolution_m == pytest.approx(SPEED_OF_LIGHT_MPS / (2 * swept))
    assert cfg.to_dict()["derived"]["wavelength_m"] == pytest.approx(cfg.wavelength_m)


def test_unknown_preset_names_the_choices():
    with pytest.raises(InputError, match="lowres"):
        radar_preset("nope")


def test_range_aliasing_is_refused():
    cfg = radar_preset("lowres")
    # Half the samples at half the rate over the same chirp: half the unambiguous range (4.8 m).
    short = dataclasses.replace(cfg, sample_rate_hz=cfg.sample_rate_hz / 2, num_samples=32)
    with pytest.raises(InputError, match="maximum range"):
        validate_radar(short)


def test_spatial_aliasing_is_refused():
    cfg = radar_preset("lowres")
    wide = tuple((2 * x, y, z) for x, y, z in cfg.horizontal_rx_m)
    with pytest.raises(InputError, match="aliases"):
        validate_radar(dataclasses.replace(cfg, horizontal_rx_m=wide))


def test_grid_outside_field_of_view_is_refused():
    cfg = radar_preset("lowres")
    g = cfg.grids.horizontal
    # Depth up to 2 m reaches +-3.46 m across at 60 deg; a grid from 4 to 6 m across lies outside.
    moved = dataclasses.replace(
        g,
        depth=dataclasses.replace(g.depth, stop_m=2.0),
        cross=dataclasses.replace(g.cross, start_m=4.0, stop_m=6.0),
    )
    with pytest.raises(InputError, match="field of view"):
        validate_radar(
            dataclasses.replace(cfg, grids=dataclasses.replace(cfg.grids, horizontal=moved))
        )


def test_angular_resolution_is_wavelength_over_aperture():
    cfg = radar_preset("rfpose")
    x = np.array([p[0] for p in cfg.horizontal_rx_m])
    spacing = x[1] - x[0]
    assert cfg.angular_resolution_rad("horizontal") == pytest.approx(
        cfg.wavelength_m / (12 * spacing)
    )
