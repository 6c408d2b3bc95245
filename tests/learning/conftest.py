"""Fixtures of the learning tests: small grids for models built without a corpus."""

import pytest

from rfworld.datasets.schema import GridSpec


@pytest.fixture
def toy_grids() -> dict[str, GridSpec]:
    """A 16 x 16 horizontal (depth x azimuth) and 16 x 8 vertical (depth x elevation) grid over
    8 m of depth: a pose model's views at a few pixels a metre."""
    return {
        "horizontal": GridSpec.from_dict(
            {"axes": ["depth", "azimuth"], "extent_m": [[0, 8], [-4, 4]], "shape": [16, 16]}
        ),
        "vertical": GridSpec.from_dict(
            {"axes": ["depth", "elevation"], "extent_m": [[0, 8], [-1.6, 2]], "shape": [16, 8]}
        ),
    }
