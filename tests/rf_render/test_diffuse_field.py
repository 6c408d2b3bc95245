"""The diffuse field fixed to a face: unit power, one spot's correlation area, and continuous."""

import numpy as np
import warp as wp

from rfworld.rf_render.device import check_device
from rfworld.rf_render.kernels.geometry import build_mesh
from rfworld.rf_render.kernels.scattering import VERTEX_FIELD_FACES, diffuse_phasor, vertex_phasor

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
    that about 50 of the 4096 random points straddle)."""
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


@wp.kernel
def _vertex_field(
    mesh: wp.uint64,
    face: wp.array(dtype=int),
    u: wp.array(dtype=float),
    v: wp.array(dtype=float),
    salt: int,
    out: wp.array(dtype=wp.vec2),
):
    i = wp.tid()
    out[i] = vertex_phasor(mesh, face[i], u[i], v[i], 0, salt)


def _square_grid(cells: int, dev):
    """A plane of ``cells`` x ``cells`` unit squares, each cut along its diagonal into faces 2 k
    (corners 00, 10, 11) and 2 k + 1 (00, 11, 01), square k = i * cells + j at (i, j)."""
    n = cells + 1
    ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    points = np.stack([ii.ravel(), jj.ravel(), np.zeros(n * n)], 1).astype(np.float32)
    i, j = (x.ravel() for x in np.meshgrid(np.arange(cells), np.arange(cells), indexing="ij"))
    p00, p10, p01, p11 = i * n + j, (i + 1) * n + j, i * n + j + 1, (i + 1) * n + j + 1
    faces = np.stack([np.stack([p00, p10, p11], 1), np.stack([p00, p11, p01], 1)], 1)
    return build_mesh(
        wp.array(points, dtype=wp.vec3, device=dev),
        wp.array(faces.reshape(-1).astype(np.int32), dtype=wp.int32, device=dev),
    )


def _vertex_field_at(mesh, cells: int, x, y, salt: int, dev) -> np.ndarray:
    """[n] the vertex field at plane points (x, y) of :func:`_square_grid`'s mesh."""
    i, j = np.minimum(x.astype(int), cells - 1), np.minimum(y.astype(int), cells - 1)
    fx, fy = x - i, y - j
    lower = fx >= fy  # face (00, 10, 11): x = i + 1 - u, y = j + 1 - u - v
    face = 2 * (i * cells + j) + np.where(lower, 0, 1)
    u = np.where(lower, 1 - fx, 1 - fy)
    v = np.where(lower, fx - fy, fx)
    out = wp.zeros(len(x), dtype=wp.vec2, device=dev)
    args = [wp.array(a, dtype=t, device=dev) for a, t in ((face, int), (u, float), (v, float))]
    wp.launch(_vertex_field, dim=len(x), inputs=[mesh.id, *args, salt, out], device=dev)
    z = out.numpy()
    return z[:, 0] + 1j * z[:, 1]


def test_the_vertex_field_is_continuous_across_edges_with_unit_power_and_its_area():
    """Faces of one spot or less: the field is the same on both sides of a shared edge and at a
    vertex is that vertex's phasor; over a plane of equal faces its mean power is 1 and its
    correlation function integrates to VERTEX_FIELD_FACES faces (what makes a face's diffuse
    power its Lambertian share)."""
    dev = check_device("cpu")
    cells = 32
    mesh = _square_grid(cells, dev)
    # The diagonal of square (3, 5) and the edge it shares with square (4, 5), from both sides.
    t = np.linspace(0.05, 0.95, 7)
    out = wp.zeros(2 * len(t), dtype=wp.vec2, device=dev)
    face = np.r_[np.full(len(t), 2 * (3 * cells + 5)), np.full(len(t), 2 * (3 * cells + 5) + 1)]
    u = np.r_[1 - t, 1 - t]  # the diagonal: u = 1 - t, v = 0 (lower), v = t (upper)
    v = np.r_[np.zeros(len(t)), t]
    # Lower face: (1 - u - v) = t on the diagonal; upper face: w = fy - fx = 0 there.
    args = [wp.array(a, dtype=ty, device=dev) for a, ty in ((face, int), (u, float), (v, float))]
    wp.launch(_vertex_field, dim=len(face), inputs=[mesh.id, *args, SALT, out], device=dev)
    z = out.numpy()
    np.testing.assert_allclose(z[: len(t)], z[len(t) :], atol=1e-6)
    x = np.r_[np.full(len(t), 3.999999), np.full(len(t), 4.0)].astype(np.float32)
    y = np.r_[5 + t, 5 + t].astype(np.float32)
    across = _vertex_field_at(mesh, cells, x, y, SALT, dev)
    np.testing.assert_allclose(across[: len(t)], across[len(t) :], atol=1e-4)
    corner = _vertex_field_at(mesh, cells, np.float32([7.0]), np.float32([9.0]), SALT, dev)
    assert abs(abs(corner[0]) - 1.0) < 1e-6
    # Power and correlation area over the plane, 8 samples per unit, 64 salts (the estimate
    # spreads by about 1.5 % between sets of salts).
    grid, salts = 8 * cells, 64
    g = (np.arange(grid) + 0.5) / 8
    xx, yy = (a.ravel().astype(np.float32) for a in np.meshgrid(g, g, indexing="ij"))
    power, products = 0.0, 0.0
    for salt in range(salts):
        z = _vertex_field_at(mesh, cells, xx, yy, salt, dev).reshape(grid, grid)
        power += np.mean(np.abs(z) ** 2) / salts
        spectrum = np.fft.fft2(z, s=(2 * grid, 2 * grid))
        products = products + np.fft.ifft2(np.abs(spectrum) ** 2).real / salts
    assert abs(power - 1.0) < 0.02
    pairs = np.fft.ifft2(np.abs(np.fft.fft2(np.ones((grid, grid)), s=(2 * grid, 2 * grid))) ** 2)
    reach = 3 * 8  # the correlation vanishes beyond two edges
    near = np.ix_(*[np.r_[0 : reach + 1, 2 * grid - reach : 2 * grid]] * 2)
    area = (products[near] / pairs.real[near]).sum() / 64  # [unit squares]
    faces = area / 0.5
    assert abs(faces / VERTEX_FIELD_FACES - 1.0) < 0.06, faces
