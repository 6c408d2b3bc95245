"""On-device imaging against numpy: tile FFTs, noise statistics, and the rendered heatmaps against
the reference beamformer applied to the same IF samples."""

import numpy as np
import pytest
import trimesh
import warp as wp

from rfworld.rf_render import (
    BodySequence,
    MaterialTable,
    RadarPose,
    RenderConfig,
    Renderer,
    TriangleMesh,
)
from rfworld.rf_render.heatmap import Beamformer
from rfworld.rf_render.imaging import fft_rows, take_samples
from rfworld.rf_render.radar import radar_preset

POSE = RadarPose(np.zeros(3), np.eye(3))
TABLE = MaterialTable()


def _pairs(z: np.ndarray) -> wp.array:
    return wp.array(np.stack([z.real, z.imag], -1).astype(np.float32), dtype=wp.vec2, device="cpu")


def _complex(a: wp.array) -> np.ndarray:
    v = a.numpy()
    return v[..., 0] + 1j * v[..., 1]


@pytest.mark.parametrize("size", [256, 2048])
def test_tile_ffts_match_numpy(size):
    rng = np.random.default_rng(size)
    z = rng.standard_normal((5, size)) + 1j * rng.standard_normal((5, size))
    forward = _pairs(z)
    fft_rows(forward, inverse=False)
    ref = np.fft.fft(z, axis=-1)
    assert np.abs(_complex(forward) - ref).max() <= 1e-5 * np.abs(ref).max()
    inverse = _pairs(z)
    fft_rows(inverse, inverse=True)
    ref = np.fft.ifft(z, axis=-1) * size
    assert np.abs(_complex(inverse) - ref).max() <= 1e-5 * np.abs(ref).max()


def test_noise_has_the_requested_power_and_depends_on_the_sequence_row():
    sigma, shape = 0.5, (4, 3, 512)
    source = wp.zeros(shape, dtype=wp.vec2, device="cpu")
    whole = wp.zeros(shape, dtype=wp.vec2, device="cpu")
    wp.launch(take_samples, dim=shape, inputs=[source, 0, sigma, 7], outputs=[whole], device="cpu")
    z = _complex(whole)
    # 6,144 complex samples: the power's standard error is 1.3 %; real and imaginary independent.
    assert abs(np.mean(np.abs(z) ** 2) / (2 * sigma**2) - 1) < 0.05
    assert abs(np.mean(z.real * z.imag)) < 0.05 * sigma**2
    assert abs(np.mean(z)) < 0.05 * sigma
    # Rows 2 and 3 launched alone, as the launch's rows 0 and 1, get the same noise.
    tail = wp.zeros((2, 3, 512), dtype=wp.vec2, device="cpu")
    wp.launch(take_samples, dim=(2, 3, 512), inputs=[tail, 2, sigma, 7], outputs=[tail])
    np.testing.assert_array_equal(_complex(tail), z[2:])


@pytest.mark.parametrize("preset", ["lowres", "ti77"])
def test_rendered_heatmaps_equal_the_reference_beamformer_on_the_same_if(preset):
    """A moving sphere over a floor, with noise: render()'s heatmaps against heatmap.Beamformer run
    in numpy on if_samples() of the same renderer, frames, seed and noise."""
    radar = radar_preset(preset)
    floor = trimesh.creation.box(extents=[3.0, 3.0, 0.05])
    room = TriangleMesh(
        floor.vertices + [0.0, 3.0, -1.2],
        floor.faces,
        np.full(len(floor.faces), TABLE.index("concrete"), np.int32),
    )
    s = trimesh.creation.icosphere(subdivisions=3, radius=0.2)
    t = np.arange(3)[:, None, None] / radar.frame_rate_hz
    verts = s.vertices[None] + np.array([0.4, 2.8, 0.1]) + t * np.array([0.0, 1.0, 0.0])
    body = BodySequence(
        verts.astype(np.float32),
        s.faces.astype(np.int32),
        np.full(len(s.faces), TABLE.index("skin"), np.int32),
    )
    cfg = RenderConfig(48, 32, frames_per_launch=2)
    renderer = Renderer(radar, room, POSE, cfg, TABLE, "cpu", seed=5)
    maps = renderer.render(body, seed=9)
    iq = renderer.if_samples(body, seed=9)[:, 0]
    bf = Beamformer(radar, cfg.range_window, cfg.array_window)
    spectrum = bf.range_spectrum(iq)
    for view in ("horizontal", "vertical"):
        ref = bf.view(spectrum, view)
        got = getattr(maps, view)
        assert got.shape == ref.shape
        assert np.linalg.norm(got - ref) <= 1e-5 * np.linalg.norm(ref)
        assert (got[:, ~bf.tables[view].fov] == 0).all()
