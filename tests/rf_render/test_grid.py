import numpy as np

from rfworld.datasets.preview import project_keypoints
from rfworld.datasets.schema import GridSpec
from rfworld.rf_render.radar import radar_preset


def test_projection_matches_between_renderer_and_corpus_grids():
    grids = radar_preset("lowres").grids
    pts = np.random.default_rng(0).uniform([-2, 0.5, -1], [2, 7, 1.5], (50, 3))
    for view in ("horizontal", "vertical"):
        g = getattr(grids, view)
        spec = GridSpec.from_dict(g.to_dict())
        np.testing.assert_allclose(project_keypoints(view, spec, pts), g.project(pts), atol=1e-9)


def test_pixel_points_lie_in_their_view_plane_and_project_to_their_pixel_centres():
    grids = radar_preset("lowres").grids
    for view in ("horizontal", "vertical"):
        g = getattr(grids, view)
        pts = g.pixel_points_m()
        uv = g.project(pts)
        rows, cols = np.meshgrid(np.arange(g.shape[0]), np.arange(g.shape[1]), indexing="ij")
        np.testing.assert_allclose(uv[..., 0], cols + 0.5, atol=1e-9)
        np.testing.assert_allclose(uv[..., 1], rows + 0.5, atol=1e-9)
