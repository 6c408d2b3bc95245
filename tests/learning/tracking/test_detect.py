"""Detections on synthetic residual maps with point-like people at known places."""

import numpy as np
import pytest

from rfworld.datasets.schema import GridSpec
from rfworld.learning.tracking.detect import DetectorConfig, detect_people, group_cells

GRIDS = {
    "horizontal": GridSpec.from_dict(
        {"axes": ["depth", "azimuth"], "extent_m": [[0, 8], [-4, 4]], "shape": [96, 96]}
    ),
    "vertical": GridSpec.from_dict(
        {"axes": ["depth", "elevation"], "extent_m": [[0, 8], [-1.6, 2.0]], "shape": [96, 48]}
    ),
}
POINTS = DetectorConfig(surface_to_centre_m=0.0)


def _blob(grid, row_m, col_m, sigma_m=0.15):
    (r0, r1), (c0, c1) = grid.extent_m
    rows = r0 + (np.arange(grid.shape[0]) + 0.5) * (r1 - r0) / grid.shape[0]
    cols = c0 + (np.arange(grid.shape[1]) + 0.5) * (c1 - c0) / grid.shape[1]
    return np.exp(-((rows[:, None] - row_m) ** 2 + (cols[None] - col_m) ** 2) / (2 * sigma_m**2))


def _maps(people, rng):
    h = rng.exponential(1e-3, GRIDS["horizontal"].shape)
    v = rng.exponential(1e-3, GRIDS["vertical"].shape)
    for (x, y, z), power in people:
        h = h + power * _blob(GRIDS["horizontal"], np.hypot(y, z), x)
        v = v + power * _blob(GRIDS["vertical"], np.hypot(x, y), z)
    return h, v


def test_a_person_is_placed_to_a_fraction_of_a_cell_with_its_elevation():
    rng = np.random.default_rng(0)
    x, y, z = 0.53, 3.21, 0.4  # off the cell centres (cells of 1/12 m)
    h, v = _maps([((x, y, z), 1.0)], rng)
    (det,) = detect_people(h, v, GRIDS, POINTS)
    assert np.linalg.norm(det.position_m - [x, y]) < 0.03
    assert det.z_peak_m == pytest.approx(z, abs=0.05)
    assert det.z_low_m < z < det.z_high_m


def test_the_body_centre_lies_behind_the_surface_the_radar_sees():
    rng = np.random.default_rng(1)
    h, v = _maps([((0.0, 3.0, 0.0), 1.0)], rng)
    (det,) = detect_people(h, v, GRIDS, DetectorConfig(surface_to_centre_m=0.12))
    assert det.position_m[1] == pytest.approx(3.12, abs=0.03)


def test_two_people_one_behind_the_other_stay_apart_and_weak_clutter_is_dropped():
    rng = np.random.default_rng(2)
    people = [((0.0, 3.0, 0.3), 1.0), ((0.0, 4.0, 0.3), 0.5), ((2.0, 5.0, 0.3), 0.01)]
    h, v = _maps(people, rng)
    dets = detect_people(h, v, GRIDS, POINTS)  # the third is 20 dB under the strongest
    assert len(dets) == 2
    assert dets[0].power > dets[1].power
    assert np.linalg.norm(dets[0].position_m - [0.0, 3.0]) < 0.05
    assert np.linalg.norm(dets[1].position_m - [0.0, 4.0]) < 0.05
    assert detect_people(np.zeros_like(h), v, GRIDS, POINTS) == []


def test_bad_config_is_refused():
    with pytest.raises(ValueError):
        DetectorConfig(merge_m=(0.0, 0.5)).validated()
    with pytest.raises(ValueError):
        DetectorConfig(max_detections=0).validated()


def test_a_sequence_is_grouped_as_its_maps_are_one_at_a_time():
    """``group_cells`` over [T, H, W] gives each map the groups, in the same order, that scipy's
    dilation and labelling of that map alone give, and links no cells across maps (a body
    standing still hits the same cells frame after frame)."""
    from scipy import ndimage

    grid = GRIDS["horizontal"]
    rng = np.random.default_rng(0)
    hits = rng.random((4, *grid.shape)) > 0.97
    hits[1:3, 20:24, 30:33] = True  # the same cells in consecutive maps
    cfg = DetectorConfig()
    seq = group_cells(hits, grid, cfg)
    reach = [
        max(1, round(m / 2 / s)) for m, s in zip(cfg.merge_m, grid.pixel_size_m(), strict=True)
    ]
    box = np.ones((2 * reach[0] + 1, 2 * reach[1] + 1), bool)
    for t in range(len(hits)):
        ref = np.where(hits[t], ndimage.label(ndimage.binary_dilation(hits[t], box))[0], 0)
        rank = lambda g: np.unique(g, return_inverse=True)[1].reshape(g.shape)  # noqa: E731
        assert np.array_equal(rank(seq[t]), rank(ref)) and ref.max() > 1
    assert not (set(np.unique(seq[1])) & set(np.unique(seq[2]))) - {0}
    with pytest.raises(ValueError, match=r"\[H, W\] or \[T, H, W\]"):
        group_cells(hits[0, 0], grid, cfg)
