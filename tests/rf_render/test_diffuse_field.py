"""The diffuse field fixed to a face: unit power, one spot's correlation area, and continuous."""

import numpy as np
import warp as wp

from rfworld.rf_render.renderer import check_device
from rfworld.rf_render.tracer import diffuse_phasor

SALT = 7


@wp.kernel
def _field(
    face: wp.array(dtype=int),
    u: wp.array(dtype=float),
    v: wp.array(dtype=float),
    spots: int,
    salt: int,
    out: wp.array(dtype=wp.vec2),
):
    i = wp.tid()
    out[i] = diffuse_phasor(face[i], u[i], v[i], spots, salt)


def _evaluate(face, u, v, spots: int, salt: int = SALT) -> np.ndarray:
    """[n] complex field values at barycentric (u, v) of the given faces."""
    dev = check_device("cpu")
    out = wp.zeros(len(face), dtype=wp.vec2, device=dev)
    args = [
        wp.array(np.asarray(x), dtype=t, device=dev)
        for x, t in ((face, int), (u, float), (v, float))
    ]
    wp.launch(_field, dim=len(face), inputs=[*args, spots, salt, out], device=dev)
    z = out.numpy()
    return z[:, 0] + 1j * z[:, 1]


def test_the_field_has_unit_power_and_one_spots_correlation_area():
    """Over many faces, the mean of |z|^2 is 1, and the correlation function E[z(x) z*(x + r)]
    (estimated over the face's (u, v) square at each offset r), integrated over r, is one spot's
    area, 1 / spots^2: what independent phases constant over each spot give."""
    spots, faces, grid = 8, 256, 128
    g = (np.arange(grid) + 0.5) / grid
    uu, vv = (x.ravel() for x in np.meshgrid(g, g, indexing="ij"))
    face = np.repeat(np.arange(faces), grid * grid).astype(np.int32)
    z = _evaluate(face, np.tile(uu, faces), np.tile(vv, faces), spots)
    z = z.reshape(faces, grid, grid)
    assert abs(np.mean(np.abs(z) ** 2) - 1.0) < 0.02
    # Circular correlation of the zero-padded grids, divided by the pairs at each offset.
    spectrum = np.fft.fft2(z, s=(2 * grid, 2 * grid))
    pairs = np.fft.ifft2(np.abs(np.fft.fft2(np.ones((grid, grid)), s=(2 * grid, 2 * grid))) ** 2)
    products = np.fft.ifft2(np.abs(spectrum) ** 2).real.mean(axis=0)
    # The field's correlation vanishes beyond two lattice cells (bilinear weights): sum out to 3.
    reach = int(np.ceil(3 * grid / (spots * 1.5536)))
    near = np.ix_(*[np.r_[0 : reach + 1, 2 * grid - reach : 2 * grid]] * 2)
    area = (products[near] / pairs.real[near]).sum() / grid**2
    # Over other salts the estimate spreads by about 2 %.
    assert abs(area * spots**2 - 1.0) < 0.08, area * spots**2


def test_the_field_is_continuous_where_a_piecewise_one_would_jump():
    """Moving a hit by 1e-3 of a face edge changes the field by at most a few times 1e-3 per
    lattice cell, everywhere (a field constant per spot would jump by about 1.3 at the spot edges
    that about 50 of the 4096 random points straddle); one spot per edge: one phase per face."""
    spots, n = 12, 4096
    rng = np.random.default_rng(0)
    u, v = rng.uniform(0, 1, n).astype(np.float32), rng.uniform(0, 1, n).astype(np.float32)
    face = rng.integers(0, 100, n).astype(np.int32)
    step = np.float32(1e-3)
    z = _evaluate(face, u, v, spots)
    du = np.abs(_evaluate(face, u + step, v, spots) - z)
    dv = np.abs(_evaluate(face, u, v + step, spots) - z)
    lattice = spots * 1.5536
    assert max(du.max(), dv.max()) < 5 * lattice * step
    whole = _evaluate(face, u, v, 1)
    same_face = _evaluate(face, rng.uniform(0, 1, n), rng.uniform(0, 1, n), 1)
    np.testing.assert_allclose(whole, same_face, atol=1e-6)
    assert np.allclose(np.abs(whole), 1.0, atol=1e-6)
